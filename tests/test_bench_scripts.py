"""scripts/bench_train.py, bench_animate.py (on the tiny body subject) and bench_precision.py
end to end, as subprocesses (one thread each), checking the JSON they write."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import torch

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
TINY = ["skinning.net.widths=[16,16,16]", "skinning.scan_points=200",
        "skinning.body_points=200", "skinning.smooth_triangles=50",
        "geometry.net.widths=[16,16,16,16]", "geometry.net.skip_layer=2",
        "geometry.surface_points=200", "geometry.box_points=50",
        "geometry.perturbed_points=200", "texture.widths=[16,16]", "texture.skip_layer=1",
        "texture.surface_points=200"]
STAGES = ("pretrain", "joint", "geometry", "texture")


def _run(args, cwd):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_bench_train_json(body_subject, tmp_path):
    out = tmp_path / "train.json"
    iters = 3
    stdout = _run([SCRIPTS / "bench_train.py", "--subject", body_subject, "--preset", "fast",
                   "--device", "cpu", "--iters", iters, "--json", out,
                   "--profile", tmp_path / "profile", *TINY], tmp_path)
    result = json.loads(out.read_text())
    for name in STAGES:  # the profiler's tables, with the loops' own ranges
        table = (tmp_path / "profile" / f"{name}.txt").read_text()
        assert f"{name}: {iters} iterations" in table and "backward" in table, name
    assert set(result["stages"]) == set(STAGES)
    for name in STAGES:
        s = result["stages"][name]
        assert s is not None, name
        assert math.isfinite(s["s_per_it"]) and s["s_per_it"] > 0, name
        assert s["iterations_timed"] == iters, name
        assert s["total_iterations"] >= 1, name
        assert math.isclose(s["projected_s"], s["s_per_it"] * s["total_iterations"],
                            rel_tol=1e-6), name
        assert name in stdout
    # fast preset, 6 frames, batches of 2: 3 iterations per epoch
    assert result["stages"]["pretrain"]["total_iterations"] == 15 * 3
    assert result["stages"]["joint"]["total_iterations"] == 25 * 3
    assert result["stages"]["geometry"]["total_iterations"] == 450
    assert result["stages"]["texture"]["total_iterations"] == 700
    assert result["device"] == "cpu" and result["preset"] == "fast"
    assert result["precision"] in ("float32", "bfloat16")
    assert result["overrides"] == TINY
    assert result["peak_rss_mb"] > 0 and result["peak_cuda_mb"] is None


def test_bench_animate_json(body_subject, tmp_path):
    run = tmp_path / "run"
    _run(["-m", "scanimate", "train", body_subject, "--out", run, "--preset", "fast",
          "--quiet", *TINY, "skinning.pretrain.epochs=1", "skinning.joint.epochs=1",
          "geometry.iterations=5", "texture.iterations=3"], tmp_path)
    out = tmp_path / "animate.json"
    stdout = _run([SCRIPTS / "bench_animate.py", "--run", run, "--res", 32, "--frames", 3,
                   "--motion", "cmu_01_01", "--device", "cpu", "--json", out], tmp_path)
    result = json.loads(out.read_text())
    assert result["frames"] == 3 and result["resolution"] == 32
    assert math.isfinite(result["meshes_per_second"]) and result["meshes_per_second"] > 0
    assert result["evaluations_per_mesh"] > 0
    assert 0 < result["evaluations_per_mesh_min"] <= result["evaluations_per_mesh_max"]
    assert result["faces_per_mesh"] > 0
    assert result["peak_rss_mb"] > 0 and result["peak_cuda_mb"] is None
    assert "meshes per second" in stdout


def test_bench_precision_json(tmp_path):
    out = tmp_path / "precision.json"
    stdout = _run([SCRIPTS / "bench_precision.py", "--points", 300, "--json", out], tmp_path)
    result = json.loads(out.read_text())
    sdf, skin = result["sdf"], result["skinning"]
    # bf16 is in use (errors above zero) and close to float32 (paper sizes)
    assert 0 < sdf["sdf_mean_abs"] <= sdf["sdf_max_abs"] < 0.05
    assert 0 < sdf["grad_mean_rel"] < 0.05 and sdf["grad_mean_angle_deg"] < 3.0
    assert abs(sdf["eikonal_candidate"] - sdf["eikonal_f32"]) < 0.05 * sdf["eikonal_f32"]
    assert sdf["weight_grad_cosine"] > 0.99
    assert 0 < skin["weights_mean_abs"] < 0.01
    assert "SDF gradient" in stdout and result["precision"] == "bf16"
    # TF32 exists only on CUDA: on the CPU it is float32 itself, to the bit
    if not torch.cuda.is_available():
        _run([SCRIPTS / "bench_precision.py", "--points", 300, "--precision", "tf32",
              "--json", out], tmp_path)
        same = json.loads(out.read_text())
        assert same["sdf"]["sdf_max_abs"] == 0 and same["skinning"]["weights_max_abs"] == 0


def test_bench_animate_rejects_tiny_res(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(SCRIPTS / "bench_animate.py"), "--run",
                           str(tmp_path), "--res", "8"], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "--res must be >= 16" in proc.stderr


def test_bench_pose_round_json(body_subject, tmp_path):
    run = tmp_path / "run"
    _run(["-m", "scanimate", "train", body_subject, "--out", run, "--preset", "fast",
          "--quiet", "--stages", "skinning,geometry", *TINY, "skinning.pretrain.epochs=1",
          "skinning.joint.epochs=1", "geometry.iterations=5", "poses.refit_iterations=20",
          "poses.refit_resolution=24", "poses.refit_points=300"], tmp_path)
    out = tmp_path / "round.json"
    stdout = _run([SCRIPTS / "bench_pose_round.py", "--run", run, "--frames", 2, "--json", out],
                  tmp_path)
    result = json.loads(out.read_text())
    assert result["frames"] == 2 and result["iterations"] == 20
    assert result["resolution"] == 24 and result["threads"] == 1
    for key in ("extract_s_per_frame", "optimise_sequential_s_per_frame",
                "optimise_side_by_side_s_per_frame"):
        assert math.isfinite(result[key]) and result[key] > 0, key
    assert result["largest_pose_difference_rad"] < 1e-6  # the same poses either way
    assert "side by side" in stdout

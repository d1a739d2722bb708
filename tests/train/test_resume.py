"""Crash and resume: SIGKILL the training process in the middle of a stage, ``--resume``, and
the run ends where an uninterrupted run with the same seed ends."""

import json
import os
import signal
import subprocess
import sys
import time

import torch

from scanimate.models.checkpoint import load_checkpoint

ARGS = ["--quiet", "--stages", "skinning,geometry", "checkpoint_every=3",
        "skinning.net.widths=[32,32,32]", "skinning.scan_points=300",
        "skinning.body_points=300", "skinning.smooth_triangles=100",
        "skinning.pretrain.epochs=10", "skinning.joint.epochs=10",
        "geometry.iterations=30", "geometry.net.widths=[32,32,32,32]",
        "geometry.surface_points=300", "geometry.box_points=100",
        "geometry.perturbed_points=300"]


def _cmd(subject, run, *extra):
    return [sys.executable, "-m", "scanimate", "train", str(subject), "--out", str(run),
            *ARGS, *extra]


def _wait_for_checkpoint(proc, path, stage, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            raise AssertionError("training ended before it could be killed")
        if path.is_file():
            try:
                ck = load_checkpoint(path)
            except Exception:
                ck = None
            if ck is not None and ck["stage"] == stage and ck["iteration"] >= 6:
                return ck
        time.sleep(0.05)
    raise AssertionError("no checkpoint appeared")


def test_sigkill_then_resume_matches_uninterrupted(body_subject, tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    ref = tmp_path / "ref"
    subprocess.run(_cmd(body_subject, ref), check=True, env=env, capture_output=True)

    run = tmp_path / "crash"
    proc = subprocess.Popen(_cmd(body_subject, run), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    ck = _wait_for_checkpoint(proc, run / "checkpoints" / "skinning.pt", stage=1)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (run / "skinning.json").exists()  # killed inside stage 2 of skinning
    assert ck["iteration"] > 0
    # the kill left no temporary files behind that a resume would trip over
    done = subprocess.run(_cmd(body_subject, run, "--resume"), env=env, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    a = json.loads((ref / "skinning.json").read_text())["losses"]
    b = json.loads((run / "skinning.json").read_text())["losses"]
    for stage in ("pretrain", "joint"):
        for key, value in a[stage].items():
            assert abs(b[stage][key] - value) <= 0.05 * abs(value) + 1e-9, (stage, key)
            assert b[stage][key] == value  # deterministic on one machine: equal
    ga = json.loads((ref / "geometry.json").read_text())["losses"]
    gb = json.loads((run / "geometry.json").read_text())["losses"]
    assert ga == gb
    sa = load_checkpoint(ref / "checkpoints" / "geometry.pt")["model"]
    sb = load_checkpoint(run / "checkpoints" / "geometry.pt")["model"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)

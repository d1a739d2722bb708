"""scripts/bench_data_size.py: one tiny training-set size end to end (a subprocess, one thread)
on a two-sequence subject made of the tiny body subject's frames, and the threshold table it
writes for ``scanimate info``."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import yaml
from PIL import Image

from scanimate.data import subset as S
from tests.script_module import load_script
from tests.test_bench_scripts import TINY

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_data_size.py"
FAST = [*TINY, "skinning.pretrain.epochs=1", "skinning.joint.epochs=1", "geometry.iterations=5"]


def two_sequences(body_subject: Path, root: Path) -> Path:
    """The body subject's six frames as walk_0000..2 and arms_0000..2 (links): train the
    first two of each, interp walk_0002, extrap arms_0002."""
    frames = root / "frames"
    frames.mkdir(parents=True)
    ids = []
    for i in range(6):
        fid = f"{'walk' if i < 3 else 'arms'}_{i % 3:04d}"
        ids.append(fid)
        for ext in (".ply", ".npz"):
            os.symlink((body_subject / "frames" / f"seq_{i:04d}{ext}").resolve(),
                       frames / f"{fid}{ext}")
    meta = json.loads((body_subject / "subject.json").read_text())
    meta["split"] = {"train": [ids[0], ids[1], ids[3], ids[4]], "interp": [ids[2]],
                     "extrap": [ids[5]]}
    (root / "subject.json").write_text(json.dumps(meta))
    return root


def bench(*args, cwd):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_bench_data_size_one_size(body_subject, tmp_path):
    subject = two_sequences(body_subject, tmp_path / "subject")
    out = tmp_path / "bench"
    proc = bench("--subject", subject, "--sizes", "2", "--out", out, "--res", 32,
                 "--points", 500, *FAST, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads((out / "data_size.json").read_text())
    # the subset: one frame of each sequence, as the library picks it, written as a subject
    expected = S.select_training_subset(
        {"walk": ["walk_0000", "walk_0001"], "arms": ["arms_0000", "arms_0001"]}, 2)
    (sub,) = result["subsets"]
    assert sub["ids"] == expected == ["walk_0001", "arms_0001"]
    assert sub["per_sequence"] == {"walk": 1, "arms": 1} and sub["frames"] == 2
    split = json.loads((Path(sub["subject_dir"]) / "subject.json").read_text())["split"]
    assert split == {"train": expected, "interp": ["walk_0002"], "extrap": ["arms_0002"]}
    # one run per encoding, on the same skinning stage, scored on the full subject
    runs = {r["encoding"]: r for r in result["runs"]}
    assert set(runs) == {"local", "global"}
    skin = [(Path(r["run"]) / "checkpoints" / "skinning.pt").read_bytes() for r in runs.values()]
    assert skin[0] == skin[1]
    assert runs["local"]["seconds"]["skinning_shared"] == runs["global"]["seconds"][
        "skinning_shared"] > 0
    for encoding, r in runs.items():
        cfg = yaml.safe_load((Path(r["run"]) / "config.yaml").read_text())
        assert cfg["geometry"]["pose_encoding"] == encoding
        assert Path(cfg["subject"]) == Path(sub["subject_dir"]).resolve()
        scored = json.loads((Path(r["run"]) / "eval.json").read_text())
        assert Path(scored["data"]) == subject
        assert set(r["splits"]) == {"interp", "extrap"}
        for figures in r["splits"].values():
            assert figures["frames"] == 1
            for metric in ("s2m_mm", "chamfer_mm", "normal"):
                f = figures[metric]
                assert all(math.isfinite(v) for v in f.values()), (encoding, metric)
                assert f["min"] <= f["mean"] <= f["max"] and f["std"] >= 0
            assert 0 < figures["s2m_mm"]["mean"] < 100  # mm; the tiny nets miss by a few
        assert r["seconds"]["training"] > r["seconds"]["geometry"] > 0
    assert len(result["summary"]) == 4 and result["threshold"] is None  # no "all" size
    with Image.open(out / "data_size.png") as image:
        assert image.format == "PNG" and image.size == (820, 520)
    assert "| size | frames | encoding | split | D_s2m (mm)" in proc.stdout
    assert "| 2 | 2 | local | interp |" in proc.stdout


def load_bench():
    return load_script("bench_data_size")


def test_bench_data_size_bad_input(tmp_path, capsys):
    bench_mod = load_bench()
    assert bench_mod.main(["--subject", str(tmp_path), "--sizes", "4,0"]) == 2
    assert capsys.readouterr().err.strip() == (
        "bench_data_size: error: --sizes: '0' is not a whole number >= 1 or 'all'")
    assert bench_mod.main(["--subject", str(tmp_path), "--encodings", "local,mlp"]) == 2
    assert "--encodings: choose from local, global" in capsys.readouterr().err
    assert bench_mod.main(["--subject", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "subject directory not found" in capsys.readouterr().err
    assert not (tmp_path / "data_size.json").exists()


def test_threshold_table_feeds_info(tmp_path):
    """The bench's threshold (smallest size within 1.5x of the full set on local extrap)
    lands in the table the info warning reads."""
    bench_mod = load_bench()
    summary = [{"size": s, "frames": f, "encoding": e, "split": sp,
                "s2m_mm": {"mean": v if e == "local" else 2 * v}}
               for s, f, v in ((4, 4, 9.0), (8, 8, 5.5), (16, 16, 4.5), ("all", 60, 4.0))
               for e in ("local", "global") for sp in ("interp", "extrap")]
    t = bench_mod.threshold(summary, 1.5)
    assert t["min_training_frames"] == 8 and t["full_error"] == 4.0
    assert t["errors_by_frames"] == {"4": 9.0, "8": 5.5, "16": 4.5, "60": 4.0}
    path = tmp_path / "data_size.json"
    result = {"threshold": t, "subject": "s", "preset": "fast", "overrides": [], "seeds": 1}
    bench_mod.write_threshold(result, path, lambda m: None)
    assert S.read_data_size_table(path)["min_training_frames"] == 8
    assert "from 8 frames" in S.few_frames_warning(5, path)
    assert S.few_frames_warning(8, path) is None

"""``scanimate info``: exit codes, the summary table, and one-line errors on bad input."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from scanimate import cli
from scanimate.data.dataset import DataWarning


@pytest.fixture(autouse=True)
def only_info(monkeypatch):
    """Build the parser with just ``info`` (other subcommands are written elsewhere)."""
    monkeypatch.setattr(cli, "COMMANDS", {"info": cli.COMMANDS["info"]})


def run_info(capsys, *argv):
    rc = cli.main(["info", *map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(rc, err, filename):
    assert rc == 2
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("scanimate: error: ") and filename in lines[0]


def test_info_ok(make_subject, capsys):
    root = make_subject(n_frames=5, gt=True, colors=True)
    rc, out, err = run_info(capsys, root)
    assert rc == 0, err
    rows = dict(re.split(r"\s{2,}", line, maxsplit=1) for line in out.splitlines())
    assert rows["subject"] == "tiny"
    assert rows["body model"] == "anny24-small"
    assert rows["frames"].startswith("train 3, interp 1, extrap 1 (5 in total)")
    assert rows["vertices/scan"] == "mean 42, min 42, max 42"
    assert rows["holes/scan"].startswith("mean 0.0")
    assert rows["units"] == "m"
    assert rows["GT posed meshes"] == "5 of 5"
    assert rows["GT canonical"] == "yes, with weights"
    assert rows["minimal body"] == "yes"


def test_info_split_and_plain_folder(tmp_path, make_subject, capsys):
    rc, out, _ = run_info(capsys, make_subject(n_frames=5), "--split", "interp")
    assert rc == 0 and "summarising 'interp': 1" in out
    root = make_subject("plain", n_frames=3, with_json=False, minimal=False)
    rc, out, _ = run_info(capsys, root)
    assert rc == 0 and "anny24" in out and "train 3, interp 0, extrap 0" in out


def test_info_millimetres_warns(make_subject, capsys):
    root = make_subject(n_frames=2, scale=1000.0)
    with pytest.warns(DataWarning, match="millimetres"):
        rc, out, _ = run_info(capsys, root)
    assert rc == 0 and "mm -> m (2 of 2 scans converted)" in out


def test_info_missing_dir(tmp_path, capsys):
    rc, _, err = run_info(capsys, tmp_path / "nowhere")
    assert_one_line_error(rc, err, "nowhere")


def test_info_no_frames(tmp_path, capsys):
    (tmp_path / "s" / "frames").mkdir(parents=True)
    rc, _, err = run_info(capsys, tmp_path / "s")
    assert_one_line_error(rc, err, "frames")


def test_info_bad_json(make_subject, capsys):
    root = make_subject()
    (root / "subject.json").write_text('{"name": "x",\n "split": [}')
    rc, _, err = run_info(capsys, root)
    assert_one_line_error(rc, err, "subject.json")


def test_info_unknown_split(make_subject, capsys):
    rc, _, err = run_info(capsys, make_subject(), "--split", "validation")
    assert_one_line_error(rc, err, "subject.json")


def test_info_bad_pose(make_subject, capsys):
    root = make_subject()
    np.savez(root / "frames" / "walk_0002.npz", pose=np.zeros(69), transl=np.zeros(3))
    rc, _, err = run_info(capsys, root)
    assert_one_line_error(rc, err, "walk_0002.npz")


def test_info_corrupt_scan(make_subject, capsys):
    root = make_subject()
    (root / "frames" / "walk_0003.ply").write_bytes(b"\x89PNG not a mesh")
    rc, _, err = run_info(capsys, root)
    assert_one_line_error(rc, err, "walk_0003.ply")


def test_info_pickle_needs_flag(make_subject, capsys):
    import pickle

    root = make_subject(n_frames=2)
    (root / "frames" / "walk_0001.npz").unlink()
    with open(root / "frames" / "walk_0001.pkl", "wb") as handle:
        pickle.dump({"pose": np.zeros(72), "trans": np.zeros(3)}, handle)
    rc, _, err = run_info(capsys, root)
    assert_one_line_error(rc, err, "walk_0001.pkl")
    assert "--allow-pickle" in err
    rc, _, _ = run_info(capsys, root, "--allow-pickle")
    assert rc == 0


def test_info_split_lists_unknown_frame(make_subject, capsys):
    root = make_subject()
    meta = json.loads((root / "subject.json").read_text())
    meta["split"]["extrap"].append("run_0001")
    (root / "subject.json").write_text(json.dumps(meta))
    rc, _, err = run_info(capsys, root)
    assert_one_line_error(rc, err, "subject.json")
    assert "run_0001" in err

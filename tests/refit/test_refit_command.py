"""``scanimate refit`` on the session's tiny run: the subject it writes, and its bad inputs."""

import json
import os

import numpy as np
import pytest

from scanimate.cli import main
from scanimate.config import RefitConfig, parse_overrides, settings_from_yaml
from scanimate.data.dataset import SubjectDataset
from tests.view.tiny import tiny_run

FAST = ["iterations=8", "resolution=32", "avatar_points=300", "scan_points=300",
        "scan_pool=2000"]


@pytest.fixture(scope="module")
def refitted(tiny_subject, tmp_path_factory):
    run = tiny_run(tiny_subject, tmp_path_factory.getbasetemp())
    out = tmp_path_factory.mktemp("refit") / "subject"
    assert main(["refit", str(run), "--out", str(out), "--frames", "1", "--quiet", *FAST]) == 0
    return run, tiny_subject, out


def test_the_refitted_subject(refitted):
    _, source, out = refitted
    meta = json.loads((out / "subject.json").read_text())
    src = SubjectDataset(source)
    new = SubjectDataset(out)
    assert new.splits == src.splits
    chosen = [min(src.splits["interp"]), min(src.splits["extrap"])]  # the first by name
    assert meta["refit"]["frames"] == chosen and meta["refit"]["split"] == "both"
    report = json.loads((out / "refit_report.json").read_text())
    assert report["summary"]["frames"] == 2 and set(report["frames"]) == set(chosen)
    # the settings of the refit, the overrides included, read back
    saved = settings_from_yaml(RefitConfig, (out / "refit_config.yaml").read_text(), "refit")
    assert saved == parse_overrides(RefitConfig, FAST) and saved.iterations == 8
    assert meta["refit"]["config"] == saved.to_json()
    for fid in src.ids:
        a, b = src[fid], new[fid]
        np.testing.assert_array_equal(a.scan.vertices, b.scan.vertices)
        if fid in chosen:  # a new fit file, the source's untouched
            assert b.pose_path != a.pose_path and b.pose_path.parent.parent == out
            assert np.array_equal(a.pose, b.pose) != report["frames"][fid]["kept"]
        else:
            np.testing.assert_array_equal(a.pose, b.pose)
            np.testing.assert_array_equal(a.transl, b.transl)
        # everything else is linked, not copied (where the file system has links)
        assert os.path.samefile(a.scan_path, b.scan_path)
    assert (out / "gt").is_dir() and sorted(p.name for p in (out / "gt").iterdir()) == sorted(
        p.name for p in (source / "gt").iterdir())


def test_bad_inputs(refitted, tmp_path, capsys):
    run, source, out = refitted
    cases = [
        (["--out", str(out)], "not empty; pass --force"),
        (["--out", str(source / "inner")], "outside the input subject"),
        (["--out", str(tmp_path / "a"), "iterations=x"], "refit setting iterations needs"),
        (["--out", str(tmp_path / "b"), "bogus=1"], "unknown refit setting 'bogus'"),
        (["--out", str(tmp_path / "c"), "--frames", "0"], "--frames must be >= 1"),
        (["--out", str(tmp_path / "d"), "--split", "train", "--data", str(tmp_path)],
         "no frames found"),
    ]
    for extra, message in cases:
        capsys.readouterr()
        opts = [e for e in extra if "=" not in e or e.startswith("-")]
        pos = [e for e in extra if e not in opts]
        assert main(["refit", str(run), "--quiet", *opts, *FAST, *pos]) == 2, extra
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, (extra, err)
    assert not (source / "inner").exists()
    assert not any(p.name.startswith(".") for p in out.parent.iterdir())

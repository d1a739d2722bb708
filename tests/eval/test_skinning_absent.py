"""Subjects without skinning-weight ground truth (simulated garments): the skinning figures are
skipped and say why, never computed against a stand-in."""

import json
import shutil

import pytest

from scanimate.cli import main
from scanimate.eval.skinning import skinning_truth_absent

TINY = ["--quiet", "skinning.net.widths=[16,16,16]", "skinning.scan_points=200",
        "skinning.body_points=200", "skinning.smooth_triangles=50",
        "skinning.pretrain.epochs=1", "skinning.joint.epochs=1"]
NOTE = "the simulated garment moves on its own"


@pytest.fixture()
def free_cloth_subject(body_subject, tmp_path):
    dst = tmp_path / "subject"
    shutil.copytree(body_subject, dst)
    meta = json.loads((dst / "subject.json").read_text())
    meta["gt"] = {"canonical": None, "weights": None, "skinning_weights": False, "note": NOTE}
    (dst / "subject.json").write_text(json.dumps(meta))
    return dst


def test_absence_is_read_from_subject_json(body_subject, free_cloth_subject):
    assert skinning_truth_absent(body_subject) is None
    assert skinning_truth_absent(free_cloth_subject) == NOTE


def test_eval_skinning_skips_and_says_why(free_cloth_subject, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", str(free_cloth_subject), "--out", str(run), "--stages", "skinning",
                 *TINY]) == 0
    capsys.readouterr()
    out = tmp_path / "figures.json"
    assert main(["eval-skinning", str(run), "--json", str(out)]) == 0
    assert f"skinning figures skipped: {NOTE}" in capsys.readouterr().out
    assert json.loads(out.read_text()) == {"run": str(run), "skipped": NOTE}

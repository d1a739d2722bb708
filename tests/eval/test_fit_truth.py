"""fit_figures and attach_ground_truth read both subjects through SubjectDir: the old fixture
subject (its written fits are its true poses) scored against itself, then with one frame's
fit moved."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scanimate.body import load_body_model
from scanimate.data import SubjectDir
from scanimate.errors import InputError
from scanimate.eval.fit_truth import attach_ground_truth, fit_figures

OLD = Path(__file__).resolve().parents[1] / "fixtures" / "subject_v0"


@pytest.fixture
def fitted(tmp_path) -> SubjectDir:
    """A copy of the fixture as if ``scanimate fit`` had found its true fits (no conversion)."""
    shutil.copytree(OLD, tmp_path / "fitted")
    subject = SubjectDir(tmp_path / "fitted")
    world = {"scale": 1.0, "rotation": np.eye(3).tolist()}
    subject.write_meta(replace(subject.meta, fit={"world": world}))
    return subject


def test_fit_figures_against_the_truth(fitted):
    body = load_body_model("anny24-small")
    exact = fit_figures(body, fitted.root, OLD)
    assert exact["ids"] == sorted(fitted.frame_ids()) and exact["frames"] == 4
    assert exact["mpjpe_mm"] < 1e-6 and exact["rest_vertex_mm"] < 1e-6
    pose, transl, betas = fitted.read_fit("walk_0001")
    fitted.write_fit("walk_0001", pose, transl + [0.0, 0.04, 0.0], betas)  # 40 mm up
    moved = fit_figures(body, fitted.root, OLD, ids=["walk_0001"])
    assert moved["mpjpe_mm"] == pytest.approx(40.0, abs=1e-3)


def test_not_a_fitted_subject(tmp_path):
    with pytest.raises(InputError, match="no fit world"):
        fit_figures(load_body_model("anny24-small"), OLD, OLD)
    with pytest.raises(InputError, match="no fit world"):
        attach_ground_truth(OLD, OLD)

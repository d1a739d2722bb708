"""evaluate_split on an analytic avatar (tests/analytic.py): a capsule carried by the left
forearm, scored against GT capsules posed by the body model's own motion. The figures are
known: the GT reproduced -> D_s2m and Chamfer within marching-cubes tolerance; the GT 5 mm
outside -> 5 mm more; a broken avatar (wrong bone, SDF sign flipped) far off."""

import pytest

from scanimate.body.skeleton import JOINT_INDEX
from scanimate.eval.surface import evaluate_split
from tests.analytic import RADIUS, OneHotWeights, analytic_avatar, write_capsule_subject

RES = 128
OFFSET_MM = 5.0


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    return write_capsule_subject(tmp_path_factory.mktemp("capsule"),
                                 {"interp": 0.0, "extrap": OFFSET_MM / 1000}, num_frames=2)


@pytest.fixture(scope="module")
def avatar(subject, tmp_path_factory):
    return analytic_avatar(tmp_path_factory.mktemp("run"), subject)


@pytest.fixture(scope="module")
def scores(avatar, subject):
    return {split: evaluate_split(avatar, subject, split, resolution=RES, num_points=5000,
                                  baselines=("naked_body",))
            for split in ("interp", "extrap")}


def _cell(avatar):
    """Edge (m) of the cubic marching-cubes cells at RES."""
    return float((avatar.box[1] - avatar.box[0]).max()) / RES


def test_an_avatar_that_is_the_gt_scores_within_marching_cubes_tolerance(scores, avatar):
    ours = scores["interp"]["methods"]["ours"]
    assert scores["interp"]["reference"] == "gt" and len(ours["per_frame"]) == 2
    # vertices are projected onto the surface, so what is left is the chords' sagitta: at
    # most h^2 / (8 R) for a chord one cell h long on the capsule's radius R, 2/3 of that on
    # average along it (measured: 0.23 mm against 0.67 mm)
    ceiling_mm = 2 / 3 * 1000 * _cell(avatar) ** 2 / (8 * RADIUS)
    assert ceiling_mm < 1.0
    for figures in ours["per_frame"].values():
        assert figures["s2m_mm"] < ceiling_mm
        assert figures["chamfer_mm"] < ceiling_mm
        assert figures["normal"] < 0.01
    # the naked body is nowhere near a capsule round the forearm
    assert scores["interp"]["methods"]["naked_body"]["s2m_mm"] > 20 * ours["s2m_mm"]


def test_a_gt_5mm_outside_the_avatar_scores_5mm_more(scores):
    exact = scores["interp"]["methods"]["ours"]
    off = scores["extrap"]["methods"]["ours"]
    # concentric capsules (same poses in both splits): every GT point is 5 mm farther out
    assert off["s2m_mm"] - exact["s2m_mm"] == pytest.approx(OFFSET_MM, abs=0.1)
    assert off["chamfer_mm"] - exact["chamfer_mm"] == pytest.approx(OFFSET_MM, abs=0.1)
    assert off["normal"] < 0.01  # parallel surfaces


def test_an_avatar_skinned_to_the_wrong_bone_fails_the_bounds(subject, tmp_path):
    """The forearm's capsule skinned with the upper arm (the shoulder's transform): the elbow
    bend is lost, so the prediction misses the GT by centimetres."""
    wrong = analytic_avatar(tmp_path, subject,
                            forward_net=OneHotWeights(JOINT_INDEX["left_shoulder"]))
    res = evaluate_split(wrong, subject, "interp", resolution=64, num_points=2000,
                         baselines=())
    assert res["methods"]["ours"]["s2m_mm"] > 30


def test_an_inside_out_avatar_fails_the_bounds(subject, tmp_path):
    """f with its sign flipped: the whole box but the capsule is 'inside', and the box's faces
    are capped to outside, so the mesh is the box's skin with the capsule as an inverted
    cavity: D_s2m stays small (the cavity is there), the normals and Chamfer give it away."""
    flipped = analytic_avatar(tmp_path, subject, sign=-1.0)
    res = evaluate_split(flipped, subject, "interp", resolution=64, num_points=2000,
                         baselines=())["methods"]["ours"]
    assert res["normal"] > 1.9  # every normal reversed: 1 - cos = 2
    assert res["chamfer_mm"] > 100

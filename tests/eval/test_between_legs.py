"""The between-the-legs figure (scanimate.eval.between_legs) on a synthetic scene whose answer is
known, and in evaluate_split.

The scene (metres, y up, the body facing +z): two leg cylinders (radius 8.5 cm, wider than the
region's 7 cm thigh half-width, so that the inner thighs' skin reaches into the gap and only the
skin margin keeps it out) along the hip-to-knee lines, parted (hips 20 cm apart, knees 36 cm),
carried on to the ankles; a skirt, an open elliptic tube from the hips to below the knees that
encloses both legs, its front and back 3.5-7.5 cm off the legs. The reference is legs + skirt.
A prediction equal to it meets every region point; the skirt with a 24 cm strip between the
legs cut out of its front and back (the cloth between the legs removed), or the skirt torn into
two trouser legs, meets none of them though most of its surface is where it was.
"""

import json

import numpy as np
import pytest
import torch
import trimesh

from scanimate.eval.between_legs import (
    MIN_AREA,
    THRESHOLD,
    BetweenLegs,
    BetweenLegsRegion,
    between_legs,
    in_region,
    sample_reference,
)
from scanimate.mesh.distance import closest_points

HIP_L, HIP_R = np.array([0.10, 0.90, 0.0]), np.array([-0.10, 0.90, 0.0])
KNEE_L, KNEE_R = np.array([0.18, 0.50, 0.0]), np.array([-0.18, 0.50, 0.0])
LEG_RADIUS = 0.085
POINTS = 20000


def scene_joints() -> np.ndarray:
    """(24, 3) joints: the pelvis, hips and knees of the scene (the rest unused, at the
    pelvis)."""
    joints = np.tile([0.0, 0.95, 0.0], (24, 1))
    joints[1], joints[2], joints[4], joints[5] = HIP_L, HIP_R, KNEE_L, KNEE_R
    return joints


def leg(hip: np.ndarray, knee: np.ndarray, radius: float = LEG_RADIUS) -> trimesh.Trimesh:
    """A closed cylinder from the hip along the thigh to the ankle (twice the thigh)."""
    return trimesh.creation.cylinder(radius, segment=[hip, hip + 2.0 * (knee - hip)],
                                     sections=48)


def legs() -> trimesh.Trimesh:
    return trimesh.util.concatenate([leg(HIP_L, KNEE_L), leg(HIP_R, KNEE_R)])


def tube(centre_x: float, top: float, bottom: float, half_width: tuple[float, float],
         half_depth: tuple[float, float], rings: int = 60, around: int = 96,
         keep=None) -> trimesh.Trimesh:
    """An open elliptic tube about the vertical line x = ``centre_x``, z = 0, from y = ``top``
    to ``bottom``, its half-axes growing linearly from the first to the second of each pair;
    ``keep(x, y, z) -> bool`` drops the quads whose centre it refuses."""
    ys = np.linspace(top, bottom, rings)
    f = np.linspace(0.0, 1.0, rings)
    ax = half_width[0] + f * (half_width[1] - half_width[0])
    az = half_depth[0] + f * (half_depth[1] - half_depth[0])
    phi = np.linspace(0.0, 2 * np.pi, around, endpoint=False)
    verts = np.stack([centre_x + ax[:, None] * np.cos(phi), np.broadcast_to(ys[:, None],
                      (rings, around)), az[:, None] * np.sin(phi)], -1).reshape(-1, 3)
    faces = []
    for i in range(rings - 1):
        for k in range(around):
            a, b = i * around + k, i * around + (k + 1) % around
            c, d = a + around, b + around
            if keep is not None and not keep(*verts[[a, b, c, d]].mean(0)):
                continue
            faces += [[a, c, b], [b, c, d]]
    return trimesh.Trimesh(verts, np.asarray(faces), process=False)


def skirt(keep=None) -> trimesh.Trimesh:
    return tube(0.0, 0.92, 0.40, (0.19, 0.30), (0.12, 0.16), keep=keep)


def without_the_cloth_between_the_legs() -> trimesh.Trimesh:
    """The skirt with the strip |x| < 12 cm (the whole gap) below the crotch cut from its
    front and back."""
    return skirt(keep=lambda x, y, z: not (abs(x) < 0.12 and y < 0.82))


def torn_into_trousers() -> trimesh.Trimesh:
    """The skirt torn into two trouser legs: an open tube round each thigh, 3 cm off it, from
    a fifth of the thigh below the hip to below the knee."""
    parts = []
    for hip, knee in ((HIP_L, KNEE_L), (HIP_R, KNEE_R)):
        axis = knee - hip
        cylinder = trimesh.creation.cylinder(LEG_RADIUS + 0.03, segment=[hip + 0.2 * axis,
                                             hip + 1.2 * axis], sections=48)
        side = np.abs(cylinder.face_normals @ (axis / np.linalg.norm(axis))) < 0.5
        parts.append(trimesh.Trimesh(cylinder.vertices, cylinder.faces[side], process=False))
    return trimesh.util.concatenate(parts)


def with_legs(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.util.concatenate([legs(), *meshes])


def figure(reference: trimesh.Trimesh, prediction: trimesh.Trimesh, body: bool = True,
           **kwargs) -> BetweenLegs:
    """The figure of the scene's joints, with the legs as the body (or no body)."""
    points, area = sample_reference(reference.vertices, reference.faces, POINTS, 0)
    body_mesh = legs()
    return between_legs(points, area, scene_joints(), prediction.vertices, prediction.faces,
                        body_mesh.vertices if body else None, body_mesh.faces if body else None,
                        **kwargs)


def whole_surface_share(reference: trimesh.Trimesh, prediction: trimesh.Trimesh) -> float:
    """What a figure computed over the whole reference, not the region, would say."""
    points, _ = sample_reference(reference.vertices, reference.faces, POINTS, 0)
    return float((closest_points(points, prediction.vertices, prediction.faces)[0]
                  <= THRESHOLD).mean())


@pytest.mark.parametrize("body", [True, False])
def test_the_reference_itself_meets_the_whole_region(body):
    reference = with_legs(skirt())
    result = figure(reference, reference, body)
    assert result.share == pytest.approx(1.0)
    # the front and back of the gap: at a fraction t of the thigh down, the strip between
    # the thighs' inner sides (axis 7 cm in) is 2 (0.03 + 0.08 t) m wide; from t = 0.25 to 1
    # (30 cm of height) that is 0.048 m^2 on each side, a little more on the curved skirt
    assert result.area_m2 == pytest.approx(2 * 0.048, rel=0.1) and result.points > 1000
    assert result.to_json() == {"between_legs": result.share,
                                "between_legs_cm2": pytest.approx(result.area_m2 * 1e4),
                                "between_legs_points": result.points}


@pytest.mark.parametrize("prediction", [without_the_cloth_between_the_legs,
                                        torn_into_trousers])
@pytest.mark.parametrize("body", [True, False])
def test_a_prediction_without_the_cloth_between_the_legs_scores_low(prediction, body):
    """The test of issue 29: the figure falls when the cloth between the legs is missing,
    though a figure over the whole surface would hardly move (the legs and most of the skirt
    are where they were)."""
    reference = with_legs(skirt())
    predicted = with_legs(prediction())
    result = figure(reference, predicted, body)
    assert result.share is not None and result.share < 0.1, result
    if prediction is without_the_cloth_between_the_legs:
        assert whole_surface_share(reference, predicted) > 0.8


def test_the_region_holds_no_skin_and_nothing_outside_the_gap():
    reference = with_legs(skirt())
    points, _ = sample_reference(reference.vertices, reference.faces, POINTS, 0)
    inside = in_region(points, scene_joints(), legs().vertices, legs().faces)
    skin = closest_points(points, legs().vertices, legs().faces)[0]
    on_legs = skin < 1e-6
    assert on_legs.sum() > 0.3 * POINTS and not (inside & on_legs).any()
    kept = points[inside]
    assert (closest_points(kept, skirt().vertices, skirt().faces)[0] < 1e-6).all()
    # below the crotch (a quarter of the thigh below the hips), above the knees, between the
    # thighs' inner sides (axis 7 cm in), in front of or behind the gap
    # (t measured along the tilted thighs: at the midline t = 1 falls at y = 0.464)
    assert kept[:, 1].max() < 0.90 - 0.25 * 0.40 + 0.01 and kept[:, 1].min() > 0.46
    assert np.abs(kept[:, 0]).max() < 0.18 - 0.07 + 0.005
    assert (np.abs(kept[:, 2]) > 0.09).all()
    # without the body, the skin is the thigh radius about the segments: still no leg point
    bare = in_region(points, scene_joints())
    assert not (bare & on_legs).any()


@pytest.mark.parametrize("reference", ["legs", "trousers", "far"])
def test_no_cloth_between_the_legs_gives_none(reference):
    """Bare legs, tight trousers (5 mm off the legs) and cloth only outside the region have no
    figure, not a misleading 1."""
    meshes = {"legs": lambda: legs(),
              "trousers": lambda: trimesh.util.concatenate(
                  [leg(HIP_L, KNEE_L, LEG_RADIUS + 0.005), leg(HIP_R, KNEE_R, LEG_RADIUS + 0.005)]),
              "far": lambda: with_legs(tube(0.0, 1.3, 1.0, (0.2, 0.2), (0.12, 0.12)))}
    ref = meshes[reference]()
    result = figure(ref, legs())
    assert result.share is None and result.area_m2 < MIN_AREA
    assert result.to_json()["between_legs"] is None


def test_the_minimum_area_decides_none():
    reference = with_legs(skirt())
    result = figure(reference, reference)
    assert figure(reference, reference, min_area=result.area_m2 * 1.01).share is None
    assert figure(reference, reference, min_area=result.area_m2 * 0.99).share == 1.0
    assert figure(reference, reference, min_points=result.points + 1).share is None


def test_the_region_follows_the_body_not_the_world_axes():
    """The whole scene turned 75 degrees about a slanted axis and moved: the region turns with
    the joints, the figures stay (a prediction with a narrower strip cut out, which meets part
    of the region)."""
    reference = with_legs(skirt())
    predicted = with_legs(skirt(keep=lambda x, y, z: not (abs(x) < 0.05 and y < 0.82)))
    rot = trimesh.transformations.rotation_matrix(1.3, [0.3, 0.2, 1.0])
    rot[:3, 3] = [0.4, -0.2, 1.1]
    moved = [m.copy().apply_transform(rot) for m in (reference, predicted, legs())]
    joints = scene_joints() @ rot[:3, :3].T + rot[:3, 3]
    points, area = sample_reference(moved[0].vertices, moved[0].faces, POINTS, 0)
    turned = between_legs(points, area, joints, moved[1].vertices, moved[1].faces,
                          moved[2].vertices, moved[2].faces)
    upright = figure(reference, predicted)
    assert 0.2 < upright.share < 0.8 and turned.points == upright.points
    assert turned.share == pytest.approx(upright.share)
    assert turned.area_m2 == pytest.approx(upright.area_m2, rel=1e-6)


def test_the_threshold_and_settings():
    """A prediction about 15 mm outside the skirt everywhere: met at 20 mm, missed at 10 mm; a
    region on the shins, below the hem, holds nothing."""
    reference = with_legs(skirt())
    outer = tube(0.0, 0.92, 0.40, (0.19 + 0.015, 0.30 + 0.015), (0.12 + 0.015, 0.16 + 0.015))
    predicted = with_legs(outer)
    assert figure(reference, predicted).share < 0.05
    assert figure(reference, predicted, threshold=0.02).share == pytest.approx(1.0)
    low = BetweenLegsRegion(top=1.3, bottom=1.6)  # the shins, below the hem
    assert figure(reference, reference, region=low).share is None


def test_bad_inputs_raise():
    points = np.zeros((4, 3))
    with pytest.raises(ValueError, match="joints"):
        in_region(points, np.zeros((5, 3)))
    with pytest.raises(ValueError, match="both"):
        in_region(points, scene_joints(), body_vertices=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="points"):
        in_region(np.zeros((4, 2)), scene_joints())


# --- in evaluate_split ----------------------------------------------------------------------

def _skirt_subject(root, body):
    """A subject on the small body with its legs parted: each frame's GT and scan are the
    posed body plus an open elliptic tube round both thighs, built in the frame of the posed
    joints (lateral: hip to hip; down: hips to knees), so it turns with the body."""
    from scanimate.data.meshio import Mesh, write_mesh

    (root / "frames").mkdir(parents=True)
    (root / "gt").mkdir()
    rng = np.random.default_rng(3)
    ids = ["train_0000", "interp_0000", "interp_0001"]
    for i, fid in enumerate(ids):
        pose = np.zeros(72)
        pose[3 * 1 + 2], pose[3 * 2 + 2] = 0.25 + 0.1 * i, -0.35  # hips turned out: legs part
        pose[:3] = [0.2 * i, 0.7 * i, 0.0]  # turned and leaning, so that y is not the body's up
        transl = rng.normal(0.0, 0.1, 3)
        out = body.forward(torch.as_tensor(pose, dtype=torch.float32)[None], None,
                           torch.as_tensor(transl, dtype=torch.float32)[None])
        verts = out.vertices[0].double().numpy()
        j = out.joints[0].double().numpy()
        lateral = j[1] - j[2]
        lateral /= np.linalg.norm(lateral)
        down = 0.5 * (j[4] + j[5] - j[1] - j[2])
        length = np.linalg.norm(down)
        down = down - (down @ lateral) * lateral
        down /= np.linalg.norm(down)
        front = np.cross(lateral, -down)
        local = tube(0.0, 0.0, -1.2 * length, (0.20, 0.36), (0.13, 0.17))
        v = local.vertices
        cloth = 0.5 * (j[1] + j[2]) + v[:, :1] * lateral - v[:, 1:2] * down + v[:, 2:] * front
        mesh = Mesh(np.concatenate([verts, cloth]),
                    np.concatenate([body.faces, local.faces + len(verts)]))
        write_mesh(root / "gt" / f"{fid}.ply", mesh)
        write_mesh(root / "frames" / f"{fid}.ply", mesh)
        np.savez(root / "frames" / f"{fid}.npz", pose=pose, transl=transl, betas=np.zeros(10))
    meta = {"name": "tube_skirt", "body_model": "anny24-small", "betas": [0.0] * 10,
            "units": "m", "fps": 30.0, "split": {"train": ids[:1], "interp": ids[1:]}}
    (root / "subject.json").write_text(json.dumps(meta))
    return root


def test_evaluate_split_scores_every_method_between_the_legs(tmp_path, monkeypatch):
    """Ours (the analytic capsule on the forearm), the naked body, the rigged scan and a copy
    of the GT, in both tables: every method has the figure per frame and per split; the GT copy
    meets the whole region, the capsule and the naked body none of it (the region is more
    than 3 cm off the posed body, so the body in its own pose never meets it); in its own
    refined pose, 2 m to the side, a method's region leaves the cloth (no figure)."""
    from scanimate.body import load_body_model
    from scanimate.config import RefitConfig
    from scanimate.eval.baselines import REGISTRY, Baseline, TriMesh
    from scanimate.eval.surface import evaluate_split, format_report, reference_mesh
    from scanimate.fit.surface_refine import RefineResult
    from tests.analytic import analytic_avatar

    class GroundTruthCopy(Baseline):
        """Each frame's reference, moved by the translation it is given less the frame's;
        its own "refined" pose is the fit moved 2 m to the side."""

        name = "gt_copy"
        label = "GT copy"

        @classmethod
        def build(cls, inputs):
            return cls()

        def posed_mesh(self, frame, pose, transl):
            reference, _ = reference_mesh(frame)
            return TriMesh(reference.vertices + (np.asarray(transl) - frame.transl),
                           reference.faces)

        def refine(self, frame, scan, pose, transl):
            return RefineResult(np.asarray(pose), np.asarray(transl) + [2.0, 0.0, 0.0],
                                1.0, 0.5, True, 0.0)

    subject = _skirt_subject(tmp_path / "subject", load_body_model("anny24-small"))
    avatar = analytic_avatar(tmp_path / "run", subject)
    monkeypatch.setitem(REGISTRY, GroundTruthCopy.name, GroundTruthCopy)
    res = evaluate_split(avatar, subject, "interp", resolution=32, num_points=6000,
                         baselines=("rigged_scan", "naked_body", "gt_copy"), poses="both",
                         refit=RefitConfig(iterations=0, avatar_points=200, scan_points=200,
                                           resolution=16))
    names = ["ours", "rigged_scan", "naked_body", "gt_copy"]
    assert list(res["methods"]) == names
    json.dumps(res, allow_nan=False)
    assert res["between_legs_settings"]["threshold_mm"] == 10.0
    shared = res["shared_poses"]["methods"]
    for name in names:
        for table in (res["methods"], shared):
            figures = table[name]
            assert set(figures["per_frame"]) == set(res["frames"])
            for frame in figures["per_frame"].values():
                assert {"between_legs", "between_legs_cm2", "between_legs_points"} <= set(frame)
        assert shared[name]["between_legs_frames"] == 2
        assert 0.0 <= shared[name]["between_legs"] <= 1.0
        for frame in shared[name]["per_frame"].values():
            assert frame["between_legs_cm2"] > 100  # the cloth between the legs is there
    assert shared["gt_copy"]["between_legs"] == pytest.approx(1.0)
    assert shared["naked_body"]["between_legs"] == 0.0
    assert shared["ours"]["between_legs"] == 0.0
    # per-method poses: the GT copy is scored in its own pose, 2 m aside, where the region
    # holds no cloth; the others stay in the fit (ours refines nothing in 0 iterations)
    assert res["methods"]["gt_copy"]["between_legs"] is None
    assert res["methods"]["gt_copy"]["between_legs_frames"] == 0
    assert res["methods"]["ours"] == shared["ours"]
    text = format_report({"interp": res})
    header = next(line for line in text.splitlines() if line.startswith("| method"))
    assert header.endswith("| interp Chamfer (mm) | interp between legs |")
    own, fit = [line for line in text.splitlines() if line.startswith("| GT copy |")]
    assert own.endswith("| - |")  # the per-method table comes first: no cloth in its region
    assert fit.endswith("| 1.000 |")
    assert "cloth between the legs in 2 of them" in text

"""Simulated garments: templates, the solver's time line, the one module that imports bpy,
and (when a Python with bpy is found) a tiny solve against a moving collider with its cache."""

import ast
from pathlib import Path

import numpy as np
import pytest

from scanimate.errors import ConfigError
from scanimate.synth.cloth import simulate as S
from scanimate.synth.cloth import templates as T
from scanimate.synth.cloth.schedule import timeline
from scanimate.synth.cloth.templates import CLOTH_GARMENTS, build_template, split_garments

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "scanimate"


def test_only_the_solver_process_imports_bpy():
    """In synth/, only the solver script imports bpy (other packages have their own checks)."""
    found = []
    for path in (PACKAGE / "synth").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] == "bpy" for n in names):
                found.append(path.relative_to(PACKAGE).as_posix())
    assert sorted(set(found)) == ["synth/cloth/blender_process.py"]
    text = (PACKAGE / "synth/cloth/blender_process.py").read_text()
    assert "scanimate" not in "".join(  # it imports nothing of the package
        n for n in text.splitlines() if n.startswith(("import ", "from ")))


def test_split_garments():
    assert split_garments(["tshirt", "trousers"]) == (["tshirt", "trousers"], None)
    assert split_garments(["tshirt", "wide_trousers"]) == (["tshirt", "shorts"], "wide_trousers")
    with pytest.raises(ConfigError, match="at most one simulated"):
        split_garments(["dress", "cloth_skirt"])
    with pytest.raises(ConfigError, match="drop trousers"):
        split_garments(["dress", "trousers"])


def test_timeline_keeps_the_clip_frames_after_ramp_and_hold():
    rng = np.random.default_rng(0)
    poses, trans = rng.normal(0, 0.3, (4, 72)), rng.normal(0, 0.1, (4, 3))
    line = timeline(poses, trans, fps=10.0, substeps=3, ramp=5, hold=2)
    assert line.poses.shape == (5 + 2 + 3 * 3 + 1, 72) and line.fps == 30.0
    np.testing.assert_array_equal(line.keep, [7, 10, 13, 16])
    np.testing.assert_allclose(line.poses[line.keep], poses, atol=1e-9)
    np.testing.assert_allclose(line.trans[line.keep], trans, atol=1e-12)
    assert np.abs(line.poses[0, 3:]).max() == 0.0  # starts at the rest pose
    np.testing.assert_allclose(line.poses[0, :3], poses[0, :3], atol=1e-12)




def test_timeline_lead_in_plays_the_looped_clip_before_the_kept_frames():
    rng = np.random.default_rng(1)
    poses, trans = rng.normal(0, 0.3, (4, 72)), rng.normal(0, 0.1, (4, 3))
    line = timeline(poses, trans, fps=10.0, substeps=2, ramp=3, hold=1, lead_in=6)
    # 6 lead-in frames (clip frames 2, 3, 0, 1, 2, 3), then the clip's 4
    assert line.poses.shape == (3 + 1 + 2 * 9 + 1, 72)
    np.testing.assert_array_equal(line.keep, [16, 18, 20, 22])
    np.testing.assert_allclose(line.poses[line.keep], poses, atol=1e-9)
    np.testing.assert_allclose(line.trans[line.keep], trans, atol=1e-12)
    played = line.poses[4::2]  # the ramp's end, the hold, then one solver frame a clip frame
    np.testing.assert_allclose(played[:6], poses[[2, 3, 0, 1, 2, 3]], atol=1e-9)
    np.testing.assert_allclose(line.poses[3], poses[2], atol=1e-9)  # held at the first played
    assert np.abs(line.poses[0, 3:]).max() == 0.0
    np.testing.assert_allclose(line.poses[0, :3], poses[2, :3], atol=1e-12)
    with pytest.raises(ValueError):
        timeline(poses, trans, fps=10.0, lead_in=-1)


def test_lead_in_is_for_looping_clips_only():
    from scanimate.synth.cloth.dressing import lead_in_frames
    from scanimate.synth.motions import MotionClip

    def clip(source):
        return MotionClip("m", np.zeros((12, 72)), np.zeros((12, 3)), 5.0, source, np.arange(12))

    assert lead_in_frames(clip("procedural"), 1.0) == 12
    assert lead_in_frames(clip("procedural"), 0.5) == 6
    assert lead_in_frames(clip("procedural"), 0.0) == 0
    assert lead_in_frames(clip("cmu_01_01"), 1.0) == 0  # a motion file does not loop


def test_cloth_lead_in_reaches_the_solver_settings():
    from scanimate.synth.subject import make_config

    assert make_config("loose-skirt").cloth.lead_in == 0.0
    assert make_config("loose-skirt", cloth_lead_in=1).cloth.lead_in == 1.0
    assert "lead_in" not in make_config("loose", cloth_lead_in=1).cloth.solver_params()
    with pytest.raises(ConfigError, match="lead-in"):
        make_config("loose", cloth_lead_in=-0.5)
@pytest.fixture(scope="module")
def small_clothed():
    from scanimate.body.loaders import load_body_model
    from scanimate.synth.clothed import build_clothed

    body = load_body_model("anny24-small")
    return body, build_clothed(body, np.zeros(body.num_betas), ["tshirt"], 0, 0)


@pytest.mark.parametrize("name", sorted(CLOTH_GARMENTS))
def test_templates_hang_outside_the_body_with_outward_faces(small_clothed, name):
    _, c = small_clothed
    t = build_template(name, c.rest_vertices, c.body_weights, c.weights, c.rest_joints, 0)
    tri = t.vertices[t.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    spec = CLOTH_GARMENTS[name]
    tubes = 2 if spec.kind == "legs" else 1
    per = len(t.vertices) // tubes
    for k in range(tubes):  # faces point away from their own tube's axis
        f = slice(k * len(t.faces) // tubes, (k + 1) * len(t.faces) // tubes)
        axis = t.vertices[k * per:(k + 1) * per].mean(0)
        radial = tri[f].mean(1) - axis
        radial[:, 1] = 0
        assert ((normal[f] * radial).sum(1) > 0).mean() > 0.95
    assert len(t.pin) == spec.pin_rings * spec.around * tubes
    assert t.vertices[t.pin, 1].min() > t.vertices[:, 1].min() + 0.1  # pins at the top
    np.testing.assert_allclose(t.weights.sum(1), 1.0, atol=1e-9)
    if spec.kind == "legs":  # the two legs never cross the mid-plane
        cx = c.rest_joints[0, 0]
        assert (t.vertices[:per, 0] > cx).all() and (t.vertices[per:, 0] < cx).all()


def _cylinder(radius, top, bottom, around=24, rings=8):
    phi = np.linspace(-np.pi, np.pi, around, endpoint=False)
    ys = np.linspace(top, bottom, rings)
    v = np.stack([np.stack([radius * np.cos(phi), np.full(around, y), radius * np.sin(phi)], 1)
                  for y in ys])
    return v.reshape(-1, 3), T.tube_mesh(v)


@pytest.mark.skipif(S.blender_python() is None,
                    reason="no Python with bpy (pip install 'scanimate[sim]', or set "
                           "SCANIMATE_BPY_PYTHON)")
def test_solver_pins_falls_collides_and_caches(tmp_path):
    body_v, body_f = _cylinder(0.10, 0.2, -0.4)
    cloth_v, cloth_f = _cylinder(0.14, 0.2, -0.3, around=32, rings=12)
    frames = 12
    shift = np.zeros((frames, 1, 3))
    shift[:, 0, 0] = np.linspace(0, 0.15, frames)  # the body slides sideways
    inputs = {
        "body_frames": (body_v[None] + shift).astype(np.float32),
        "body_faces": body_f.astype(np.int32),
        "cloth_base": (cloth_v[None] + shift).astype(np.float32),
        "cloth_faces": cloth_f.astype(np.int32),
        "pin": np.arange(32, dtype=np.int32),
        "keep": np.array([0, frames - 1], dtype=np.int32),
        "fps": np.array(24.0),
        "params": np.array(__import__("json").dumps(S.ClothParams(quality=3).solver_params())),
    }
    out = S.run_solver(inputs, tmp_path)
    pos = out["positions"]
    assert pos.shape == (2, len(cloth_v), 3) and not out["cached"]
    np.testing.assert_allclose(pos[1, :32], inputs["cloth_base"][-1, :32], atol=1e-4)
    radial = np.hypot(pos[1, :, 0] - shift[-1, 0, 0], pos[1, :, 2])
    assert radial.min() > 0.10  # outside the collider
    assert pos[1, 32:, 0].mean() < shift[-1, 0, 0]  # the free cloth lags behind
    again = S.run_solver(inputs, tmp_path)
    assert again["cached"]
    np.testing.assert_array_equal(again["positions"], pos)


def test_missing_bpy_is_one_config_error(tmp_path, monkeypatch):
    monkeypatch.setattr(S, "blender_python", lambda: None)
    with pytest.raises(ConfigError, match="need Blender's bpy"):
        S.run_solver({"x": np.zeros(3)}, tmp_path / "cache")
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())

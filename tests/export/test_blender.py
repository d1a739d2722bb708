"""The GLBs in a real client: Blender (``bpy`` 5.0.1 from PyPI, in a process of its own)
imports the rigged avatar and the pose-dependent sequence; the armature, skin weights, actions
and posed frames it evaluates must match the file we meant to write and our own LBS.

``bpy`` pins numpy < 2, so it lives in its own environment: ``$SCANIMATE_BPY_PYTHON``, else
``.venv/bpy/bin/python`` (``make install`` makes it), else this interpreter if it has bpy.
Skipped with the reason when none is found.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from pykdtree.kdtree import KDTree

from scanimate.body import JOINT_NAMES, PARENTS, lbs
from scanimate.cli import main
from scanimate.data.meshio import read_mesh
from scanimate.export import blender_check
from scanimate.export.gltf import read_rigged_glb, write_animated_glb, write_rigged_glb
from tests.view.tiny import tiny_run

ROOT = Path(__file__).resolve().parents[2]
MOTION = ["--motion", "cmu_01_01", "--frames", "0:240", "--stride", "24"]
TOL_M = 1e-3  # 1 mm


def bpy_python() -> str:
    """An interpreter with bpy, or skip."""
    env = os.environ.get("SCANIMATE_BPY_PYTHON")
    if env:
        return env
    own = ROOT / ".venv" / "bpy"
    if (own / "bin" / "python").is_file() and list(own.glob("lib/python*/site-packages/bpy")):
        return str(own / "bin" / "python")
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    pytest.skip("no bpy (Blender as a Python module): make install puts it in .venv/bpy "
                "(python3 -m venv .venv/bpy && .venv/bpy/bin/pip install bpy==5.0.1)")


def blender_reports(jobs: list[dict], tmp: Path) -> list[dict]:
    """Run blender_check.py on the jobs; returns per job {"meta": dict, name: array}."""
    request = tmp / "request.json"
    request.write_text(json.dumps(jobs))
    proc = subprocess.run([bpy_python(), blender_check.__file__, str(request)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = []
    for job in jobs:
        with np.load(job["out"]) as data:
            report = {k: data[k] for k in data.files}
        report["meta"] = json.loads(str(report["meta"]))
        out.append(report)
    return out


def from_blender(points: np.ndarray) -> np.ndarray:
    """Blender's z-up world -> glTF's y-up: (x, y, z) -> (x, z, -y)."""
    return np.stack([points[:, 0], points[:, 2], -points[:, 1]], axis=1)


def our_lbs(rig, poses: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(N, V, 3) the file's mesh posed by scanimate.body.lbs with the file's (top-4) weights."""
    transforms, _ = lbs.pose_transforms(torch.tensor(poses), torch.tensor(rig.rest_joints),
                                        PARENTS)
    verts = lbs.lbs(torch.tensor(rig.vertices)[None].expand(len(poses), -1, -1),
                    torch.tensor(rig.weights), transforms)
    return verts.numpy() + trans[:, None]


@pytest.fixture(scope="module")
def blender(tiny_subject, tmp_path_factory):
    bpy_python()  # skip before any training when there is no Blender
    tmp = tmp_path_factory.mktemp("blender")
    run = tiny_run(tiny_subject, tmp_path_factory.getbasetemp())
    rigged, seq = tmp / "avatar.glb", tmp / "sequence.glb"
    assert main(["export", str(run), "--out", str(rigged), "--res", "32", *MOTION,
                 "--motion", "cmu_01_03", "--held-out"]) == 0
    assert main(["animate", str(run), "--motion", "cmu_01_01", "--frames", "0:240",
                 "--stride", "80", "--res", "32", "--sequence", str(seq), "--out",
                 str(tmp / "anim"), "--quiet"]) == 0
    rig = read_rigged_glb(rigged)
    # the same rig written z up in centimetres (the --up / --scale conversion)
    zup = tmp / "avatar_zup_cm.glb"
    clip = read_rigged_glb(rigged, "cmu_01_01")
    from scanimate.export.rig import motion_clips

    clips = motion_clips(["cmu_01_01"], None, "0:240", 24)
    write_rigged_glb(zup, rig.vertices, rig.faces, rig.colors, rig.weights, rig.rest_joints,
                     PARENTS, JOINT_NAMES, animations=clips, up="z", scale=100.0)
    # and with a baked texture atlas instead of vertex colours
    from scanimate.export.atlas import bake_atlas

    atlas = bake_atlas(rig.vertices, rig.faces, rig.colors, texels=8)
    textured = tmp / "avatar_atlas.glb"
    write_rigged_glb(textured, rig.vertices, rig.faces, rig.colors, rig.weights,
                     rig.rest_joints, PARENTS, JOINT_NAMES, atlas=atlas)
    fps = 1.0 / (clip.times[1] - clip.times[0])
    keys = [0, 3, len(clip.times) - 1]
    anim = json.loads((tmp / "anim" / "motion.json").read_text())
    # the frames as one node per frame whatever their topology ("auto" picks morph targets
    # when every frame happens to share one), and three frames of one topology as morphs
    frames = [read_mesh(p) for p in sorted((tmp / "anim").glob("frame_*.ply"))]
    seq = tmp / "sequence_nodes.glb"
    write_animated_glb(seq, [(m.vertices, m.faces, m.colors) for m in frames], anim["fps"],
                       mode="nodes")
    base = frames[0]
    morphs = [(base.vertices + [0.1 * k, 0.02 * k * k, 0.0], base.faces, base.colors)
              for k in range(3)]
    morph = tmp / "sequence_morph.glb"
    assert write_animated_glb(morph, morphs, anim["fps"], mode="auto") == "morph"
    jobs = [
        {"glb": str(rigged), "out": str(tmp / "rigged.npz"),
         "evaluate": [{"animation": "cmu_01_01", "time": k / fps} for k in keys]},
        {"glb": str(zup), "out": str(tmp / "zup.npz"),
         "evaluate": [{"animation": "cmu_01_01", "time": k / fps} for k in keys]},
        {"glb": str(seq), "out": str(tmp / "seq.npz"),
         "evaluate": [{"animation": None, "time": (k + 0.25) / anim["fps"]}
                      for k in range(anim["frames"])]},
        {"glb": str(textured), "out": str(tmp / "atlas.npz"), "evaluate": []},
        {"glb": str(morph), "out": str(tmp / "morph.npz"),
         "evaluate": [{"animation": None, "time": t / anim["fps"]} for t in (0, 1, 2, 1.25)]},
    ]
    reports = blender_reports(jobs, tmp)
    return {"tmp": tmp, "rig": rig, "clips": clips, "keys": keys, "fps": fps,
            "anim": anim, "reports": reports, "atlas": atlas, "morphs": morphs}


def _skinned(report) -> str:
    (mesh,) = [m for m in report["meta"]["meshes"] if "ARMATURE" in m["modifiers"]]
    return mesh["name"]


def test_armature_and_weights(blender):
    report, rig = blender["reports"][0], blender["rig"]
    (arm,) = report["meta"]["armatures"]
    assert sorted(arm["bones"]) == sorted(JOINT_NAMES) and len(arm["bones"]) == 24
    parent_of = dict(zip(arm["bones"], arm["parents"], strict=True))
    assert [parent_of[j] for j in JOINT_NAMES] == [JOINT_NAMES[p] if p >= 0 else None
                                                   for p in PARENTS]
    name = _skinned(report)
    rest = from_blender(report[f"rest/{name}"])
    dist, order = KDTree(rest).query(rig.vertices)  # Blender may reorder vertices
    assert dist.max() < 1e-5 and len(np.unique(order)) == len(rig.vertices)
    groups = next(m["groups"] for m in report["meta"]["meshes"] if m["name"] == name)
    weights = report[f"weights/{name}"][order][:, [groups.index(j) for j in JOINT_NAMES]]
    assert np.abs(weights - rig.weights).max() < 1e-5
    assert np.allclose(weights.sum(1), 1.0, atol=1e-5)


def test_one_action_per_motion_with_its_frames_and_rate(blender):
    meta, rig = blender["reports"][0]["meta"], blender["rig"]
    assert set(meta["actions"]) == set(rig.animation_names)
    assert len(rig.animation_names) >= 4  # two CMU clips and the held-out sequences
    for name in rig.animation_names:
        clip = read_rigged_glb(blender["tmp"] / "avatar.glb", name)
        action = meta["actions"][name]
        assert action["keys"] == len(clip.times), name
        frames = np.array(action["key_frames"])
        # key k at k / fps seconds lands on Blender frame k * scene_fps / fps
        assert np.allclose(frames, clip.times * meta["fps"], atol=1e-3), name
    assert meta["actions"]["cmu_01_01"]["keys"] == 10  # 240 frames every 24th


def test_posed_frames_match_our_lbs(blender):
    report, rig, clip = blender["reports"][0], blender["rig"], blender["clips"][0]
    name = _skinned(report)
    rest = from_blender(report[f"rest/{name}"])
    _, order = KDTree(rest).query(rig.vertices)
    keys = blender["keys"]
    ours = our_lbs(rig, clip.poses[keys], clip.trans[keys])
    errors = []
    for k in range(len(keys)):
        theirs = from_blender(report[f"eval{k}/{name}"])[order]
        errors.append(np.abs(theirs - ours[k]).max())
    assert max(errors) < TOL_M, errors
    # and the poses are not the rest pose: the check can fail
    assert np.abs(ours[1] - rig.vertices).max() > 0.05


def test_z_up_centimetres(blender):
    report, rig, clip = blender["reports"][1], blender["rig"], blender["clips"][0]
    name = _skinned(report)
    keys = blender["keys"]
    ours = our_lbs(rig, clip.poses[keys], clip.trans[keys])
    zup = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    rest = from_blender(report[f"rest/{name}"])
    _, order = KDTree(rest).query(100.0 * rig.vertices @ zup.T)
    for k in range(len(keys)):
        theirs = from_blender(report[f"eval{k}/{name}"])[order]
        assert np.abs(theirs - 100.0 * ours[k] @ zup.T).max() < 100 * TOL_M
    # the file's up is +z: the head (highest rest joint) is at large z before Blender's turn
    assert (rest[:, 2].max() - rest[:, 2].min()) > 100.0  # centimetres: over a metre tall


def test_pose_dependent_sequence(blender):
    report, anim = blender["reports"][2], blender["anim"]
    meshes = sorted((blender["tmp"] / "anim").glob("frame_*.ply"))
    assert len(meshes) == anim["frames"] == 3
    for k, path in enumerate(meshes):
        shown = [key for key in report if key.startswith(f"eval{k}/")]
        assert len(shown) == 1, shown  # exactly one frame's mesh is visible at a time
        theirs = from_blender(report[shown[0]])
        mesh = read_mesh(path)
        assert theirs.shape == mesh.vertices.shape
        dist, _ = KDTree(theirs).query(mesh.vertices)
        assert dist.max() < TOL_M


def test_morph_sequence(blender):
    report, morphs = blender["reports"][4], blender["morphs"]
    (name,) = {key.split("/")[1] for key in report if key.startswith("eval")}
    for k in range(3):  # at the key times, frame k exactly
        np.testing.assert_allclose(from_blender(report[f"eval{k}/{name}"]), morphs[k][0],
                                   atol=TOL_M)
    # between keys the targets' weights are interpolated linearly
    between = 0.75 * morphs[1][0] + 0.25 * morphs[2][0]
    np.testing.assert_allclose(from_blender(report[f"eval3/{name}"]), between, atol=TOL_M)


def test_texture_atlas(blender):
    report, atlas = blender["reports"][3], blender["atlas"]
    (mesh,) = [m for m in report["meta"]["meshes"] if "ARMATURE" in m["modifiers"]]
    assert mesh["vertices"] == len(atlas.source) and mesh["uv_layers"]
    (image,) = mesh["images"]
    assert image["size"] == [atlas.image.shape[1], atlas.image.shape[0]]
    assert "Base Color" in image["to"]  # the atlas drives the material's colour

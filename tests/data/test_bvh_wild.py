"""BVH files from the wild: other skeleton namings (chosen by joint names), z-up and centimetre
worlds, ``Frames:`` off by one, and ``--joint-map FILE`` on the commands.

Every test BVH is the shipped CMU clip rewritten: joints renamed to another naming and, for the
z-up / unit variants, the whole world rotated and scaled (offsets, end sites, root positions,
and every local rotation conjugated), so retargeting must give the original clip's motion.
"""

from __future__ import annotations

import json
import logging
import re
import types
from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from scanimate.body import lbs
from scanimate.body.loaders import load_body_model
from scanimate.body.skeleton import JOINT_INDEX, PARENTS
from scanimate.data import retarget
from scanimate.data.bvh import read_bvh, world_pose
from scanimate.data.motion import builtin_motion_path, load_motion
from scanimate.data.retarget import (
    SHIPPED_JOINT_MAPS,
    choose_joint_map,
    load_joint_map,
    retarget_bvh,
)
from scanimate.errors import InputError
from tests.data.test_bvh import CHECKED_BONES, largest_angle

Z_UP = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # y-up world -> z-up world
CGSPEED_M = 0.0254 / 0.45  # metres per cgspeed unit
# name, target map, world rotation, scale (file units per cgspeed unit), unit, up, prefix
VARIANTS = {
    "biovision_cm": ("biovision", np.eye(3), CGSPEED_M / 0.01, "cm", "y", None),
    "mixamo_cm": ("mixamo", np.eye(3), CGSPEED_M / 0.01, "cm", "y", None),
    "mixamo_plain_m_zup": ("mixamo", Z_UP, CGSPEED_M, "m", "z", "mixamorig:"),
    "biped_inch_zup": ("biped", Z_UP, CGSPEED_M / 0.0254, "inch", "z", None),
    "cmu_zup": ("cmu", Z_UP, 1.0, "cgspeed (1/0.45 inch)", "z", None),
}


def first_name(value) -> str | None:
    return value[0] if isinstance(value, list) else value


def write_bvh(path, bvh, names, frames_header=None) -> None:
    """Write ``bvh`` with joint ``names``: root X/Y/Z position + Z/Y/X rotation, others Z/Y/X."""
    children = {j: [c for c in range(bvh.num_joints) if bvh.parents[c] == j]
                for j in range(bvh.num_joints)}
    lines = ["HIERARCHY"]

    def joint(j, depth):
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET " + " ".join(f"{v:.6f}" for v in bvh.offsets[j]))
        chans = "Zrotation Yrotation Xrotation"
        lines.append(f"{pad}  CHANNELS " + (f"6 Xposition Yposition Zposition {chans}"
                                            if j == 0 else f"3 {chans}"))
        for c in children[j]:
            joint(c, depth + 1)
        if j in bvh.end_sites:
            end = " ".join(f"{v:.6f}" for v in bvh.end_sites[j])
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {end}",
                          f"{pad}  }}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    frames = bvh.num_frames
    euler = Rotation.from_matrix(bvh.rotations.reshape(-1, 3, 3)).as_euler("ZYX", degrees=True)
    euler = euler.reshape(frames, bvh.num_joints * 3)
    root = bvh.translations[:, 0] - bvh.offsets[0]
    lines += ["MOTION", f"Frames: {frames if frames_header is None else frames_header}",
              f"Frame Time: {bvh.frame_time:.7f}"]
    lines += [" ".join(f"{v:.7f}" for v in np.concatenate([root[f], euler[f]]))
              for f in range(frames)]
    path.write_text("\n".join(lines) + "\n")


def transformed(bvh, world: np.ndarray, scale: float):
    """The same motion in a world rotated by ``world`` and scaled by ``scale``."""
    return replace(
        bvh, offsets=scale * bvh.offsets @ world.T,
        end_sites={j: scale * world @ v for j, v in bvh.end_sites.items()},
        rotations=world @ bvh.rotations @ world.T,
        translations=scale * bvh.translations @ world.T)


def renaming(target: str, strip: str | None) -> dict[str, str]:
    """CMU joint name -> name in the ``target`` naming (unmapped joints get ``extra_`` names)."""
    cmu = load_joint_map().joints
    other = load_joint_map(SHIPPED_JOINT_MAPS[target]).joints
    out = {}
    for smpl, name in cmu.items():
        new = first_name(other.get(smpl))
        if new is not None:
            out[name] = new.removeprefix(strip) if strip else new
    return out


@pytest.fixture(scope="module")
def clip():
    bvh = read_bvh(builtin_motion_path("cmu_01_01"))
    every = replace(bvh, rotations=bvh.rotations[::40], translations=bvh.translations[::40],
                    frame_time=bvh.frame_time * 40)
    rest = load_body_model("anny24-small").shape(dtype=torch.float64)[1][0].numpy()
    return every, rest


def posed_joints(poses, transl, rest):
    _, posed = lbs.pose_transforms(torch.as_tensor(poses), torch.as_tensor(rest), PARENTS)
    return posed.numpy() + transl[:, None]


@pytest.fixture(scope="module")
def original(clip):
    bvh, rest = clip
    poses, transl, _ = retarget_bvh(bvh, rest)
    return poses, transl, posed_joints(poses, transl, rest)


def bone_angles(joints, bvh_pos, names, bones) -> dict[str, float]:
    """Largest angle (deg) per SMPL bone between ``joints`` and BVH positions (body world);
    ``names`` gives the CMU name of each BVH joint."""
    out = {}
    for a, c in bones:
        ours = joints[:, JOINT_INDEX[c]] - joints[:, JOINT_INDEX[a]]
        theirs = bvh_pos[:, names.index(names_of(c))] - bvh_pos[:, names.index(names_of(a))]
        out[f"{a}->{c}"] = largest_angle(ours, theirs)
    return out


def names_of(smpl: str) -> str:
    return load_joint_map().joints[smpl]


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_wild_naming_axes_and_units_retarget_like_the_original(tmp_path, clip, original,
                                                               variant, caplog):
    target, world, scale, unit, up, strip = VARIANTS[variant]
    bvh, rest = clip
    rename = renaming(target, strip)
    names = [rename.get(n, f"extra_{n}") for n in bvh.names]
    path = tmp_path / f"{variant}.bvh"
    write_bvh(path, transformed(bvh, world, scale), names)
    with caplog.at_level(logging.INFO, logger="scanimate.data.motion"):
        motion = load_motion(path, body=types.SimpleNamespace(shape=lambda: (None, [
            torch.as_tensor(rest)])))
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1, lines
    assert f"joint map {target} (chosen by its joint names" in lines[0]
    assert f", {up} up," in lines[0] and f"units {unit} (" in lines[0], lines[0]
    assert len(motion) == bvh.num_frames
    joints = posed_joints(motion.poses, motion.trans, rest)
    # the existing test's check: each SMPL bone points along its BVH bone (here through the
    # written file, its world taken back to y up and metres by hand)
    written = read_bvh(path)
    _, pos = world_pose(written)
    pos = pos @ world / scale
    cmu_names = [dict(zip(names, bvh.names, strict=True))[n] for n in written.names]
    other = load_joint_map(SHIPPED_JOINT_MAPS[target]).joints
    bones = [(a, c) for a, c in CHECKED_BONES if other.get(a) and other.get(c)]
    angles = bone_angles(joints, pos, cmu_names, bones)
    assert max(angles.values()) < 10.0, angles
    # and the same bones as the original clip's retargeting
    for a, c in bones:
        ours = joints[:, JOINT_INDEX[c]] - joints[:, JOINT_INDEX[a]]
        theirs = original[2][:, JOINT_INDEX[c]] - original[2][:, JOINT_INDEX[a]]
        cos = np.sum(ours * theirs, -1) / np.linalg.norm(ours, axis=-1)
        cos /= np.linalg.norm(theirs, axis=-1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.5, (a, c)
    # the hips land where the original's do (world, metres): units and up axis converted
    np.testing.assert_allclose(joints[:, [1, 2]].mean(1), original[2][:, [1, 2]].mean(1),
                               atol=2e-3)
    if target != "biovision":  # every SMPL joint mapped as CMU's: the very same motion
        np.testing.assert_allclose(motion.poses, original[0], atol=1e-4)


def test_frames_header_one_short_warns_and_uses_every_line(tmp_path, clip):
    bvh, rest = clip
    path = tmp_path / "biovision.bvh"
    rename = renaming("biovision", None)
    write_bvh(path, bvh, [rename.get(n, f"extra_{n}") for n in bvh.names],
              frames_header=bvh.num_frames - 1)
    with pytest.warns(UserWarning, match=r"biovision.bvh: 'Frames: \d+' but \d+ frame lines"):
        read = read_bvh(path)
    assert read.num_frames == bvh.num_frames
    path.write_text(path.read_text().replace(f"Frames: {bvh.num_frames - 1}",
                                             f"Frames: {bvh.num_frames - 3}"))
    with pytest.raises(InputError, match="malformed BVH: 'Frames"):
        read_bvh(path)


def test_unknown_skeleton_asks_for_a_joint_map(tmp_path, clip):
    bvh, rest = clip
    odd = replace(bvh, names=[f"bone{i}" for i in range(bvh.num_joints)])
    with pytest.raises(InputError, match="unknown BVH skeleton.*--joint-map FILE") as info:
        retarget_bvh(odd, rest, source="odd.bvh")
    assert "odd.bvh" in str(info.value) and "\n" not in str(info.value)


def test_two_maps_that_fit_equally_are_ambiguous(tmp_path, clip, monkeypatch):
    bvh, _ = clip
    joints = load_joint_map().joints
    swapped = {k.replace("left", "@").replace("right", "left").replace("@", "right"): v
               for k, v in joints.items()}
    mirror = tmp_path / "mirror_joint_map.json"
    mirror.write_text(json.dumps({"joints": swapped}))
    monkeypatch.setitem(retarget.SHIPPED_JOINT_MAPS, "mirror", mirror)
    with pytest.raises(InputError, match="x.bvh: ambiguous BVH skeleton: joint maps cmu and "
                                         "mirror both fit.*--joint-map FILE"):
        choose_joint_map(bvh, "x.bvh")
    # a map that fits with fewer joints does not compete
    smaller = tmp_path / "small_joint_map.json"
    smaller.write_text(json.dumps({"joints": {"pelvis": "Hips", "left_hip": "RightUpLeg"}}))
    monkeypatch.setitem(retarget.SHIPPED_JOINT_MAPS, "mirror", smaller)
    assert choose_joint_map(bvh)[0].name == "cmu"


def test_namespace_and_case_and_alternatives_match(clip):
    bvh, _ = clip
    names = ["Rig1:" + n.lower() if n != "Hips" else "Hips" for n in bvh.names]
    jmap = load_joint_map({"joints": {"pelvis": ["NoHips", "Hips"], "left_hip": "LeftUpLeg",
                                      "left_hand": "Missing"}, "optional": ["left_hand"]})
    idx, missing = retarget.match_joints(jmap, replace(bvh, names=names))
    assert missing == [] and idx == {0: 0, 1: bvh.index("LeftUpLeg")}


@pytest.mark.parametrize("command", ["animate", "export"])
def test_joint_map_option_on_the_commands(tmp_path, clip, monkeypatch, capsys, command):
    from scanimate import cli
    from scanimate.animate import avatar as avatar_module
    from scanimate.export import command as export_command

    bvh, rest = clip
    body = types.SimpleNamespace(shape=lambda: (None, [torch.as_tensor(rest)]))
    fake = types.SimpleNamespace(subject=types.SimpleNamespace(body=body))
    monkeypatch.setattr(avatar_module, "Avatar", lambda *a, **k: fake)
    monkeypatch.setattr(export_command, "rigged_avatar", lambda *a, **k: (None,) * 4)
    path = tmp_path / "walk.bvh"
    rename = renaming("mixamo", None)
    write_bvh(path, bvh, [rename.get(n, f"extra_{n}") for n in bvh.names])
    out = ["--out", str(tmp_path / ("anim" if command == "animate" else "a.glb"))]
    bad = tmp_path / "bad_map.json"
    bad.write_text(json.dumps({"joints": {"pelvis": "mixamorig:Hips", "left_pinky": "X"}}))
    wrong = tmp_path / "cmu_copy.json"
    wrong.write_text(SHIPPED_JOINT_MAPS["cmu"].read_text())
    for jmap, words in ((bad, "bad_map.json: .*unknown SMPL joints: left_pinky"),
                        (wrong, "walk.bvh: BVH lacks joints the joint map needs: LFingers.*"
                                "cmu_copy.json"),
                        (tmp_path / "none.json", "none.json: cannot read joint map")):
        code = cli.main([command, str(tmp_path / "run"), "--motion", str(path), *out,
                         "--joint-map", str(jmap)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and err[0].startswith("scanimate: error:"), err
        assert re.search(words, err[0]), err[0]
    # a joint map is for BVH motions only
    npz = tmp_path / "m.npz"
    np.savez(npz, poses=np.zeros((2, 72)), trans=np.zeros((2, 3)), mocap_framerate=30)
    assert cli.main([command, str(tmp_path / "run"), "--motion", str(npz), *out,
                     "--joint-map", str(bad)]) == 2
    assert ".bvh motions only" in capsys.readouterr().err

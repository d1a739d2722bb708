"""What the rigged export is made of: the avatar's canonical mesh unposed to the bind pose, and
the clips it carries (named motions and the subject's held-out sequences)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from scanimate.export.animation import RigAnimation


def rigged_avatar(avatar, resolution: int = 128, with_canonical: bool = False):
    """(rest vertices (V, 3) metres, faces (F, 3), colours (V, 3) sRGB or None, weights (V, 24))
    of the avatar's canonical mesh, unposed to the T-pose bind pose with the weights of g^c;
    with ``with_canonical`` also the canonical-pose vertices (V, 3) (where the colour field is
    evaluated)."""
    import torch

    from scanimate.body import lbs

    canon_pose = avatar.space.pose
    verts, faces, _ = avatar.canonical_mesh(canon_pose, resolution)
    x = torch.as_tensor(verts, dtype=torch.float32)[None]
    with torch.no_grad():
        w = avatar.forward_net(x.to(avatar.device)).cpu()
    rest_to_canon, _ = lbs.pose_transforms(torch.as_tensor(canon_pose, dtype=torch.float32)[None],
                                           avatar.rest_joints, avatar.subject.body.parents)
    rest = lbs.inverse_lbs(x, w, rest_to_canon)[0].double().numpy()
    colors = avatar.colors(verts, canon_pose)
    weights = w[0].double().numpy().astype(np.float64)
    if with_canonical:
        return rest, faces, colors, weights, verts
    return rest, faces, colors, weights


def motion_clips(motions: Sequence[str], body, frames: str | None = None, stride: int = 1,
                 joint_map: Path | None = None) -> list[RigAnimation]:
    """One clip per motion (a built-in name or a file, see :func:`load_motion`), each cut to
    ``frames`` (A:B) and ``stride``; named by the built-in name or the file's stem (made unique).
    """
    from scanimate.animate.command import parse_range
    from scanimate.data.motion import load_motion

    clips: list[RigAnimation] = []
    for spec in motions:
        motion = load_motion(spec, body=body, joint_map=joint_map)
        start, stop = parse_range(frames, len(motion))
        motion = motion.slice(start, stop, stride)
        name = spec if not Path(spec).suffix and not Path(spec).is_dir() else Path(spec).stem
        taken = {c.name for c in clips}
        unique, k = name, 2
        while unique in taken:
            unique, k = f"{name}_{k}", k + 1
        clips.append(RigAnimation(unique, motion.poses, motion.trans, motion.fps))
    return clips


def held_out_clips(subject_dir: str | Path, splits: Sequence[str] = ("interp", "extrap")
                   ) -> list[RigAnimation]:
    """The subject's held-out fits as clips: one per split and sequence ("interp_walk"), frames
    in order, one key each, at the sequence's fps (subject.json ``motions.<seq>.fps``, else
    ``fps``, else 30); translations in metres."""
    from scanimate.data.dataset import SubjectDataset
    from scanimate.data.subject_dir import parse_frame_id
    from scanimate.data.units import UNITS

    ds = SubjectDataset(subject_dir)
    default_fps = ds.info.fps or 30.0
    motions = ds.info.motions
    scale = UNITS.get(ds.units, 1.0)
    clips = []
    for split in splits:
        by_seq: dict[str, list[tuple[int, str]]] = {}
        for fid in ds.splits.get(split, []):
            seq, index = parse_frame_id(fid)
            by_seq.setdefault(seq, []).append((index, fid))
        for seq, items in sorted(by_seq.items()):
            poses, trans = [], []
            for _, fid in sorted(items):
                pose, transl, _ = ds.dir.read_fit(fid)  # the fit alone, not the scan
                poses.append(pose)
                trans.append(transl * scale)
            fps = float((motions.get(seq) or {}).get("fps", default_fps))
            clips.append(RigAnimation(f"{split}_{seq}", np.array(poses), np.array(trans), fps))
    return clips

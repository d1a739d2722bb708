"""``scanimate export RUN --out avatar.glb [--res R] [--motion M [--frames A:B] [--stride N]]``:
the rigged avatar as one skinned GLB that Blender imports and poses.

One fixed-topology mesh is extracted at the canonical pose, its skinning weights come from the
learned forward field g^c, and it is unposed to the T-pose bind pose (inverse LBS with those
weights), so the file's 24-joint skeleton (SMPL names and parents, joint frames aligned with the
world at rest) reproduces our LBS. An optional motion becomes the file's animation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scanimate.errors import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help="a run directory, as the train command writes it")
    parser.add_argument("--out", type=Path, required=True, help="the .glb to write")
    parser.add_argument("--res", type=int, default=128, help="mesh on ~R^3 cubic cells")
    parser.add_argument("--motion", default=None, help="optional animation (see animate)")
    parser.add_argument("--frames", default=None, help="frame range A:B of the motion")
    parser.add_argument("--joint-map", type=Path, default=None, metavar="FILE",
                        help="BVH only: JSON mapping SMPL joint names to the motion's joints "
                             "(default: chosen from the shipped maps by the joint names)")
    parser.add_argument("--stride", type=int, default=1)
    parser.add_argument("--device", default="auto")


def rigged_avatar(avatar, resolution: int = 128):
    """(rest vertices, faces, colours, weights (V, 24)) of the avatar's canonical mesh."""
    import numpy as np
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
    return rest, faces, colors, w[0].double().numpy().astype(np.float64)


def run(args: argparse.Namespace) -> int:
    from scanimate.animate.avatar import Avatar
    from scanimate.animate.command import parse_range
    from scanimate.body import JOINT_NAMES
    from scanimate.export.gltf import write_rigged_glb
    from scanimate.utils.device import resolve_device

    if args.out.suffix.lower() != ".glb":
        raise ConfigError(f"--out must end in .glb, got {args.out.name}")
    if args.stride < 1 or args.res < 16:
        raise ConfigError("--stride must be >= 1 and --res >= 16")
    avatar = Avatar(args.run, resolve_device(args.device))
    rest, faces, colors, weights = rigged_avatar(avatar, args.res)
    poses = trans = None
    fps = 30.0
    if args.motion:
        from scanimate.data.motion import load_motion

        motion = load_motion(args.motion, body=avatar.subject.body,
                             joint_map=args.joint_map)
        start, stop = parse_range(args.frames, len(motion))
        motion = motion.slice(start, stop, args.stride)
        poses, trans, fps = motion.poses, motion.trans, motion.fps
    write_rigged_glb(args.out, rest, faces, colors, weights, avatar.rest_joints.numpy(),
                     avatar.subject.body.parents, JOINT_NAMES, poses=poses, trans=trans,
                     fps=fps)
    frames = 0 if poses is None else len(poses)
    print(f"wrote {args.out}: {len(rest)} vertices, 24 joints, {frames} animation frames")
    return 0

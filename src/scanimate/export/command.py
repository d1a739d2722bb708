"""``scanimate export RUN --out avatar.glb [--res R] [--motion M ...] [--held-out] [--up y|z]
[--scale S] [--texture-atlas TEXELS]``: the rigged avatar as one skinned GLB that Blender and
three.js import and pose. glTF 2.0 only: there is no FBX writer (Blender, Unreal, Unity and the
web import GLB directly).

One fixed-topology mesh is extracted at the canonical pose, its skinning weights come from the
learned forward field g^c, and it is unposed to the T-pose bind pose (inverse LBS with those
weights), so the file's 24-joint skeleton (SMPL names and parents, joint frames aligned with the
world at rest) reproduces our LBS. Each motion becomes one named animation (a Blender action).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scanimate.errors import ConfigError
from scanimate.export.rig import rigged_avatar

__all__ = ["add_arguments", "rigged_avatar", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help="a run directory, as the train command writes it")
    parser.add_argument("--out", type=Path, required=True,
                        help="the .glb to write (glTF 2.0 binary; there is no FBX export)")
    parser.add_argument("--res", type=int, default=128, help="mesh on ~R^3 cubic cells")
    parser.add_argument("--motion", action="append", default=None,
                        help="an animation (see animate); repeat for several, one glTF "
                             "animation (Blender action) each")
    parser.add_argument("--frames", default=None, help="frame range A:B of each motion")
    parser.add_argument("--joint-map", type=Path, default=None, metavar="FILE",
                        help="BVH only: JSON mapping SMPL joint names to the motion's joints "
                             "(default: chosen from the shipped maps by the joint names)")
    parser.add_argument("--stride", type=int, default=1)
    parser.add_argument("--held-out", action="store_true",
                        help="also one animation per held-out sequence of the subject "
                             "(interp_<seq>, extrap_<seq>)")
    parser.add_argument("--up", choices=("y", "z"), default="y",
                        help="up axis of the file's coordinates: y (glTF's convention; "
                             "Blender, Unreal and three.js convert it themselves) or z (for "
                             "tools that read the coordinates as they are)")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="length unit multiplier: 1 = metres (glTF's unit), 100 = "
                             "centimetres")
    parser.add_argument("--texture-atlas", type=int, default=0, metavar="TEXELS",
                        help="also bake the colour field into a UV texture atlas, TEXELS "
                             "pixels per triangle cell (e.g. 8; 0 = vertex colours only)")
    parser.add_argument("--device", default="auto")


def check_export_args(args: argparse.Namespace) -> None:
    """One-line errors for bad options (before anything is loaded)."""
    import math

    if args.out.suffix.lower() != ".glb":
        raise ConfigError(f"--out must end in .glb (glTF binary; no FBX), got {args.out.name}")
    if args.stride < 1 or args.res < 16:
        raise ConfigError("--stride must be >= 1 and --res >= 16")
    if not (math.isfinite(args.scale) and args.scale > 0):
        raise ConfigError(f"--scale must be a positive number, got {args.scale}")
    if args.texture_atlas and not 4 <= args.texture_atlas <= 64:
        raise ConfigError(f"--texture-atlas must be 0 or 4..64 texels, got {args.texture_atlas}")


def run(args: argparse.Namespace) -> int:
    from scanimate.animate.avatar import Avatar
    from scanimate.body import JOINT_NAMES
    from scanimate.export.gltf import write_rigged_glb
    from scanimate.export.rig import held_out_clips, motion_clips
    from scanimate.utils.device import resolve_device

    check_export_args(args)
    avatar = Avatar(args.run, resolve_device(args.device))
    clips = motion_clips(args.motion or [], avatar.subject.body, args.frames, args.stride,
                         args.joint_map)
    if args.held_out:
        clips += held_out_clips(avatar.subject.root)
    atlas = None
    if args.texture_atlas:
        from scanimate.export.atlas import bake_atlas

        if avatar.texture is None:  # told before the surface is extracted
            raise ConfigError("--texture-atlas needs a colour field; this run has none (its "
                              "scans had no vertex colours)", args.run)
        rest, faces, colors, weights, canonical = rigged_avatar(avatar, args.res,
                                                                with_canonical=True)
        pose = avatar.space.pose
        atlas = bake_atlas(canonical, faces, colors,
                           color_fn=lambda p: avatar.colors(p, pose), texels=args.texture_atlas)
    else:
        rest, faces, colors, weights = rigged_avatar(avatar, args.res)
    write_rigged_glb(args.out, rest, faces, colors, weights, avatar.rest_joints.numpy(),
                     avatar.subject.body.parents, JOINT_NAMES, animations=clips, up=args.up,
                     scale=args.scale, atlas=atlas)
    frames = sum(len(c.poses) for c in clips)
    extra = f", {atlas.image.shape[1]}x{atlas.image.shape[0]} texture atlas" if atlas else ""
    print(f"wrote {args.out}: {len(rest)} vertices, 24 joints, {len(clips)} animation(s) "
          f"({frames} frames), {args.up} up, scale {args.scale:g}{extra}")
    return 0

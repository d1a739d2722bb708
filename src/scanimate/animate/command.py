"""``scanimate animate RUN_DIR --motion FILE --out DIR [--stride N] [--frames A:B] [--res R]``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from scanimate.errors import ConfigError, InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help="a run directory, as the train command writes it")
    parser.add_argument("--motion", required=True,
                        help="motion file (.bvh, AMASS .npz, CAPE frame folder) or a built-in "
                             "name (cmu_01_01, cmu_01_03)")
    parser.add_argument("--out", type=Path, required=True, help="output folder for the meshes")
    parser.add_argument("--joint-map", type=Path, default=None, metavar="FILE",
                        help="BVH only: JSON mapping SMPL joint names to the file's joints "
                             "(default: chosen from the shipped maps by the joint names)")
    parser.add_argument("--stride", type=int, default=1, help="take every N-th frame")
    parser.add_argument("--frames", default=None, help="frame range A:B of the motion")
    parser.add_argument("--fps", type=float, default=None, help="resample the motion first")
    parser.add_argument("--res", type=int, default=128, help="mesh on ~R^3 cubic cells")
    parser.add_argument("--format", choices=("ply", "obj", "glb"), default="ply",
                        help="per-frame mesh format (GLB carries COLOR_0 for Blender)")
    parser.add_argument("--sequence", type=Path, default=None,
                        help="also write the whole motion as one animated GLB here")
    parser.add_argument("--device", default="auto")
    parser.add_argument("--batch", type=int, default=0,
                        help="frames whose grids are evaluated together (0: 4 on a GPU, 1 on "
                             "the CPU)")
    parser.add_argument("--overlap", choices=("auto", "on", "off"), default="auto",
                        help="finish each group's meshes (marching cubes, skinning, colours) "
                             "in a second thread while the next group's grids are evaluated "
                             "(auto: on a GPU)")
    parser.add_argument("--quiet", action="store_true")


def parse_range(text: str | None, n: int) -> tuple[int, int]:
    if text is None:
        return 0, n
    try:
        a, b = text.split(":")
        start = int(a) if a else 0
        stop = int(b) if b else n
    except ValueError as exc:
        raise ConfigError(f"--frames must look like A:B, got {text!r}") from exc
    start, stop = max(0, start), min(n, stop)
    if start >= stop:
        raise ConfigError(f"--frames {text} selects no frame of a {n}-frame motion")
    return start, stop


def run(args: argparse.Namespace) -> int:
    from scanimate.animate.avatar import Avatar
    from scanimate.data.motion import load_motion, resample
    from scanimate.export.gltf import write_animated_glb
    from scanimate.utils.device import resolve_device
    from scanimate.utils.io import atomic_write_json
    from scanimate.utils.progress import progress_bar

    if args.stride < 1:
        raise ConfigError("--stride must be >= 1")
    if args.res < 16:
        raise ConfigError("--res must be >= 16")
    if args.batch < 0:
        raise ConfigError("--batch must be >= 0")
    device = resolve_device(args.device)
    avatar = Avatar(args.run, device)
    batch = args.batch or (4 if device.type == "cuda" else 1)
    motion = load_motion(args.motion, body=avatar.subject.body, joint_map=args.joint_map)
    if args.fps:
        motion = resample(motion, args.fps)
    if len(motion) == 0:
        raise InputError("motion has no frames", args.motion)
    start, stop = parse_range(args.frames, len(motion))
    motion = motion.slice(start, stop, args.stride)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    evals, sequence = [], []
    bar = progress_bar(total=len(motion), desc="animate", disable=args.quiet, mininterval=1.0)
    overlap = {"auto": None, "on": True, "off": False}[args.overlap]
    meshes = avatar.stream_meshes(list(motion.poses), list(motion.trans), resolution=args.res,
                                  batch=batch, overlap=overlap,
                                  motions=avatar.sequence_motions(motion.poses, motion.trans,
                                                                  motion.fps))
    for i, posed in enumerate(meshes):
        _write_frame(out, i, posed, args, sequence)
        evals.append(posed.stats.evaluations)
        bar.update(1)
    bar.close()
    seconds = time.perf_counter() - t0
    if args.sequence is not None:
        mode = write_animated_glb(args.sequence, sequence, motion.fps)
        print(f"wrote {args.sequence} ({len(sequence)} frames, {mode} animation)")
    atomic_write_json(out / "motion.json", {
        "fps": motion.fps, "frames": len(motion), "source": str(args.motion),
        "first_frame": start, "stride": args.stride, "resolution": args.res,
        "seconds_per_frame": seconds / len(motion),
        "sdf_evaluations_per_frame": float(sum(evals) / len(evals)),
    })
    print(f"wrote {len(motion)} meshes to {out} ({seconds / len(motion):.2f} s per frame at "
          f"{args.res}^3, {motion.fps:g} fps)")
    return 0


def _write_frame(out: Path, i: int, posed, args: argparse.Namespace, sequence: list) -> None:
    """Frame ``i``'s mesh as ``frame_IIIII.<format>``, kept for ``--sequence`` when asked."""
    from scanimate.data.meshio import Mesh, write_mesh
    from scanimate.export.gltf import write_glb

    path = out / f"frame_{i:05d}.{args.format}"
    if args.format == "glb":
        write_glb(path, posed.vertices, posed.faces, posed.colors)
    else:
        write_mesh(path, Mesh(posed.vertices, posed.faces, posed.colors))
    if args.sequence is not None:
        sequence.append((posed.vertices, posed.faces, posed.colors))

"""Meshes per second when animating a trained run, SDF evaluations per mesh and peak memory.

    python scripts/bench_animate.py --run out/demo/run --res 128 [--frames 100] \\
        [--motion cmu_01_01] [--json out/bench/animate.json] [--device auto] \\
        [--precision float32|tf32|bf16] [--net-chunk N] [--batch K] [--overlap on|off]

The avatar is loaded (not timed), the motion read and retargeted to the run's body (not timed),
then ``--warmup`` meshes (default 1, frame 0, not timed) and ``--frames`` meshes, one
``Avatar.pose_mesh`` per frame, are made as ``scanimate animate`` makes them: coarse-to-fine
extraction of the canonical surface, the floating pieces dropped, one projection step onto the
level set, forward skinning, and vertex colours when the run has a texture stage. A motion
shorter than ``--frames`` is played again from its start. Writing meshes is not timed (none are
written). Meshes per second = frames / wall time of the timed meshes (CUDA synchronised after
each mesh when on a GPU).

SDF evaluations per mesh are the extraction's own count (``ExtractStats.evaluations``: the
points of every grid level); the projection step's and the colours' evaluations are not in it.
``--res`` takes 128 or 256 as ``scanimate animate`` documents them, and any R >= 16 (small ones
for tests). ``--precision`` and ``--net-chunk`` set :class:`Avatar`'s precision of the grid
evaluation and its points per net call; ``--batch K`` makes K meshes at a time with their grids
evaluated together (``Avatar.pose_meshes``; the extraction seconds per mesh then count the
whole batch's evaluation); ``--overlap on`` finishes each batch (marching cubes, projection,
skinning, colours) in a second thread while the next one's grids are evaluated
(``Avatar.stream_meshes``, what ``scanimate animate`` does on a GPU). Peak memory: this
process's maximum resident set (``getrusage``), and ``torch.cuda.max_memory_allocated`` on
CUDA. Denormals are flushed to zero on the CPU, as the ``scanimate`` command does. Prints a
summary and writes JSON::

    {"run", "motion", "resolution", "frames", "warmup", "device", "seconds",
     "meshes_per_second", "seconds_per_mesh", "evaluations_per_mesh",
     "evaluations_per_mesh_min", "evaluations_per_mesh_max", "dense_evaluations",
     "extract_seconds_per_mesh", "vertices_per_mesh", "faces_per_mesh",
     "precision", "batch", "overlap", "net_chunk", "memo_nodes", "memo_reused_fraction",
     "peak_rss_mb", "peak_cuda_mb"}

``memo_nodes``: grid nodes whose pose-independent terms the avatar holds at the end;
``memo_reused_fraction``: the share of grid evaluations answered from them.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from bench_common import peak_rss_mb, report


def bench(run_dir: Path, resolution: int, frames: int, motion_name: str, device_name: str,
          warmup: int = 1, log=print, precision: str | None = None,
          net_chunk: int | None = None, batch: int = 1, overlap: bool = False) -> dict:
    """Animate ``frames`` frames of the motion (see the module docstring); the JSON result."""
    from scanimate.animate.avatar import Avatar
    from scanimate.data.motion import load_motion
    from scanimate.utils.device import resolve_device

    device = resolve_device(device_name)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    avatar = Avatar(run_dir, device, precision=precision)
    if net_chunk is not None:
        avatar.net_chunk = net_chunk
    motion = load_motion(motion_name, body=avatar.subject.body)
    n_motion = len(motion.poses)

    def sync() -> None:
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    def group(first: int, count: int):
        ks = [(first + j) % n_motion for j in range(count)]
        return avatar.pose_meshes([motion.poses[k] for k in ks], [motion.trans[k] for k in ks],
                                  resolution=resolution)

    for _ in range(warmup):
        group(0, 1)
    log(f"timing {frames} meshes at res {resolution}, {batch} at a time ...")
    evals, extract_s, verts, faces = [], [], [], []
    dense = None
    sync()
    t0 = time.perf_counter()
    ks = [k % n_motion for k in range(frames)]
    for mesh in avatar.stream_meshes([motion.poses[k] for k in ks], [motion.trans[k] for k in ks],
                                     resolution=resolution, batch=batch, overlap=overlap):
        evals.append(mesh.stats.evaluations)
        extract_s.append(mesh.stats.seconds)
        verts.append(len(mesh.vertices))
        faces.append(len(mesh.faces))
        dense = mesh.stats.dense_evaluations
    sync()
    seconds = time.perf_counter() - t0
    reused = sum(m.reused for m in avatar.node_memos)
    computed = sum(m.computed for m in avatar.node_memos)
    peak_cuda = (torch.cuda.max_memory_allocated(device) / 2**20 if device.type == "cuda"
                 else None)
    return {"run": str(run_dir), "motion": str(motion_name), "resolution": resolution,
            "frames": frames, "warmup": warmup, "device": str(device), "seconds": seconds,
            "meshes_per_second": frames / seconds, "seconds_per_mesh": seconds / frames,
            "evaluations_per_mesh": float(np.mean(evals)),
            "evaluations_per_mesh_min": int(np.min(evals)),
            "evaluations_per_mesh_max": int(np.max(evals)),
            "dense_evaluations": int(dense),
            "extract_seconds_per_mesh": float(np.mean(extract_s)),
            "vertices_per_mesh": float(np.mean(verts)), "faces_per_mesh": float(np.mean(faces)),
            "precision": str(avatar.precision or torch.float32).replace("torch.", ""),
            "batch": batch, "overlap": overlap,
            "net_chunk": avatar.net_chunk,
            "memo_nodes": sum(len(m) for m in avatar.node_memos),
            "memo_reused_fraction": reused / max(1, reused + computed),
            "peak_rss_mb": peak_rss_mb(), "peak_cuda_mb": peak_cuda}


def format_summary(r: dict) -> str:
    cuda = r["peak_cuda_mb"]
    return "\n".join([
        f"device {r['device']}, res {r['resolution']}, motion {r['motion']}, "
        f"{r['frames']} frames (+{r['warmup']} warm-up), grid in {r['precision']}, "
        f"{r['net_chunk']} points per net call",
        f"meshes per second     {r['meshes_per_second']:.3f} ({1e3 * r['seconds_per_mesh']:.0f}"
        f" ms per mesh, extraction {1e3 * r['extract_seconds_per_mesh']:.0f} ms)",
        f"SDF evaluations/mesh  {r['evaluations_per_mesh']:.0f} (min "
        f"{r['evaluations_per_mesh_min']}, max {r['evaluations_per_mesh_max']}; dense grid "
        f"{r['dense_evaluations']}, {r['evaluations_per_mesh'] / r['dense_evaluations']:.1%})",
        f"memo                  {r['memo_nodes']} nodes, {r['memo_reused_fraction']:.1%} of "
        f"the grid evaluations answered from it",
        f"mesh size             {r['vertices_per_mesh']:.0f} vertices, "
        f"{r['faces_per_mesh']:.0f} faces",
        f"peak RSS {r['peak_rss_mb']:.0f} MiB"
        + ("" if cuda is None else f", peak CUDA allocated {cuda:.0f} MiB"),
    ])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="a trained run directory")
    parser.add_argument("--res", type=int, default=128,
                        help="marching cubes on ~R^3 cubic cells: 128 or 256 (any R >= 16)")
    parser.add_argument("--frames", type=int, default=100, help="timed meshes")
    parser.add_argument("--warmup", type=int, default=1, help="untimed meshes first")
    parser.add_argument("--motion", default="cmu_01_01", help="built-in clip or motion file")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    parser.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda:N")
    parser.add_argument("--precision", default=None, choices=("float32", "tf32", "bf16", "auto"),
                        help="the SDF net's products while the grid is evaluated (default: "
                             "the run's precision)")
    parser.add_argument("--batch", type=int, default=1,
                        help="frames whose grids are evaluated together (Avatar.pose_meshes)")
    parser.add_argument("--overlap", choices=("on", "off"), default="off",
                        help="finish each batch in a second thread while the next is "
                             "evaluated (Avatar.stream_meshes)")
    parser.add_argument("--net-chunk", type=int, default=None,
                        help="points per net call (default: the avatar's)")
    args = parser.parse_args(argv)
    if args.res < 16:
        parser.error("--res must be >= 16 (128 or 256 for figures worth reporting)")
    if args.frames < 1:
        parser.error("--frames must be >= 1")
    if args.batch < 1:
        parser.error("--batch must be >= 1")
    if args.warmup < 0:
        parser.error("--warmup must be >= 0")
    return report("bench_animate",
                  lambda log: bench(args.run, args.res, args.frames, args.motion, args.device,
                                    args.warmup, log=log, precision=args.precision,
                                    net_chunk=args.net_chunk, batch=args.batch,
                                    overlap=args.overlap == "on"),
                  format_summary, args.json)


if __name__ == "__main__":
    sys.exit(main())

"""Cost of a "refit" round of the training poses (``poses.method=refit``), per frame.

    python scripts/bench_pose_round.py --run RUN [--data SUBJECT] [--frames 8]
        [--json out/bench/pose_round.json]

A round refines every training frame's pose for the avatar as it stands: the avatar's surface
is extracted for the frame's pose, then a few hundred small Adam steps fit it to the scan. On a
trained run (the avatar of ``RUN``, the training frames of ``--data``, default the run's
subject) this times ``--frames`` frames: the extraction (every torch thread), and the
optimisations one after another on one thread and side by side, one thread each, in as many
threads as torch has (what the training round does), in one process, one after the other. It
prints seconds per frame and the ratio, and checks that both give the same poses.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import report  # noqa: E402


def measure(args, log) -> dict:
    from scanimate.animate.avatar import Avatar
    from scanimate.animate.refine import avatar_refiner
    from scanimate.config import RefitConfig
    from scanimate.data.dataset import SubjectDataset, select_frames
    from scanimate.train.pose_refine import _side_by_side

    avatar = Avatar(args.run, subject_dir=args.data)
    data = Path(args.data) if args.data else avatar.subject.root
    ds = SubjectDataset(data, split="train")
    ids = select_frames(ds.ids, args.frames)
    frames = [ds[i] for i in ids]
    cfg = avatar.cfg.poses
    refiner = avatar_refiner(avatar, RefitConfig(
        iterations=cfg.refit_iterations, resolution=cfg.refit_resolution,
        avatar_points=cfg.refit_points, scan_points=cfg.refit_points))
    log(f"extracting {len(frames)} surfaces ...")
    t0 = time.perf_counter()
    samples = [refiner.samples_for(np.asarray(f.pose, dtype=np.float32)) for f in frames]
    extract = (time.perf_counter() - t0) / len(frames)
    jobs = list(zip(frames, samples, strict=True))

    def run(job):
        frame, s = job
        return refiner.refine(frame.scan, frame.pose, frame.transl, s)

    log("optimising one after another ...")
    t0 = time.perf_counter()
    one = [run(j) for j in jobs]
    sequential = (time.perf_counter() - t0) / len(frames)
    log(f"optimising side by side in {torch.get_num_threads()} threads ...")
    t0 = time.perf_counter()
    both = _side_by_side(run, jobs, torch.device("cpu"))
    side = (time.perf_counter() - t0) / len(frames)
    diff = max(float(np.abs(a.pose - b.pose).max()) for a, b in zip(one, both, strict=True))
    return {"run": str(args.run), "frames": len(frames), "threads": torch.get_num_threads(),
            "iterations": cfg.refit_iterations, "resolution": cfg.refit_resolution,
            "extract_s_per_frame": round(extract, 3),
            "optimise_sequential_s_per_frame": round(sequential, 3),
            "optimise_side_by_side_s_per_frame": round(side, 3),
            "speedup": round(sequential / side, 3),
            "round_s_per_frame_before": round(extract + sequential, 3),
            "round_s_per_frame_after": round(extract + side, 3),
            "largest_pose_difference_rad": diff}


def table(r: dict) -> str:
    return "\n".join([
        f"pose round on {r['frames']} frames ({r['threads']} torch threads, "
        f"{r['iterations']} steps, resolution {r['resolution']}), seconds per frame:",
        f"  extraction                {r['extract_s_per_frame']:.2f}",
        f"  optimisation, in turn     {r['optimise_sequential_s_per_frame']:.2f}",
        f"  optimisation, side by side {r['optimise_side_by_side_s_per_frame']:.2f}"
        f"  ({r['speedup']:.2f}x)",
        f"  round: {r['round_s_per_frame_before']:.2f} -> {r['round_s_per_frame_after']:.2f}",
        f"  largest pose difference between the two: {r['largest_pose_difference_rad']:.2e} "
        "rad"])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True)
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--json", type=Path, default=Path("out/bench/pose_round.json"))
    args = parser.parse_args()
    return report("bench_pose_round", lambda log: measure(args, log), table, args.json)


if __name__ == "__main__":
    sys.exit(main())

"""CPU time per training iteration with denormal floats kept (IEEE default) and flushed to zero.

    python scripts/bench_denormals.py --run out/demo/run --out out/bench/denormals.json

Each stage resumes from the run's trained nets (the slowdown shows in trained nets, not at
initialisation) and runs ``--iterations`` steps, in two child processes one after the other:
flushing off, then on. The flag is set before torch starts its thread pool (each worker thread
keeps the floating-point mode it started with, so setting it later only reaches the main
thread). Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import torch


def _stage_runners(run_dir: Path, iterations: int):
    from dataclasses import replace

    from scanimate.models.trained_run import TrainedRun
    from scanimate.train.geometry import train_geometry
    from scanimate.train.run import body_samples, read_canonical_scans
    from scanimate.train.skinning import stage_iterations, train_stage
    from scanimate.train.texture import train_texture

    run = TrainedRun.open(run_dir)
    cfg = run.cfg
    subject = run.subject()
    space = run.canonical_space(subject)
    skin, _ = run.load_skinning(subject, space)
    posed = run.posed_scans(subject, space)
    canon = read_canonical_scans(run, subject, space)
    body = body_samples(subject, space)
    per_epoch = stage_iterations(len(posed), replace(cfg.skinning.joint, epochs=1),
                                 cfg.skinning.batch_frames)
    joint = replace(cfg.skinning, joint=replace(cfg.skinning.joint,
                                                epochs=max(1, iterations // per_epoch)))
    skin_state = {k: v.clone() for k, v in skin.state_dict().items()}

    def skinning():
        skin.load_state_dict(skin_state)
        train_stage(skin, posed, "joint", joint, seed=cfg.seed + 1)
        return stage_iterations(len(posed), joint.joint, joint.batch_frames)

    def geometry():
        model = run.load_geometry(subject, space).train()
        train_geometry(model, skin.forward_net, canon, body,
                       replace(cfg.geometry, iterations=iterations), seed=cfg.seed + 2)
        return iterations

    def texture():
        geo = run.load_geometry(subject, space)
        model = run.load_texture(geo)
        train_texture(model.train(), geo, skin.forward_net, canon,
                      replace(cfg.texture, iterations=iterations), seed=cfg.seed + 3)
        return iterations

    return {"skinning (joint)": skinning, "geometry": geometry, "texture": texture}


def child(run: Path, iterations: int, flush: bool) -> None:
    """Time every stage in this process with flushing set first; print one JSON line."""
    torch.set_flush_denormal(flush)
    out = {}
    for name, fn in _stage_runners(run, iterations).items():
        t0 = time.perf_counter()
        n = fn()
        out[name] = (time.perf_counter() - t0) / n
    print("RESULT " + json.dumps(out), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="a trained run directory")
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--out", type=Path, default=Path("out/bench/denormals.json"))
    parser.add_argument("--child-flush", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_flush is not None:
        child(args.run, args.iterations, bool(args.child_flush))
        return
    times = {}
    for flush in (0, 1):
        proc = subprocess.run([sys.executable, __file__, "--run", str(args.run), "--iterations",
                               str(args.iterations), "--child-flush", str(flush)],
                              capture_output=True, text=True, check=True)
        line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
        times["flushed" if flush else "kept"] = json.loads(line[len("RESULT "):])
    results = {}
    for name in times["kept"]:
        kept, flushed = times["kept"][name], times["flushed"][name]
        results[name] = {"kept": kept, "flushed": flushed, "speed-up": kept / flushed}
        print(f"{name}: {1e3 * kept:.0f} ms/it kept, {1e3 * flushed:.0f} ms/it flushed, "
              f"x{kept / flushed:.2f}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"run": str(args.run), "iterations": args.iterations,
                                    "seconds_per_iteration": results}, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

"""Seconds per training iteration of each stage, peak memory and the projected full schedule.

    python scripts/bench_train.py --subject out/demo/subject --preset fast --device auto \\
        --iters 20 --json out/bench/train.json [key=value ...]

``key=value`` overrides are the ones ``scanimate train`` takes (unknown keys are errors).

What is timed: for each stage (skinning pretrain, skinning joint, geometry, texture) the stage's
own training loop runs N + 1 iterations with the configuration's schedule, and the wall time
from the end of iteration 1 to the end of iteration N + 1 (iterations 2..N+1, measured in the
loops' ``on_step`` callback with ``time.perf_counter``, CUDA synchronised first when on a GPU)
is divided by N. Everything a loop does per iteration counts: sampling the batch, forward,
backward, clipping, the optimiser and the logged values (read back from the device every
``log_every`` steps, as ``scanimate train`` reads them). When a stage's schedule is shorter
than N + 1 iterations, its epochs (skinning) or iterations (geometry, texture) are raised just
enough for the timing; the learning-rate and loss-weight schedules then stretch with them.

What is not timed: loading the subject, preparing the posed scans, building the nets and the
optimiser, the first iteration (warm-up: allocator, lazy initialisation, CUDA kernels),
canonicalising the scans, checkpoints (none are written), progress bars and TensorBoard.

Geometry and texture need canonical scans: the skinning nets are trained for the N + 1 timed
pretrain and joint iterations in a temporary run directory, the scans canonicalised with them
and written there, read back as the geometry stage does, and then geometry and texture are
timed for N + 1 iterations each (texture on the briefly trained surface). The temporary run is
deleted at the end. A subject without vertex colours has no texture stage: its entry is null.

Projected time per stage = s_per_it x the stage's total iterations under the configuration
and subject as given (skinning: epochs x ceil(frames / batch_frames); geometry and texture:
``iterations``). Peak memory is this process's maximum resident set (``getrusage``), and
``torch.cuda.max_memory_allocated`` on CUDA. Denormals are flushed to zero on the CPU, as
``scanimate train`` does. Prints a table and writes JSON::

    {"stages": {"pretrain": {"s_per_it", "iterations_timed", "total_iterations",
                             "projected_s"}, "joint": {...}, "geometry": {...},
                "texture": {...}},
     "device", "preset", "overrides", "subject", "frames", "peak_rss_mb", "peak_cuda_mb"}
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch

from bench_common import peak_rss_mb, report

STAGE_NAMES = ("pretrain", "joint", "geometry", "texture")


class _Done(Exception):
    """Raised from ``on_step`` once the timed iterations are done, to leave the loop."""


class StepTimer:
    """An ``on_step`` callback recording the time after each iteration; stops the loop after
    ``iters + 1`` iterations."""

    def __init__(self, iters: int, device: torch.device, profile: Path | None = None,
                 name: str = ""):
        self.iters = iters
        self.device = device
        self.profile = profile
        self.name = name
        self.stamps: list[float] = []
        self._profiler = None

    def __call__(self, iteration: int, total: int, losses: dict) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        self.stamps.append(time.perf_counter())
        if len(self.stamps) >= self.iters + 1:
            raise _Done
        if len(self.stamps) == 1 and self.profile is not None:
            self._profiler = _start_profiler(self.device)

    def run(self, fn) -> dict:
        """Run ``fn(on_step)`` until stopped; seconds per iteration of iterations 2..N+1.
        With ``profile``, iterations 2..N+1 run under ``torch.profiler`` (which slows them)
        and its table of operators is written to ``profile/<name>.txt``."""
        try:
            fn(self)
        except _Done:
            pass
        finally:
            if self._profiler is not None:
                self._profiler.__exit__(None, None, None)
                _write_profile(self._profiler, self.profile, self.name, self.iters)
                self._profiler = None
        if len(self.stamps) < self.iters + 1:
            raise RuntimeError(f"the loop ran {len(self.stamps)} iterations, "
                               f"{self.iters + 1} needed")
        timed = len(self.stamps) - 1
        return {"s_per_it": (self.stamps[-1] - self.stamps[0]) / timed,
                "iterations_timed": timed}


def _start_profiler(device: torch.device):
    from torch.profiler import ProfilerActivity, profile

    activities = [ProfilerActivity.CPU]
    if device.type == "cuda":
        activities.append(ProfilerActivity.CUDA)
    prof = profile(activities=activities)
    prof.__enter__()
    return prof


def _write_profile(prof, folder: Path, name: str, iters: int) -> None:
    """The operators by their own time (CPU, and CUDA when present), summed over ``iters``
    iterations, to ``folder/<name>.txt``."""
    folder.mkdir(parents=True, exist_ok=True)
    sort = "self_cuda_time_total" if any(e.device_type.name == "CUDA"
                                         for e in prof.events()) else "self_cpu_time_total"
    table = prof.key_averages().table(sort_by=sort, row_limit=40)
    (folder / f"{name}.txt").write_text(f"{name}: {iters} iterations under torch.profiler\n"
                                        f"{table}\n")


def _stage_entry(timing: dict, total: int) -> dict:
    return {**timing, "total_iterations": int(total),
            "projected_s": timing["s_per_it"] * int(total)}


def bench(subject_dir: Path, preset: str, overrides: list[str], iters: int,
          device_name: str | None, log=print, profile: Path | None = None) -> dict:
    """Time every stage (see the module docstring); returns the JSON-ready result."""
    from scanimate.config import load_config
    from scanimate.models.trained_run import TrainedRun
    from scanimate.train.geometry import train_geometry
    from scanimate.train.run import (
        body_samples,
        canonical_space,
        geometry_schedule,
        read_canonical_scans,
        swap_hands_feet,
        write_canonical_scans,
    )
    from scanimate.train.skinning import stage_iterations, train_stage
    from scanimate.train.texture import train_texture
    from scanimate.utils.device import resolve_device, resolve_precision

    if iters < 1:
        raise ValueError("--iters must be >= 1")
    cfg = load_config(preset, list(overrides))
    if device_name is not None:
        cfg.device = device_name
    cfg.subject = str(Path(subject_dir).resolve())
    device = resolve_device(cfg.device)
    precision = resolve_precision(cfg.precision, device)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    needed = iters + 1
    stages: dict[str, dict | None] = {}
    with tempfile.TemporaryDirectory(prefix="bench_train_") as tmp:
        run = TrainedRun.create(Path(tmp) / "run", cfg)
        subject = run.subject()
        space = canonical_space(run, subject)
        posed = run.posed_scans(subject, space)
        skin_cfg = cfg.skinning

        # stages 1 and 2 on one model, as the driver runs them
        torch.manual_seed(cfg.seed)
        skin = run.build_skinning(subject, space, len(posed)).to(device)
        for s_idx, name in enumerate(("pretrain", "joint")):
            stage_cfg = getattr(skin_cfg, name)
            total = stage_iterations(len(posed), stage_cfg, skin_cfg.batch_frames)
            timed_cfg = skin_cfg
            if total < needed:  # too short a schedule for the timing: more epochs
                per_epoch = stage_iterations(len(posed), replace(stage_cfg, epochs=1),
                                             skin_cfg.batch_frames)
                timed_cfg = replace(skin_cfg, **{name: replace(
                    stage_cfg, epochs=math.ceil(needed / per_epoch))})
            log(f"timing skinning/{name} ({needed} iterations) ...")
            timing = StepTimer(iters, device, profile, name).run(
                lambda on_step, name=name, c=timed_cfg, s=s_idx: train_stage(
                    skin, posed, name, c, seed=cfg.seed + s, on_step=on_step,
                    precision=precision, read_every=cfg.log_every))
            stages[name] = _stage_entry(timing, total)

        log("canonicalising the scans (not timed) ...")
        skin.eval()
        write_canonical_scans(run, skin, posed)
        scans = read_canonical_scans(run, subject, space)
        geo_scans = swap_hands_feet(scans, subject, space) if cfg.geometry.replace_hands_feet \
            else scans
        body = body_samples(subject, space)

        torch.manual_seed(cfg.seed + 2)
        geometry = run.build_geometry(subject, space).to(device)
        geo_run_cfg = run.geometry_config(space)  # a skirt's settings, as training takes them
        geo_total = max(1, geometry_schedule(geo_run_cfg, space).iterations)
        geo_cfg = replace(geo_run_cfg, iterations=max(geo_total, needed))
        log(f"timing geometry ({needed} iterations) ...")
        timing = StepTimer(iters, device, profile, "geometry").run(
            lambda on_step: train_geometry(geometry, skin.forward_net, geo_scans, body, geo_cfg,
                                           seed=cfg.seed + 2, on_step=on_step,
                                           precision=precision, read_every=cfg.log_every))
        stages["geometry"] = _stage_entry(timing, geo_total)

        if all(s.corner_colors is None for s in scans):
            log("the scans have no vertex colours: no texture stage")
            stages["texture"] = None
        else:
            geometry.eval()
            torch.manual_seed(cfg.seed + 3)
            texture = run.build_texture(geometry).to(device)
            tex_total = max(1, cfg.texture.iterations)
            tex_cfg = replace(cfg.texture, iterations=max(tex_total, needed))
            log(f"timing texture ({needed} iterations) ...")
            timing = StepTimer(iters, device, profile, "texture").run(
                lambda on_step: train_texture(texture, geometry, skin.forward_net, scans,
                                              tex_cfg, seed=cfg.seed + 3, on_step=on_step,
                                              precision=precision,
                                              read_every=cfg.log_every))
            stages["texture"] = _stage_entry(timing, tex_total)
        frames = len(posed)
    peak_cuda = (torch.cuda.max_memory_allocated(device) / 2**20 if device.type == "cuda"
                 else None)
    return {"stages": stages, "device": str(device), "preset": preset,
            "precision": "float32" if precision is None else str(precision).split(".")[-1],
            "overrides": list(overrides), "subject": cfg.subject, "frames": frames,
            "iters": iters, "peak_rss_mb": peak_rss_mb(), "peak_cuda_mb": peak_cuda}


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def format_table(result: dict) -> str:
    head = (f"{'stage':<10} {'ms/it':>10} {'timed':>6} {'total its':>10} {'projected s':>12} "
            f"{'h:mm:ss':>9}")
    lines = [f"device {result['device']}, preset {result['preset']}, "
             f"precision {result.get('precision', 'float32')}, "
             f"{result['frames']} frames, overrides: {' '.join(result['overrides']) or '-'}",
             head, "-" * len(head)]
    total = 0.0
    for name in STAGE_NAMES:
        s = result["stages"].get(name)
        if s is None:
            lines.append(f"{name:<10} {'-':>10} {'-':>6} {'-':>10} {'(none)':>12} {'':>9}")
            continue
        total += s["projected_s"]
        lines.append(f"{name:<10} {1e3 * s['s_per_it']:>10.1f} {s['iterations_timed']:>6d} "
                     f"{s['total_iterations']:>10d} {s['projected_s']:>12.1f} "
                     f"{_duration(s['projected_s']):>9}")
    lines.append(f"{'all':<10} {'':>10} {'':>6} {'':>10} {total:>12.1f} {_duration(total):>9}")
    cuda = result["peak_cuda_mb"]
    lines.append(f"peak RSS {result['peak_rss_mb']:.0f} MiB"
                 + ("" if cuda is None else f", peak CUDA allocated {cuda:.0f} MiB"))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subject", type=Path, required=True, help="subject directory")
    parser.add_argument("--preset", default="fast", help="fast or paper")
    parser.add_argument("--device", default=None,
                        help="auto (CUDA when present), cpu, cuda:N (default: the config's)")
    parser.add_argument("--iters", type=int, default=10, help="timed iterations per stage")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    parser.add_argument("--profile", type=Path, default=None, metavar="DIR",
                        help="run the timed iterations under torch.profiler (slower) and write "
                             "each stage's operator table to DIR/<stage>.txt")
    parser.add_argument("overrides", nargs="*", metavar="key=value",
                        help="config overrides, as for `scanimate train`")
    args = parser.parse_args(argv)
    bad = [o for o in args.overrides if "=" not in o]
    if bad:
        parser.error(f"override {bad[0]!r} is not key=value")
    if args.iters < 1:
        parser.error("--iters must be >= 1")
    if not args.subject.is_dir():
        parser.error(f"subject directory not found: {args.subject}")
    return report("bench_train",
                  lambda log: bench(args.subject, args.preset, args.overrides, args.iters,
                                    args.device, log=log, profile=args.profile),
                  format_table, args.json)


if __name__ == "__main__":
    sys.exit(main())

"""``scanimate demo``: the README's main job on the built-in default subject.

synthesise the subject -> train every stage (fast preset) -> animate the shipped CMU clip ->
render the video and a turntable -> evaluate both splits against ground truth and baselines ->
write ``report.md`` and ``report.html``. Each step prints its wall time. Steps whose output is
already complete are reused (``--force`` starts over).
"""

from __future__ import annotations

import argparse
import html
import json
import shutil
import time
from pathlib import Path

from scanimate.errors import InputError
from scanimate.utils.io import atomic_write_text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    parser.add_argument("--preset", default="default", choices=("tiny", "default"),
                        help="size of the synthetic subject")
    parser.add_argument("--train-preset", default="fast", help="training preset")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--motion", default="cmu_01_01", help="motion to animate")
    parser.add_argument("--motion-frames", default="0:600",
                        help="frame range of the motion to animate (A:B)")
    parser.add_argument("--stride", type=int, default=24, help="take every N-th motion frame")
    parser.add_argument("--res", type=int, default=128, help="marching-cubes resolution")
    parser.add_argument("--eval-frames", type=int, default=4, help="frames per split to score")
    parser.add_argument("--force", action="store_true", help="start over")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("overrides", nargs="*", metavar="key=value",
                        help="training config overrides")


class Timer:
    """Wall time per named step, printed as each ends."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def run(self, name: str, fn, *args, **kwargs):
        t0 = time.perf_counter()
        print(f"== {name} ...", flush=True)
        out = fn(*args, **kwargs)
        self.seconds[name] = time.perf_counter() - t0
        print(f"== {name}: {self.seconds[name]:.1f} s", flush=True)
        return out


def _cli(args: list[str]) -> None:
    from scanimate.cli import main

    code = main(args)
    if code != 0:
        raise InputError(f"step failed: scanimate {' '.join(args[:2])} (exit {code})")


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.force and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    subject, run_dir, anim = out / "subject", out / "run", out / "animation"
    quiet = ["--quiet"] if args.quiet else []
    timer = Timer()
    t_all = time.perf_counter()

    if not (subject / "subject.json").is_file():
        if subject.exists():
            shutil.rmtree(subject)
        timer.run("synthesise", _cli, ["synth", "--out", str(subject), "--preset", args.preset,
                                       "--seed", str(args.seed), "--preview"])
    train_args = ["train", str(subject), "--out", str(run_dir), "--preset", args.train_preset,
                  *quiet, f"seed={args.seed}", *args.overrides]
    if (run_dir / "config.yaml").is_file():
        train_args.append("--resume")
    timer.run("train", _cli, train_args)
    for name in ("skinning", "geometry", "texture"):
        path = run_dir / f"{name}.json"
        if path.is_file():
            info = json.loads(path.read_text())
            sec = sum(info["times"].values()) if "times" in info else info["seconds"]
            timer.seconds[f"train/{name}"] = float(sec)
    if anim.exists():
        shutil.rmtree(anim)
    timer.run("animate", _cli, ["animate", str(run_dir), "--motion", args.motion, "--out",
                                str(anim), "--frames", args.motion_frames, "--stride",
                                str(args.stride), "--res", str(args.res), *quiet])
    timer.run("render video", _cli, ["render", "video", str(anim), "--out",
                                     str(out / "animation.mp4")])
    timer.run("render turntable", _cli, ["render", "turntable",
                                         str(sorted(anim.glob("frame_*.ply"))[0]), "--out",
                                         str(out / "turntable.png")])
    timer.run("evaluate", _cli, ["eval", str(run_dir), "--data", str(subject), "--split", "both",
                                 "--json", str(out / "metrics.json"), "--picture", str(out),
                                 "--video", str(out),
                                 "--frames", str(args.eval_frames), "--res", str(args.res)])
    timer.seconds["total"] = time.perf_counter() - t_all
    write_report(out, timer.seconds, args)
    print(f"report: {out / 'report.html'} (and report.md); total {timer.seconds['total']:.1f} s")
    return 0


def write_report(out: Path, seconds: dict[str, float], args: argparse.Namespace) -> None:
    """report.md and report.html: metrics with baselines, pictures, video, timings."""
    from scanimate.eval.color import format_color_table
    from scanimate.eval.surface import format_report

    metrics = json.loads((out / "metrics.json").read_text())
    splits = metrics.get("splits", metrics)
    table = format_report(splits)
    colors = format_color_table(splits) or "(no texture field or no GT colours)"
    subject = json.loads((out / "subject" / "subject.json").read_text())
    motion = json.loads((out / "animation" / "motion.json").read_text())
    pictures = sorted(p.name for p in out.glob("*.png"))
    times = "\n".join(f"| {k} | {v:.1f} |" for k, v in seconds.items())
    md = f"""# scanimate demo report

Subject: synthetic `{subject['name']}` ({args.preset} preset, seed {args.seed}), garments
{', '.join(subject.get('garments', []))}, {sum(len(v) for v in subject['split'].values())} scans
(train {len(subject['split']['train'])}, interp {len(subject['split']['interp'])},
extrap {len(subject['split']['extrap'])}). Training preset: `{args.train_preset}`.

## Surface error against ground truth (lower is better)

D_s2m and Chamfer in mm, D_n = mean (1 - cos) of normals. "ours" = the trained avatar (local
pose encoding); baselines computed by the same code on the same frames. The global-encoding
baseline needs a second training run and is left out of the demo (see `scanimate eval
--baseline-run`).

{table}

## Colour error against ground truth (mean absolute RGB difference, colours in [0, 1])

{colors}

## Animation

`{args.motion}` frames {args.motion_frames} every {args.stride}: {motion['frames']} meshes at
{motion['fps']:g} fps, {motion['seconds_per_frame']:.2f} s per frame at {motion['resolution']}^3
-> `animation.mp4`, meshes in `animation/`. Held-out scans side by side (GT | prediction |
error): `interp.mp4`, `extrap.mp4`.

## Pictures

{chr(10).join(f'![{p}]({p})' for p in pictures)}

## Wall time per step (s, 2 CPU cores)

| step | seconds |
|---|---|
{times}
"""
    atomic_write_text(out / "report.md", md)
    body = "".join(f'<h3>{html.escape(p)}</h3><img src="{html.escape(p)}" style="max-width:100%">'
                   for p in pictures)
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>scanimate demo</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px}}</style></head><body>
<h1>scanimate demo report</h1>
<pre>{html.escape(md.split('## Pictures')[0])}</pre>
<h2>Animation</h2><video src="animation.mp4" controls loop width="480"></video>
<h2>Held-out scans: GT | prediction | error</h2>
<video src="interp.mp4" controls loop width="720"></video>
<video src="extrap.mp4" controls loop width="720"></video>
<h2>Pictures</h2>{body}
<h2>Timings</h2><pre>{html.escape(md.split('## Wall time per step (s, 2 CPU cores)')[1])}</pre>
</body></html>"""
    atomic_write_text(out / "report.html", page)

"""``scanimate demo``: the README's main job on the built-in default subject.

synthesise the subject -> fit the body to its raw scans (``scanimate fit``; the true fits are
not read) -> train every stage (fast preset) on the fitted bodies -> refine the scored
held-out frames' poses with the trained avatar (``scanimate refit``) -> animate the shipped CMU
clip -> render the video and a turntable -> evaluate both splits against ground truth and
baselines -> write ``report.md`` and ``report.html``. Each step prints its wall time. Steps
whose output is already complete are reused (``--force`` starts over).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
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
    parser.add_argument("--true-fits", action="store_true",
                        help="train on the synthetic subject's true body fits instead of the "
                             "bodies `scanimate fit` finds in its scans")
    parser.add_argument("--no-refit", action="store_true",
                        help="score the held-out frames with the poses `scanimate fit` found "
                             "(default: refine them with the trained avatar first, `scanimate "
                             "refit`)")
    parser.add_argument("--fit-setting", action="append", default=[], metavar="KEY=VALUE",
                        help="a `scanimate fit` solver setting (repeatable), e.g. "
                             "track_iterations=20")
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
                                       "--seed", str(args.seed), "--preview", *quiet])
    if args.true_fits:
        data = subject
    else:  # fit the body to the raw scans, as a user without body fits does
        data = out / "fitted"
        if not (data / "fit_report.json").is_file():
            timer.run("fit", _fit, subject, data, args)
        else:
            timer.seconds["fit"] = json.loads((data / "fit_report.json").read_text())[
                "seconds"]["total"]
    train_args = ["train", str(data), "--out", str(run_dir), "--preset", args.train_preset,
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
    scored = data  # the subject whose poses the held-out frames are scored in
    if not args.true_fits and not args.no_refit:
        scored = out / "refit"
        timer.run("refit", _refit, subject, data, run_dir, scored, args)
    else:  # no figures of an earlier demo's refit in this report
        (out / "refit.json").unlink(missing_ok=True)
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
    timer.run("evaluate", _cli, ["eval", str(run_dir), "--data", str(scored), "--split", "both",
                                 "--json", str(out / "metrics.json"), "--picture", str(out),
                                 "--video", str(out),
                                 "--frames", str(args.eval_frames), "--res", str(args.res)])
    viewer = out / "viewer"
    timer.run("viewer", _cli, ["view", str(run_dir), "--out", str(viewer), "--no-serve",
                               "--animation", str(anim), "--metrics", str(out / "metrics.json"),
                               "--data", str(scored), "--res", str(args.res),
                               "--eval-frames", "2"])
    timer.run("viewer screenshots", _viewer_screenshots, viewer)
    timer.seconds["total"] = time.perf_counter() - t_all
    write_report(out, timer.seconds, args)
    print(f"report: {out / 'report.html'} (and report.md); total {timer.seconds['total']:.1f} s")
    return 0


def _fit(subject: Path, fitted: Path, args: argparse.Namespace) -> None:
    """``scanimate fit`` on the synthetic scans (their true fits unread), the synthetic clean
    meshes attached as the fitted subject's ground truth, and ``fit.json``: the fit against the
    truth (:func:`scanimate.eval.fit_truth.fit_figures`)."""
    from scanimate.body import load_body_model
    from scanimate.eval.fit_truth import attach_ground_truth, fit_figures
    from scanimate.utils.io import atomic_write_json

    meta = json.loads((subject / "subject.json").read_text())
    extrap = sorted({fid.rsplit("_", 1)[0] for fid in meta["split"]["extrap"]})
    _cli(["fit", str(subject / "frames"), "--out", str(fitted), "--body", meta["body_model"],
          "--extrap", ",".join(extrap), "--every", "5", "--fps", str(meta.get("fps", 30.0)),
          "--force", *(["--quiet"] if args.quiet else []), *args.fit_setting])
    attach_ground_truth(subject, fitted)
    figures = fit_figures(load_body_model(meta["body_model"]), fitted, subject)
    report = json.loads((fitted / "fit_report.json").read_text())
    figures["seconds"] = report["seconds"]
    figures["rejected"] = report["rejected"]
    figures["refitted"] = report["summary"]["refitted"]
    atomic_write_json(fitted.parent / "fit.json", figures)


def _refit(subject: Path, fitted: Path, run_dir: Path, refit: Path,
           args: argparse.Namespace) -> None:
    """``scanimate refit`` of the frames the evaluation scores (their poses refined with the
    trained avatar), and ``refit.json``: those frames' fit against the truth before and
    after."""
    from scanimate.body import load_body_model
    from scanimate.eval.fit_truth import fit_figures
    from scanimate.utils.io import atomic_write_json

    _cli(["refit", str(run_dir), "--data", str(fitted), "--out", str(refit), "--frames",
          str(args.eval_frames), "--force", *(["--quiet"] if args.quiet else [])])
    meta = json.loads((refit / "subject.json").read_text())
    ids = list(meta["refit"]["frames"])
    body = load_body_model(meta["body_model"])
    before = fit_figures(body, fitted, subject, ids=ids)
    after = fit_figures(body, refit, subject, ids=ids)
    report = json.loads((refit / "refit_report.json").read_text())["summary"]
    keys = ("mpjpe_mm", "rotation_deg")
    atomic_write_json(refit.parent / "refit.json", {
        "frames": len(ids), "ids": ids, "seconds": report["seconds"],
        "scan_to_avatar_mm": report["scan_to_avatar_mm"],
        **{k: [before[k], after[k]] for k in keys}})


def _refit_summary(out: Path) -> str:
    """One sentence on the refined poses of the scored frames (from ``refit.json``)."""
    path = out / "refit.json"
    if not path.is_file():
        return ""
    r = json.loads(path.read_text())
    return (f" The {r['frames']} scored frames' poses were then refined with the trained "
            f"avatar (`scanimate refit`, {r['seconds']:.0f} s): MPJPE "
            f"{r['mpjpe_mm'][0]:.1f} -> {r['mpjpe_mm'][1]:.1f} mm and rotation error "
            f"{r['rotation_deg'][0]:.1f} -> {r['rotation_deg'][1]:.1f} degrees against the "
            f"truth, the scans' median distance to the avatar {r['scan_to_avatar_mm'][0]:.2f}"
            f" -> {r['scan_to_avatar_mm'][1]:.2f} mm; every method below is scored in the "
            f"refined poses.")


def _viewer_screenshots(viewer: Path) -> None:
    """Pictures of the viewer with headless Chromium (a note when it is not installed)."""
    from scanimate.view.screenshots import screenshot_viewer

    try:
        shots = screenshot_viewer(viewer)
    except (RuntimeError, OSError, subprocess.SubprocessError) as exc:
        print(f"viewer screenshots failed: {exc}")
        return
    if not shots:
        print("no Chromium installed: no screenshots of the viewer (apt-get install chromium)")
    for path, caption in shots:
        print(f"screenshot: {path} ({caption})")


def _fit_summary(out: Path) -> str:
    """One paragraph on the body fits the avatar was trained on (from ``fit.json``)."""
    path = out / "fit.json"
    if not path.is_file():
        return "The avatar was trained on the synthetic subject's true body fits."
    fit = json.loads(path.read_text())
    sec = fit["seconds"]
    return (f"Body fits: found by `scanimate fit` in the raw scans (the true fits were not "
            f"read; `fitted/fit_report.html`), against the truth over {fit['frames']} frames: "
            f"MPJPE {fit['mpjpe_mm']:.1f} mm, global joint rotation error "
            f"{fit['rotation_deg']:.1f} degrees (twist about the bones "
            f"{fit.get('rotation_twist_deg', float('nan')):.1f}, swing "
            f"{fit.get('rotation_swing_deg', float('nan')):.1f}), rest-body vertex error "
            f"{fit['rest_vertex_mm']:.1f} mm; {len(fit['rejected'])} scans rejected, "
            f"{fit['refitted']} re-fitted after tracking lost them; {sec['total']:.0f} s "
            f"({sec['per_frame']:.2f} s per frame). The avatar was trained on these fits.")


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
    shots = sorted((out / "viewer" / "screenshots").glob("*.png"))
    viewer_md = "".join(f"\n![viewer: {p.stem}](viewer/screenshots/{p.name})" for p in shots)
    intro = (f"Subject: synthetic `{subject['name']}` ({args.preset} preset, seed {args.seed}), "
             f"garments {', '.join(subject.get('garments', []))}, "
             f"{sum(len(v) for v in subject['split'].values())} scans (train "
             f"{len(subject['split']['train'])}, interp {len(subject['split']['interp'])}, "
             f"extrap {len(subject['split']['extrap'])}). Training preset: "
             f"`{args.train_preset}`. {_fit_summary(out)}{_refit_summary(out)}")
    md = f"""# scanimate demo report

{intro}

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

## Viewer

The rigged avatar (every motion as an animation): `viewer/avatar.glb`. The web viewer:
`viewer/index.html`, served with `scanimate view {out / 'viewer'}`.
{viewer_md}
## Pictures

{chr(10).join(f'![{p}]({p})' for p in pictures)}

## Wall time per step (s, 2 CPU cores)

| step | seconds |
|---|---|
{times}
"""
    atomic_write_text(out / "report.md", md)
    from scanimate.view.report_html import write_report_html

    viewer = None
    if (out / "viewer" / "index.html").is_file():
        viewer = {"index": "viewer/index.html", "glb": "viewer/avatar.glb",
                  "serve": f"scanimate view {out / 'viewer'}",
                  "screenshots": [(f"viewer/screenshots/{p.name}", p.stem) for p in
                                  sorted((out / "viewer" / "screenshots").glob("*.png"))]}
    videos = [(name, caption) for name, caption in (
        ("animation.mp4", f"{args.motion}: the avatar animated"),
        ("interp.mp4", "held-out interpolation frames: GT | prediction | error"),
        ("extrap.mp4", "held-out extrapolation frames: GT | prediction | error"))
        if (out / name).is_file()]
    extra = [p for p in ("subject/preview.png", "fitted/fit_overlay.png") if (out / p).is_file()]
    write_report_html(
        out / "report.html", "scanimate demo report",
        intro.replace("\n", " "), table, colors, splits,
        f"{args.motion} frames {args.motion_frames} every {args.stride}: {motion['frames']} "
        f"meshes at {motion['fps']:g} fps, {motion['seconds_per_frame']:.2f} s per frame at "
        f"{motion['resolution']}^3.",
        [(p, p) for p in pictures + extra], videos, viewer, seconds)

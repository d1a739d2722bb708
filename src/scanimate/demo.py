"""``scanimate demo``: the README's main job on the built-in default subject.

synthesise the subject -> fit the body to its raw scans (``scanimate fit``; the true fits are
not read) -> train every stage (fast preset) on the fitted bodies -> animate the shipped CMU
clip -> render the video and a turntable -> evaluate both splits against ground truth and
baselines, each method in the held-out frames' poses refined for its own surface (the headline)
and all in the fit's poses (``scanimate eval --poses both``) -> write ``report.md`` and
``report.html``. Each step prints its wall time. Steps
whose output is already complete are reused (``--force`` starts over).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import time
from pathlib import Path

from scanimate.config import FitConfig, add_settings_option
from scanimate.data.subject_dir import SPLITS, SubjectDir, parse_frame_id
from scanimate.errors import InputError
from scanimate.utils.io import atomic_write_text
from scanimate.utils.report import (
    Html,
    Image,
    Paragraph,
    Report,
    Section,
    Table,
    Video,
    machine_line,
    parse_markdown,
    to_html,
    to_markdown,
)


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
                        help="score every method in the poses `scanimate fit` found only "
                             "(default: also each method in poses refined for its own surface, "
                             "the headline table; with --true-fits the true poses are used)")
    add_settings_option(parser, "--fit-setting", FitConfig, "`scanimate fit`'s solver",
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

    if not SubjectDir(subject).has_meta():
        if subject.exists():
            shutil.rmtree(subject)
        timer.run("synthesise", _cli, ["synth", "--out", str(subject), "--preset", args.preset,
                                       "--seed", str(args.seed), "--preview", *quiet])
    if args.true_fits:
        data = subject
    else:  # fit the body to the raw scans, as a user without body fits does
        data = out / "fitted"
        report = SubjectDir(data).fit_report_path
        if not report.is_file():
            timer.run("fit", _fit, subject, data, args)
        else:
            timer.seconds["fit"] = json.loads(report.read_text())["seconds"]["total"]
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
    _training_poses(subject, data, run_dir, out)
    # each method in poses refined for its own surface, and all in the fit's; with the true
    # fits, or --no-refit, the fit's poses only
    per_method = not args.true_fits and not args.no_refit
    (out / "refit.json").unlink(missing_ok=True)  # an earlier demo's separate refit step
    (out / "poses.json").unlink(missing_ok=True)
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
    timer.run("evaluate", _evaluate, [
        "eval", str(run_dir), "--data", str(data), "--split", "both", "--poses",
        "both" if per_method else "shared", "--json", str(out / "metrics.json"), "--picture",
        str(out), "--video", str(out), "--frames", str(args.eval_frames), "--res",
        str(args.res)], subject, data, out)
    viewer = out / "viewer"
    timer.run("viewer", _cli, ["view", str(run_dir), "--out", str(viewer), "--no-serve",
                               "--animation", str(anim), "--metrics", str(out / "metrics.json"),
                               "--data", str(data), "--res", str(args.res),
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

    source = SubjectDir(subject)
    meta = source.meta
    extrap = sorted({parse_frame_id(fid)[0] for fid in source.splits()["extrap"]})
    _cli(["fit", str(source.frames_dir), "--out", str(fitted), "--body", meta.body_model,
          "--extrap", ",".join(extrap), "--every", "5", "--fps", str(meta.fps or 30.0),
          "--force", *(["--quiet"] if args.quiet else []), *args.fit_setting])
    attach_ground_truth(subject, fitted)
    figures = fit_figures(load_body_model(meta.body_model), fitted, subject)
    report = json.loads(SubjectDir(fitted).fit_report_path.read_text())
    figures["seconds"] = report["seconds"]
    figures["rejected"] = report["rejected"]
    figures["refitted"] = report["summary"]["refitted"]
    atomic_write_json(fitted.parent / "fit.json", figures)


def _evaluate(argv: list[str], subject: Path, data: Path, out: Path) -> None:
    """``scanimate eval`` (``argv``) of the scored frames, and with per-method poses
    ``poses.json``: the seconds per frame of each method's pose refinement and, where ``data``
    is a fitted copy of the synthetic ``subject``, ours's refined poses against the truth next
    to the fit's (:func:`scanimate.eval.fit_truth.fit_figures`)."""
    import numpy as np

    from scanimate.body import load_body_model
    from scanimate.eval.fit_truth import fit_figures
    from scanimate.utils.io import atomic_write_json

    _cli(argv)
    splits = json.loads((out / "metrics.json").read_text())["splits"]
    refined = {s: res["pose_refinement"] for s, res in splits.items()
               if "pose_refinement" in res}
    if not refined:
        return
    seconds = {}
    for split in refined.values():
        for name, info in split.items():
            if "per_frame" in info:
                seconds.setdefault(name, []).extend(f["seconds"] for f in
                                                    info["per_frame"].values())
    ours = {fid: f for split in refined.values()
            for fid, f in split.get("ours", {}).get("per_frame", {}).items()}
    info: dict = {"frames": len(ours), "ids": list(ours),
                  "seconds_per_frame": {k: sum(v) / len(v) for k, v in seconds.items()},
                  "scan_to_avatar_mm": [sum(f["before_mm"] for f in ours.values()) / len(ours),
                                        sum(f["after_mm"] for f in ours.values()) / len(ours)]
                  if ours else None}
    if ours and data != subject and SubjectDir(subject).read_gt_poses() is not None:
        body = load_body_model(SubjectDir(data).meta.body_model)
        ids = list(ours)
        before = fit_figures(body, data, subject, ids=ids)
        after = fit_figures(body, data, subject, ids=ids, poses={
            fid: (np.asarray(f["pose"]), np.asarray(f["transl"])) for fid, f in ours.items()})
        info |= {k: [before[k], after[k]] for k in ("mpjpe_mm", "rotation_deg")}
    atomic_write_json(out / "poses.json", info)


def _training_poses(subject: Path, data: Path, run_dir: Path, out: Path) -> None:
    """``training_poses.json``: the training frames' poses as the run refined them
    (``RUN/poses.npz``) and as fitted, both against the synthetic truth (MPJPE, rotation);
    nothing when the run kept its fits or ``data`` is not a fitted copy of ``subject``."""
    import numpy as np

    from scanimate.body import load_body_model
    from scanimate.eval.fit_truth import fit_figures
    from scanimate.models.frame_poses import FramePoses
    from scanimate.utils.io import atomic_write_json

    path = out / "training_poses.json"
    path.unlink(missing_ok=True)
    poses_file = run_dir / "poses.npz"
    if data == subject or not poses_file.is_file() or SubjectDir(subject).read_gt_poses() is None:
        return
    refined = FramePoses.load(poses_file)
    body = load_body_model(SubjectDir(data).meta.body_model)
    before = fit_figures(body, data, subject, ids=refined.ids)
    after = fit_figures(body, data, subject, ids=refined.ids, poses={
        fid: (np.asarray(p), np.asarray(t))
        for fid, p, t in zip(refined.ids, refined.pose, refined.transl, strict=True)},
        betas=refined.betas)
    info = {"frames": len(refined.ids)}
    for key in ("mpjpe_mm", "rotation_deg", "rest_joint_mm"):
        info[key] = [before[key], after[key]]
    info["frames_over_40mm"] = [int(np.sum(np.asarray(r["per_frame_mpjpe_mm"]) > 40))
                                for r in (before, after)]
    atomic_write_json(path, info)


def _training_poses_summary(out: Path) -> str:
    """A sentence on the training poses refined in training (from ``training_poses.json``)."""
    path = out / "training_poses.json"
    if not path.is_file():
        return ""
    r = json.loads(path.read_text())
    return (f" Training refined the {r['frames']} training frames' poses with the avatar: "
            f"against the truth, MPJPE {r['mpjpe_mm'][0]:.1f} -> {r['mpjpe_mm'][1]:.1f} mm, "
            f"rotation error {r['rotation_deg'][0]:.1f} -> {r['rotation_deg'][1]:.1f} degrees "
            f"(fit -> refined); how far each frame moved: `run/poses_report.html`.")


def _poses_summary(out: Path) -> str:
    """Sentences on the scored frames' per-method poses (from ``poses.json``)."""
    path = out / "poses.json"
    if not path.is_file():
        return (" Every method below is scored in the poses of the subject it was trained on "
                "(shared poses).")
    r = json.loads(path.read_text())
    from scanimate.eval.surface import method_label

    timed = ", ".join(f"{method_label(k)} {v:.1f} s" for k, v in
                      r["seconds_per_frame"].items())
    text = (f" The first table below scores each method in the {r['frames']} scored frames' "
            f"poses refined against their scans for its own surface (seconds per frame: "
            f"{timed}; the naked body stays in the fit, the body fitted to the scan); the "
            f"second scores every method in the fit's poses.")
    if "mpjpe_mm" in r:
        text += (f" Our avatar's refined poses against the truth: MPJPE {r['mpjpe_mm'][0]:.1f} -> "
                 f"{r['mpjpe_mm'][1]:.1f} mm, rotation error {r['rotation_deg'][0]:.1f} -> "
                 f"{r['rotation_deg'][1]:.1f} degrees; the scans' median distance to the "
                 f"avatar {r['scan_to_avatar_mm'][0]:.2f} -> {r['scan_to_avatar_mm'][1]:.2f} "
                 f"mm.")
    return text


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
    """report.md and report.html: the one report of :func:`build_report`, rendered to each."""
    report = build_report(out, seconds, args)
    atomic_write_text(out / "report.md", to_markdown(report))
    atomic_write_text(out / "report.html", to_html(report))


def _run_device(run_dir: Path) -> str:
    """The ``device`` setting the run was trained with ("auto" when there is no run)."""
    from scanimate.config import from_yaml

    path = run_dir / "config.yaml"
    return from_yaml(path.read_text()).device if path.is_file() else "auto"


def build_report(out: Path, seconds: dict[str, float], args: argparse.Namespace) -> Report:
    """The demo's report from the files in ``out``: the subject and the body fits, surface
    and colour errors with baselines (and the per-frame plots, HTML only), the animation and
    its videos, the viewer, the pictures, the wall time of each step and the machine.

    Args:
        out: the demo's output folder; seconds: step name -> wall seconds.
        args: the demo's arguments (presets, seed, motion and its frames).
    """
    from scanimate.eval.color import format_color_table
    from scanimate.eval.surface import format_report
    from scanimate.view.report_html import per_frame_plots

    metrics = json.loads((out / "metrics.json").read_text())
    splits = metrics.get("splits", metrics)
    colors = format_color_table(splits)
    subject = SubjectDir(out / "subject")
    motion = json.loads((out / "animation" / "motion.json").read_text())
    split = {name: [] for name in SPLITS} | (subject.meta.split or {})  # scans not needed
    intro = Paragraph(
        f"Subject: synthetic `{subject.meta.name}` ({args.preset} preset, seed {args.seed}), "
        f"garments {', '.join(subject.meta.extra.get('garments', []))}, "
        f"{sum(len(v) for v in split.values())} scans (train {len(split['train'])}, interp "
        f"{len(split['interp'])}, extrap {len(split['extrap'])}). Training preset: "
        f"`{args.train_preset}`. {_fit_summary(out)}{_training_poses_summary(out)}"
        f"{_poses_summary(out)}")
    surface = Section("Surface error against ground truth (lower is better)", [
        Paragraph('D_s2m and Chamfer in mm, D_n = mean (1 - cos) of normals. "ours" = the '
                  "trained avatar (local pose encoding); baselines computed by the same code on "
                  "the same frames. The global-encoding baseline needs a second training run "
                  "and is left out of the demo (see `scanimate eval --baseline-run`).",
                  note=True),
        *parse_markdown(format_report(splits)), Html(per_frame_plots(splits))])
    colour = Section("Colour error against ground truth", [
        Paragraph("Mean absolute RGB difference, colours in [0, 1].", note=True),
        *(parse_markdown(colors) if colors else
          [Paragraph("(no texture field or no GT colours)")])])
    videos = [Video(name, caption) for name, caption in (
        ("animation.mp4", f"{args.motion}: the avatar animated"),
        ("interp.mp4", "held-out interpolation frames: GT | prediction | error"),
        ("extrap.mp4", "held-out extrapolation frames: GT | prediction | error"))
        if (out / name).is_file()]
    animation = Section("Animation", [Paragraph(
        f"`{args.motion}` frames {args.motion_frames} every {args.stride}: {motion['frames']} "
        f"meshes at {motion['fps']:g} fps, {motion['seconds_per_frame']:.2f} s per frame at "
        f"{motion['resolution']}^3, in `animation/`."), *videos])
    sections = [surface, colour, animation]
    if (out / "viewer" / "index.html").is_file():
        shots = sorted((out / "viewer" / "screenshots").glob("*.png"))
        sections.append(Section("Interactive viewer", [
            Paragraph("The rigged avatar, every motion as an animation (GLB: Blender, game "
                      "engines, the web): [viewer/avatar.glb](viewer/avatar.glb). The web "
                      "viewer: [viewer/index.html](viewer/index.html); browsers run no modules "
                      "from file:// pages, so it needs a local web server: "
                      f"`scanimate view {out / 'viewer'}` (or serve this folder: the frame "
                      "below shows it)."),
            Html('<iframe src="viewer/index.html" title="viewer" loading="lazy"></iframe>'),
            *(Image(f"viewer/screenshots/{p.name}", f"viewer: {p.stem}", width=300)
              for p in shots)]))
    pictures = sorted(p.name for p in out.glob("*.png")) + [
        p for p in ("subject/preview.png", "fitted/fit_overlay.png") if (out / p).is_file()]
    sections.append(Section("Pictures", [Image(p, p) for p in pictures]))
    sections.append(Section("Wall time per step (s)", [Table(
        ["step", "seconds"], [[k, f"{v:.1f}"] for k, v in seconds.items()], [False, True])]))
    return Report("scanimate demo report", machine_line(_run_device(out / "run")), [intro],
                  sections)

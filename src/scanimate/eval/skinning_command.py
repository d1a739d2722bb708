"""``scanimate eval-skinning RUN_DIR [--data SUBJECT_DIR] [--json FILE] [--picture FILE]
[--frames N]``."""

from __future__ import annotations

import argparse
from pathlib import Path

from scanimate.errors import ConfigError, InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help="a run directory, as the train command writes it")
    parser.add_argument("--data", type=Path, default=None,
                        help="subject directory (default: the one the run was trained on)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument("--picture", type=Path, default=None,
                        help="PNG of canonicalised scans coloured by error, next to the GT")
    parser.add_argument("--frames", type=int, default=None,
                        help="score only N training scans, evenly spaced (default: all)")


def evaluate_run(run_dir: Path, data: Path | None = None, frames: int | None = None) -> dict:
    """Load a run and its subject, and compute the skinning figures (on ``frames`` scans,
    evenly spaced; all of them for None). A subject whose ``subject.json`` says it has no
    skinning-weight ground truth (a simulated garment) gives ``{"run", "skipped": reason}``:
    the figures are skipped, never computed against a stand-in."""
    if frames is not None and frames < 1:
        raise ConfigError("--frames must be >= 1")
    from scanimate.data.dataset import select_frames
    from scanimate.eval.skinning import evaluate_skinning, load_gt, skinning_truth_absent
    from scanimate.models.trained_run import TrainedRun

    run = TrainedRun.open(run_dir, data)
    absent = skinning_truth_absent(run.subject_dir)
    if absent is not None:
        return {"run": str(run_dir), "skipped": absent}
    cfg = run.cfg
    subject = run.subject()
    space = run.canonical_space(subject)
    model, _ = run.load_skinning(subject, space)
    scans = select_frames(run.posed_scans(subject, space), frames)
    rest_joints = subject.rest_joints()
    gt = load_gt(run.subject_dir, [s.id for s in scans], space.pose, rest_joints.numpy(),
                 subject.body.parents)
    if gt is None:
        raise InputError("subject has no ground truth (gt/canonical.ply + gt/weights.npy, "
                         "and gt/rest.ply for a run in another canonical pose)",
                         run.subject_dir)
    canon_body = subject.canonical_body(space.pose).numpy()
    results = evaluate_skinning(model, scans, gt[0], gt[1], gt[2],
                                subject.body.tensor("weights"), canon_body, rest_joints[0],
                                cfg.skinning.refine_iterations,
                                stretch=cfg.skinning.distortion_stretch,
                                shrink=cfg.skinning.distortion_shrink)
    results["run"] = str(run_dir)
    results["inverse_mode"] = cfg.skinning.net.inverse_mode
    results["refine_iterations"] = cfg.skinning.refine_iterations
    results["_scans"] = scans
    results["_model"] = model
    results["_gt"] = gt
    results["_limits"] = (cfg.skinning.distortion_stretch, cfg.skinning.distortion_shrink)
    return results


def run(args: argparse.Namespace) -> int:
    from scanimate.eval.skinning import format_table
    from scanimate.utils.io import atomic_write_json

    res = evaluate_run(args.run, args.data, args.frames)
    public = {k: v for k, v in res.items() if not k.startswith("_")}
    if "skipped" in public:
        print(f"skinning figures skipped: {public['skipped']}")
        if args.json:
            atomic_write_json(args.json, public)
        return 0
    print(format_table({"learned": public}))
    floor = public["canonicalisation"].get("gt_weights")
    if floor:
        print(f"floor (scans canonicalised with the GT weights): mean {floor['mean_mm']:.3f} mm,"
              f" p95 {floor['p95_mm']:.3f} mm, kept {100 * floor['kept_area']:.1f} %")
    alone = public["canonicalisation"].get("learned_without_refinement")
    if alone:
        print(f"learned, g^s alone (no refinement with g^c): mean {alone['mean_mm']:.3f} mm, "
              f"p95 {alone['p95_mm']:.3f} mm, kept {100 * alone['kept_area']:.1f} %")
    print(f"cycle residual (m): {public['canonicalisation_energy']['learned']:.5f}")
    if args.json:
        atomic_write_json(args.json, public)
    if args.picture:
        from scanimate.eval.skinning_picture import error_picture

        error_picture(args.picture, res["_model"], res["_scans"], res["_gt"][0],
                      refine_iterations=res["refine_iterations"], limits=res["_limits"])
        print(f"picture: {args.picture}")
    return 0

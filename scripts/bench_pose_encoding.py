"""The two directions of the local pose encoding's map M (``geometry.pose_map_sees``): what each
masks on a subject, and optionally a geometry training comparison.

    python scripts/bench_pose_encoding.py --subject out/bench/subject --out out/bench/posemap.json
    python scripts/bench_pose_encoding.py --subject DIR --train --preset paper [key=value ...]

Mask statistics (always, seconds): per direction the map itself (the joints a point weighted to
each joint sees) and, over the subject's canonical minimal body with its body-model weights (or
the g^c of ``--run``), how many joints each vertex sees (m_k > ``--threshold``), the mass
sum_k m_k it gets, and the size |p(x)| of its encoding over ``--frames`` training poses.

Training comparison (``--train``; hours for the default subject on 2 CPU cores): trains the
skinning stages once (or reuses ``--skinning-run``), copies that run once per direction, trains
the geometry stage of each with ``geometry.pose_map_sees`` set, and scores both with
``scanimate eval`` (D_s2m, D_n, Chamfer on interp and extrap). The overrides go to every
training run. Prints the tables, writes JSON.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from scanimate.cli import main as cli
from scanimate.utils.io import atomic_write_json

DIRECTIONS = ("ancestors", "descendants")


def map_rows(pose_map: torch.Tensor) -> dict[str, list[str]]:
    """Per joint, the joints a point weighted to it alone sees."""
    from scanimate.body.skeleton import JOINT_NAMES

    return {JOINT_NAMES[i]: [JOINT_NAMES[k + 1] for k in torch.nonzero(row).flatten().tolist()]
            for i, row in enumerate(pose_map)}


def mask_statistics(weights: torch.Tensor, pose_map: torch.Tensor, features: torch.Tensor,
                    threshold: float) -> dict:
    """(V, 24) weights, (24, 23) map, (F, 23, 4) pose features -> JSON-able figures."""
    m = weights @ pose_map  # (V, 23)
    seen = (m > threshold).sum(-1).float()
    norms = torch.stack([(m[:, :, None] * f[None]).flatten(1).norm(dim=-1) for f in features])
    full = features.flatten(1).norm(dim=-1)  # the unmasked (global) encoding's size
    return {
        "joints_seen": {"mean": float(seen.mean()), "median": float(seen.median()),
                        "min": int(seen.min()), "max": int(seen.max())},
        "mask_sum_mean": float(m.sum(-1).mean()),
        "active_fraction": float((m > threshold).float().mean()),
        "encoding_norm_mean": float(norms.mean()),
        "encoding_norm_over_global": float((norms / full[:, None].clamp_min(1e-12)).mean()),
    }


def subject_inputs(subject_dir: Path, run_dir: Path | None, num_frames: int):
    """Canonical body weights (V, 24) (body model's, or g^c of the run) and (F, 23, 4) pose
    features of up to ``num_frames`` training poses."""
    from scanimate.data.dataset import SubjectDataset, select_frames
    from scanimate.data.subject import Subject
    from scanimate.models.trained_run import TrainedRun
    from scanimate.nets.pose_encoding import joint_rotation_features

    subject = Subject.load(subject_dir, all_frames=False)
    if run_dir is None:
        weights = subject.body.tensor("weights").float()
    else:
        run = TrainedRun.open(run_dir, subject_dir)
        space = run.canonical_space(subject)
        model, _ = run.load_skinning(subject, space)
        with torch.no_grad():
            weights = model.forward_weights(subject.canonical_body(space.pose)[None])[0]
    ds = SubjectDataset(subject_dir, split="train")
    poses = np.stack([ds[i].pose for i in select_frames(ds.ids, num_frames)])
    return weights, joint_rotation_features(torch.as_tensor(poses, dtype=torch.float32))


def statistics(args) -> dict:
    from scanimate.nets.pose_encoding import ancestor_map

    weights, features = subject_inputs(args.subject, args.run, args.frames)
    out = {"weights_from": "body model" if args.run is None else f"g^c of {args.run}",
           "frames": int(features.shape[0]), "levels": args.levels,
           "threshold": args.threshold}
    for sees in DIRECTIONS:
        pose_map = ancestor_map(levels=args.levels, sees=sees)
        out[sees] = {"sees": map_rows(pose_map),
                     "map": [[round(v, 6) for v in row] for row in pose_map.tolist()],
                     **mask_statistics(weights, pose_map, features, args.threshold)}
    return out


def print_statistics(stats: dict) -> None:
    print(f"mask statistics ({stats['weights_from']}, {stats['frames']} poses, "
          f"levels {stats['levels']}, seen: m_k > {stats['threshold']})")
    print("| direction | joints seen mean / median / max | sum m | active | |p| / |global| |")
    print("|---|---:|---:|---:|---:|")
    for sees in DIRECTIONS:
        s = stats[sees]
        j = s["joints_seen"]
        print(f"| {sees} | {j['mean']:.2f} / {j['median']:.0f} / {j['max']} | "
              f"{s['mask_sum_mean']:.3f} | {s['active_fraction']:.3f} | "
              f"{s['encoding_norm_over_global']:.3f} |")
    for joint in ("pelvis", "left_knee", "left_elbow", "head"):
        seen = {sees: ", ".join(stats[sees]["sees"][joint]) or "nothing" for sees in DIRECTIONS}
        print(f"{joint}: " + "; ".join(f"{sees} sees {seen[sees]}" for sees in DIRECTIONS))


def train_and_score(args) -> dict:
    """Skinning once, geometry per direction, ``scanimate eval`` of each."""
    timings = {}
    common = ["--preset", args.preset, "--quiet"]
    skin = args.skinning_run
    if skin is None:
        skin = args.runs / "skinning"
        t0 = time.perf_counter()
        assert cli(["train", str(args.subject), "--out", str(skin), "--stages", "skinning",
                    "--force", *common, *args.overrides]) == 0
        timings["skinning"] = time.perf_counter() - t0
    results = {}
    for sees in DIRECTIONS:
        run = args.runs / sees
        if run.exists():
            shutil.rmtree(run)
        shutil.copytree(skin, run, ignore=shutil.ignore_patterns("logs", "geometry*",
                                                                 "texture*"))
        t0 = time.perf_counter()
        assert cli(["train", str(args.subject), "--out", str(run), "--stages", "geometry",
                    "--resume", *common, *args.overrides,
                    f"geometry.pose_map_sees={sees}"]) == 0, sees
        timings[f"geometry {sees}"] = time.perf_counter() - t0
        scores = run / "eval.json"
        eval_args = ["eval", str(run), "--json", str(scores), "--res", str(args.res),
                     "--no-baselines", "--poses", "shared"]
        if args.eval_frames:
            eval_args += ["--frames", str(args.eval_frames)]
        assert cli(eval_args) == 0, sees
        splits = json.loads(scores.read_text())["splits"]
        results[sees] = {split: {k: v for k, v in res["methods"]["ours"].items()
                                 if k != "per_frame"} | {"frames": len(res["frames"])}
                         for split, res in splits.items()}
    return {"preset": args.preset, "overrides": args.overrides, "results": results,
            "timings_s": timings}


def print_comparison(comp: dict) -> None:
    print(f"geometry per pose-map direction (preset {comp['preset']}, "
          f"overrides {' '.join(comp['overrides']) or 'none'})")
    print("| direction | split | frames | D_s2m mm | D_n | Chamfer mm |")
    print("|---|---|---:|---:|---:|---:|")
    for sees, splits in comp["results"].items():
        for split, r in splits.items():
            print(f"| {sees} | {split} | {r['frames']} | {r['s2m_mm']:.3f} | "
                  f"{r['normal']:.4f} | {r['chamfer_mm']:.3f} |")
    print("times: " + ", ".join(f"{k} {v:.0f} s" for k, v in comp["timings_s"].items()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subject", type=Path, default=Path("out/bench/subject"),
                        help="subject directory (synthesised with --synth-preset if missing)")
    parser.add_argument("--synth-preset", default="default", help="default or tiny")
    parser.add_argument("--out", type=Path, default=Path("out/bench/posemap.json"))
    parser.add_argument("--run", type=Path, default=None,
                        help="a trained run whose g^c gives the statistics' weights")
    parser.add_argument("--levels", type=int, default=4, help="geometry.pose_map_levels")
    parser.add_argument("--threshold", type=float, default=0.01)
    parser.add_argument("--frames", type=int, default=12, help="training poses for |p(x)|")
    parser.add_argument("--train", action="store_true", help="run the training comparison")
    parser.add_argument("--runs", type=Path, default=Path("out/bench/posemap_runs"))
    parser.add_argument("--skinning-run", type=Path, default=None,
                        help="reuse this run's skinning stage instead of training one")
    parser.add_argument("--preset", default="fast")
    parser.add_argument("--res", type=int, default=128, help="eval marching-cubes resolution")
    parser.add_argument("--eval-frames", type=int, default=None, help="eval frames per split")
    parser.add_argument("overrides", nargs="*", help="train overrides, key=value")
    args = parser.parse_args()

    if not args.subject.exists():
        assert cli(["synth", "--out", str(args.subject), "--preset", args.synth_preset]) == 0
    report = {"subject": str(args.subject), "statistics": statistics(args)}
    print_statistics(report["statistics"])
    if args.train:
        report["comparison"] = train_and_score(args)
        print_comparison(report["comparison"])
    atomic_write_json(args.out, report)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

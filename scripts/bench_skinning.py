"""Skinning figures against ground truth: learned fields vs the nearest-body baseline, and the
ablations (the body priors alone, no body priors, pose-regression inverse net, no cycle losses,
smoothness without concave exclusion, cycle terms that train g^s only).

    python scripts/bench_skinning.py --subject out/bench/subject --out out/bench/skinning.json

Synthesises the default subject first when ``--subject`` does not exist. Prints a markdown table
and wall times, writes JSON and a PNG of canonicalisation errors.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from scanimate.cli import main as cli

VARIANTS = {
    "auto-decoding (ours)": [],
    # The body-weight priors the nets correct, with nothing learned (a learning rate of 0
    # leaves the corrections at their zero start).
    "body priors alone": ["skinning.pretrain.epochs=1", "skinning.joint.epochs=1",
                          "skinning.pretrain.lr=0", "skinning.joint.lr=0"],
    "no body priors": ["skinning.net.forward_prior=none", "skinning.net.inverse_prior=none"],
    "pose regression": ["skinning.net.inverse_mode=pose"],
    "no cycle losses": ["skinning.cycle=false"],
    # the cycle terms train g^s only; g^c keeps to E_B
    "cycle trains g^s only": ["skinning.cycle_trains_forward=false"],
    "no concave exclusion": ["skinning.concave_exclusion=false"],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subject", type=Path, default=Path("out/bench/subject"))
    parser.add_argument("--runs", type=Path, default=Path("out/bench/runs"))
    parser.add_argument("--out", type=Path, default=Path("out/bench/skinning.json"))
    parser.add_argument("--preset", default="fast")
    parser.add_argument("--only", default="", help="comma-separated variant names")
    parser.add_argument("--frames", type=int, default=None,
                        help="score N evenly spaced training scans (default: all)")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    from scanimate.eval.skinning import format_table
    from scanimate.eval.skinning_command import evaluate_run
    from scanimate.eval.skinning_picture import error_picture

    timings = {}
    if not args.subject.exists():
        t0 = time.perf_counter()
        assert cli(["synth", "--out", str(args.subject), "--preset", "default"]) == 0
        timings["synth"] = time.perf_counter() - t0
    results = {}
    chosen = [v for v in VARIANTS if not args.only or v in args.only.split(",")]
    for name in chosen:
        run = args.runs / name.split(" (")[0].replace(" ", "-")
        t0 = time.perf_counter()
        code = cli(["train", str(args.subject), "--out", str(run), "--preset", args.preset,
                    "--stages", "skinning", "--force", "--quiet", *VARIANTS[name], *args.overrides])
        assert code == 0, name
        timings[name] = time.perf_counter() - t0
        res = evaluate_run(run, frames=args.frames)
        if name == chosen[0]:
            error_picture(args.out.with_suffix(".png"), res["_model"], res["_scans"],
                          res["_gt"][0], refine_iterations=res["refine_iterations"],
                          limits=res["_limits"])
        results[name] = {k: v for k, v in res.items() if not k.startswith("_")}
        results[name]["train_seconds"] = timings[name]
        print(f"{name}: trained in {timings[name]:.1f} s", flush=True)
    print(format_table(results))
    floor = results[chosen[0]]["canonicalisation"].get("gt_weights")
    if floor:
        print(f"floor (GT weights): mean {floor['mean_mm']:.3f} mm, p95 {floor['p95_mm']:.3f} mm")
    for name, r in results.items():
        alone = r["canonicalisation"].get("learned_without_refinement")
        if alone:
            print(f"{name}: g^s alone (no refinement) mean {alone['mean_mm']:.3f} mm, "
                  f"p95 {alone['p95_mm']:.3f} mm")
        print(f"{name}: cycle residual {1e3 * r['canonicalisation_energy']['learned']:.2f} mm, "
              f"train {r['train_seconds']:.1f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"results": results, "timings": timings}, indent=2))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()

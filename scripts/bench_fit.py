"""Body fitting against the truth: ``scanimate fit`` on subjects ``scanimate synth`` made.

    python scripts/bench_fit.py [--rows default,skirt,pose_noise,mm_zup,shuffled]
        [--work out/bench_fit] [--json out/bench_fit/fit.json] [--downstream [--retrain]]
        [--seeds 1,2]

Rows (each fits the scans only; the true fits in the subject are never read by the fitter):

* ``default``: the default subject (seed 0);
* ``skirt``: ``--garments tshirt,skirt`` (seed 12), the formula skirt;
* ``pose_noise``: the default subject written with ``--pose-noise 0.05`` (the noise is in the
  written fits, which the fitter ignores: the row checks that it does);
* ``mm_zup``: the default subject's scans rewritten in millimetres with z up;
* ``shuffled``: the default subject's scans copied in a random order (names kept).

Figures per row: MPJPE (mm, absolute, 24 joints), mean global joint rotation error (degrees;
also split into the twist about each joint's bone and the swing left,
:func:`scanimate.eval.fit_metrics.twist_and_swing_deg`), rest-body vertex error (mm),
seconds for the first frame and per later frame (the fitter's own timings), and the rows'
largest MPJPE difference from ``default`` (the input-variant figure).
``--downstream`` also trains the fast preset on the fitted default subject and on the true
fits, and scores both with ``scanimate eval`` (D_s2m, mm, interp and extrap), the fitted run
also in its held-out frames' poses refined with it (``scanimate refit --frames 4``), and,
as a control, the true-fit run in its true poses refined with it (a refit that only moved the
avatar onto the scan, not the pose onto the truth, would lower this one too);
``--retrain`` adds a second round (every frame refitted, trained again, refitted).
``--seeds 1,2`` fits the default row again with those solver seeds (``scanimate fit ...
seed=N``: the per-iteration scan points and every scan's point pool drawn anew) and reports
each figure's mean, minimum and maximum over the draws (``default_seeds``), which says how
much of a difference between two single fits the draws alone explain. Synthetic subjects and
fits are cached under ``--work``. Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from bench_common import report

ROWS = ("default", "skirt", "pose_noise", "mm_zup", "shuffled")
SYNTH = {"default": ["--preset", "default", "--seed", "0"],
         "skirt": ["--preset", "default", "--seed", "12", "--garments", "tshirt,skirt"],
         "pose_noise": ["--preset", "default", "--seed", "0", "--pose-noise", "0.05"]}
SPLIT = ["--extrap", "twist,kick", "--every", "5"]
DRAWN = ("mpjpe_mm", "rotation_deg", "rest_vertex_mm")
"""The figures whose spread over solver seeds ``--seeds`` reports."""


def _cli(args: list[str]) -> None:
    from scanimate.cli import main
    from scanimate.errors import InputError

    if main(args) != 0:
        raise InputError(f"step failed: scanimate {' '.join(args[:2])}")


def synthetic(work: Path, name: str) -> Path:
    out = work / "synth" / name
    if not (out / "subject.json").is_file():
        if out.exists():
            shutil.rmtree(out)
        _cli(["synth", "--out", str(out), *SYNTH[name]])
    return out


def variant_scans(work: Path, row: str, source: Path) -> tuple[Path, tuple[float, np.ndarray]]:
    """The folder of scans a row fits and how its files relate to the synthetic world."""
    from scanimate.data.meshio import read_mesh, scan_stem, write_mesh
    from scanimate.data.units import rotation_to_y_up

    if row in SYNTH:
        return source / "frames", (1.0, np.eye(3))
    folder = work / "scans" / row
    a = rotation_to_y_up("z").T if row == "mm_zup" else np.eye(3)
    s = 1000.0 if row == "mm_zup" else 1.0
    scans = sorted(p for p in (source / "frames").iterdir() if scan_stem(p) is not None)
    if not folder.is_dir() or len(list(folder.glob("*.ply"))) != len(scans):
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        order = np.random.default_rng(0).permutation(len(scans)) if row == "shuffled" else \
            range(len(scans))
        for k in order:
            mesh = read_mesh(scans[k])
            mesh.vertices = s * mesh.vertices @ a.T
            write_mesh(folder / f"{scan_stem(scans[k])}.ply", mesh)  # as a scanner would
    return folder, (s, a)


def fit_row(work: Path, row: str, log, seed: int = 0) -> dict:
    """The figures of one row, fitted with the solver's ``seed`` (0: the default)."""
    from scanimate.body import load_body_model
    from scanimate.eval.fit_truth import fit_figures

    source = synthetic(work, "default" if row in ("mm_zup", "shuffled") else row)
    scans, transform = variant_scans(work, row, source)
    out = work / "fits" / (row if seed == 0 else f"{row}-seed{seed}")
    if not (out / "fit_report.json").is_file():
        log(f"fitting {row}{f' (seed {seed})' if seed else ''} ...")
        _cli(["fit", str(scans), "--out", str(out), "--quiet", "--force", *SPLIT,
              *([f"seed={seed}"] if seed else [])])
    rep = json.loads((out / "fit_report.json").read_text())
    body = load_body_model(json.loads((source / "subject.json").read_text())["body_model"])
    fig = fit_figures(body, out, source, transform)
    per_frame = fig.pop("per_frame_mpjpe_mm")
    secs = [f["seconds"] for f in rep["frames"]]
    return {**{k: round(v, 3) for k, v in fig.items() if isinstance(v, float)},
            "frames": fig["frames"], "rejected": len(rep["rejected"]),
            "refitted": rep["summary"]["refitted"],
            "seconds_first_frame": round(secs[0], 2),
            "seconds_per_later_frame": round(float(np.mean(secs[1:])) if len(secs) > 1 else 0,
                                             3),
            "seconds_refine_per_frame": round(rep["seconds"]["refine"] / len(secs), 3),
            "seconds_per_frame": round(rep["seconds"]["per_frame"], 3),
            "units": rep["world"]["units"], "up": rep["world"]["up"],
            "worst_frames": sorted(zip(per_frame, fig["ids"], strict=True))[-3:],
            "per_joint_rotation_deg": fig["per_joint_rotation_deg"],
            "per_joint_twist_deg": fig["per_joint_twist_deg"],
            "per_joint_mpjpe_mm": fig["per_joint_mpjpe_mm"]}


def downstream(work: Path, log, retrain: bool = False) -> dict:
    """D_s2m of the fast preset trained on the fitted default subject and on the true fits,
    and of the fitted run scored in its held-out poses refined with it (``scanimate
    refit``); with ``retrain``, also after a second round (:func:`retrained`)."""
    from scanimate.eval.fit_truth import attach_ground_truth

    source = synthetic(work, "default")
    fitted = work / "fits" / "default"
    attach_ground_truth(source, fitted)
    refits = {"fitted_refit": (fitted, work / "fits" / "default-refit"),
              "true_refit": (source, work / "fits" / "true-refit")}
    out = {}
    for name, subject, run in (("fitted", fitted, "fitted"), ("true", source, "true"),
                               ("fitted_refit", refits["fitted_refit"][1], "fitted"),
                               ("true_refit", refits["true_refit"][1], "true")):
        run_dir = work / "runs" / run
        metrics = work / "runs" / f"{name}.json"
        if not metrics.is_file():
            if not (run_dir / "texture.json").is_file():
                log(f"training on the {name} fits ...")
                _cli(["train", str(subject), "--out", str(run_dir), "--preset", "fast",
                      "--quiet", *(["--resume"] if (run_dir / "config.yaml").is_file()
                                   else [])])
            if name in refits:
                log(f"refitting the held-out frames with the {run} run ...")
                _cli(["refit", str(run_dir), "--data", str(refits[name][0]), "--out",
                      str(subject), "--frames", "4", "--force", "--quiet"])
            _cli(["eval", str(run_dir), "--data", str(subject), "--split", "both", "--json",
                  str(metrics), "--frames", "4", "--res", "128"])
        out[name] = ours_s2m(metrics)
    if retrain:
        out["retrained_refit"] = retrained(work, fitted, log)
    for name in ("fitted", "fitted_refit", "retrained_refit", "true_refit"):
        if name in out:
            out[f"ratio_{name}"] = {s: round(out[name][s] / out["true"][s], 3)
                                    for s in out["true"]}
    return out


def retrained(work: Path, fitted: Path, log) -> dict:
    """D_s2m after a second round: every frame refitted with the fitted run, the fast preset
    trained again on those poses, and the held-out frames refitted with the new run."""
    every = work / "fits" / "default-refit-all"
    run = work / "runs" / "retrained"
    held = work / "fits" / "default-refit-2"
    metrics = work / "runs" / "retrained_refit.json"
    if not metrics.is_file():
        if not (run / "texture.json").is_file():
            log("refitting every frame with the fitted run, then training again ...")
            _cli(["refit", str(work / "runs" / "fitted"), "--data", str(fitted), "--out",
                  str(every), "--split", "all", "--force", "--quiet"])
            _cli(["train", str(every), "--out", str(run), "--preset", "fast", "--quiet",
                  *(["--resume"] if (run / "config.yaml").is_file() else [])])
        _cli(["refit", str(run), "--data", str(every), "--out", str(held), "--frames", "4",
              "--force", "--quiet"])
        _cli(["eval", str(run), "--data", str(held), "--split", "both", "--json",
              str(metrics), "--frames", "4", "--res", "128"])
    return ours_s2m(metrics)


def ours_s2m(metrics: Path) -> dict:
    """"ours" D_s2m (mm) per split of a ``scanimate eval --json`` file."""
    splits = json.loads(metrics.read_text())
    splits = splits.get("splits", splits)
    return {s: round(float(splits[s]["methods"]["ours"]["s2m_mm"]), 3)
            for s in ("interp", "extrap") if s in splits}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default=",".join(ROWS))
    parser.add_argument("--work", type=Path, default=Path("out/bench_fit"))
    parser.add_argument("--json", type=Path, default=Path("out/bench_fit/fit.json"))
    parser.add_argument("--downstream", action="store_true")
    parser.add_argument("--retrain", action="store_true",
                        help="with --downstream: also refit every frame, train again and score")
    parser.add_argument("--seeds", default="",
                        help="also fit the default row with these solver seeds (comma-separated,"
                             " e.g. 1,2): the spread of its figures over the draws")
    args = parser.parse_args()
    rows = [r.strip() for r in args.rows.split(",") if r.strip()]
    try:
        seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
    except ValueError:
        print("bench_fit: error: --seeds must be comma-separated integers", file=sys.stderr)
        return 2
    if seeds and ("default" not in rows or 0 in seeds):
        print("bench_fit: error: --seeds needs the default row and seeds other than 0",
              file=sys.stderr)
        return 2
    unknown = set(rows) - set(ROWS)
    if unknown:
        print(f"bench_fit: error: unknown rows {sorted(unknown)}; rows: {', '.join(ROWS)}",
              file=sys.stderr)
        return 2

    def measure(log) -> dict:
        result = {"rows": {r: fit_row(args.work, r, log) for r in rows}}
        if "default" in result["rows"]:
            base = result["rows"]["default"]["mpjpe_mm"]
            result["variant_spread_mm"] = round(max(
                abs(v["mpjpe_mm"] - base) for k, v in result["rows"].items()
                if k in ("mm_zup", "shuffled", "pose_noise", "default")), 3)
        if seeds:
            draws = [result["rows"]["default"]] + [fit_row(args.work, "default", log, k)
                                                   for k in seeds]
            result["default_seeds"] = {"seeds": [0, *seeds], **{
                key: {"values": [d[key] for d in draws],
                      "mean": round(float(np.mean([d[key] for d in draws])), 3),
                      "min": min(d[key] for d in draws), "max": max(d[key] for d in draws)}
                for key in DRAWN}}
        if args.downstream:
            result["downstream_d_s2m_mm"] = downstream(args.work, log, args.retrain)
        return result

    def table(result: dict) -> str:
        lines = ["| row | MPJPE mm | rotation deg (twist / swing) | rest vertex mm | s first "
                 "| s/later frame | refitted | rejected |", "|---|---|---|---|---|---|---|---|"]
        for name, r in result["rows"].items():
            lines.append(f"| {name} | {r['mpjpe_mm']:.1f} | {r['rotation_deg']:.1f} "
                         f"({r['rotation_twist_deg']:.1f} / {r['rotation_swing_deg']:.1f}) | "
                         f"{r['rest_vertex_mm']:.1f} | {r['seconds_first_frame']:.1f} | "
                         f"{r['seconds_per_frame']:.2f} | {r['refitted']} | {r['rejected']} |")
        if "default_seeds" in result:
            d = result["default_seeds"]
            lines.append(f"\ndefault row over solver seeds {d['seeds']} (mean, min-max): " +
                         "; ".join(f"{key} {d[key]['mean']:.2f} ({d[key]['min']:.2f}-"
                                   f"{d[key]['max']:.2f})" for key in DRAWN))
        if "variant_spread_mm" in result:
            lines.append(f"\ninput variants: MPJPE within {result['variant_spread_mm']:.2f} mm "
                         "of the default row")
        if "downstream_d_s2m_mm" in result:
            d = result["downstream_d_s2m_mm"]
            lines.append(f"downstream D_s2m (mm), true fits {d['true']}; against them:")
            for name, label in (("fitted", "fitted"),
                                ("fitted_refit", "fitted, held-out poses refit"),
                                ("retrained_refit", "refit all, trained again, refit"),
                                ("true_refit", "true fits refit (a control)")):
                if name in d:
                    lines.append(f"  {label}: {d[name]} (ratio {d[f'ratio_{name}']})")
        return "\n".join(lines)

    return report("bench_fit", measure, table, args.json)


if __name__ == "__main__":
    raise SystemExit(main())

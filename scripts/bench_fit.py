"""Body fitting against the truth: ``scanimate fit`` on subjects ``scanimate synth`` made.

    python scripts/bench_fit.py [--rows default,skirt,pose_noise,mm_zup,shuffled]
        [--work out/bench_fit] [--json out/bench_fit/fit.json] [--downstream [--retrain]]
        [--seeds 1,2] [--every 3] [--random 20 [--shuffle-names]]

Rows (each fits the scans only; the true fits in the subject are never read by the fitter):

* ``default``: the default subject (seed 0);
* ``skirt``: ``--garments tshirt,skirt`` (seed 12), the formula skirt;
* ``pose_noise``: the default subject written with ``--pose-noise 0.05`` (the noise is in the
  written fits, which the fitter ignores: the row checks that it does);
* ``mm_zup``: the default subject's scans rewritten in millimetres with z up;
* ``shuffled``: the default subject's scans copied in a random order (names kept);
* ``every<N>`` (``--every N``): every N-th scan of the default subject (all motions, in name
  order), names kept: a sequence with N times larger steps;
* ``random<N>`` (``--random N``): N scans drawn at random (seed 0) from every motion of the
  default subject; with ``--shuffle-names`` each is written under another drawn scan's name,
  so that neither the names nor their order say which scans are neighbours.

Figures per row: MPJPE (mm, absolute, 24 joints), mean global joint rotation error (degrees;
also split into the twist about each joint's bone and the swing left,
:func:`scanimate.eval.fit_metrics.twist_and_swing_deg`), rest-body vertex error (mm),
seconds for the first frame and per later frame (the fitter's own timings), and the rows'
largest MPJPE difference from ``default`` (the input-variant figure), the count of accepted
frames whose MPJPE is over 40 mm (``beyond_40mm``) and the fit report's rejections.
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
import re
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
    from scanimate.data.subject_dir import SubjectDir

    out = work / "synth" / name
    if not SubjectDir(out).has_meta():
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


SPARSE = re.compile(r"^(every|random)(\d+)$")
"""Rows made by ``--every N`` and ``--random N``: a subset of the default subject's scans."""


def subset_scans(work: Path, row: str, source: Path, shuffle_names: bool) -> tuple[Path, Path]:
    """The folder of a sparse row's scans (copies of some of ``source``'s, see the module
    docstring) and a truth folder for :func:`fit_figures` (the subject's ``subject.json`` and
    ``gt/poses.npz`` with each drawn scan's truth under the name it was written as)."""
    from scanimate.data.meshio import read_mesh, scan_stem, write_mesh
    from scanimate.data.subject_dir import SubjectDir

    kind, n = SPARSE.match(row).groups()
    n = int(n)
    name = f"{row}-shuffled" if shuffle_names and kind == "random" else row
    folder, truth = work / "scans" / name, work / "scans" / f"{name}-truth"
    scans = sorted((p for p in (source / "frames").iterdir() if scan_stem(p) is not None),
                   key=lambda p: p.name)
    if kind == "every":
        picks = list(range(0, len(scans), n))
    else:
        picks = sorted(np.random.default_rng(0).choice(len(scans), min(n, len(scans)),
                                                       replace=False).tolist())
    names = [scan_stem(scans[k]) for k in picks]
    if name != row:  # each scan under another drawn scan's name
        names = [names[k] for k in np.random.default_rng(1).permutation(len(names))]
    if not (truth / "gt" / "poses.npz").is_file():
        for path in (folder, truth):
            if path.exists():
                shutil.rmtree(path)
        folder.mkdir(parents=True)
        (truth / "gt").mkdir(parents=True)
        for k, new in zip(picks, names, strict=True):
            write_mesh(folder / f"{new}.ply", read_mesh(scans[k]))  # as a scanner would
        gt = dict(np.load(source / "gt" / "poses.npz"))
        index = {str(i): j for j, i in enumerate(gt["ids"])}
        rows = [index[scan_stem(scans[k])] for k in picks]
        frames = len(gt["ids"])
        out = {key: (v[rows] if v.ndim and len(v) == frames else v) for key, v in gt.items()}
        out["ids"] = np.asarray(names)
        np.savez(truth / "gt" / "poses.npz", **out)
        shutil.copyfile(SubjectDir(source).meta_path, SubjectDir(truth).meta_path)
    return folder, truth


def fit_row(work: Path, row: str, log, seed: int = 0, shuffle_names: bool = False) -> dict:
    """The figures of one row, fitted with the solver's ``seed`` (0: the default)."""
    from scanimate.body import load_body_model
    from scanimate.data.subject_dir import SubjectDir
    from scanimate.eval.fit_truth import fit_figures

    sparse = SPARSE.match(row) is not None
    source = synthetic(work, "default" if row in ("mm_zup", "shuffled") or sparse else row)
    if sparse:
        scans, truth = subset_scans(work, row, source, shuffle_names)
        transform, split = (1.0, np.eye(3)), []
        row = scans.name
    else:
        (scans, transform), truth, split = variant_scans(work, row, source), source, SPLIT
    out = work / "fits" / (row if seed == 0 else f"{row}-seed{seed}")
    if not (out / "fit_report.json").is_file():
        log(f"fitting {row}{f' (seed {seed})' if seed else ''} ...")
        _cli(["fit", str(scans), "--out", str(out), "--quiet", "--force", *split,
              *([f"seed={seed}"] if seed else [])])
    rep = json.loads((out / "fit_report.json").read_text())
    body = load_body_model(SubjectDir(source).meta.body_model)
    fig = fit_figures(body, out, truth, transform)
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
            "beyond_40mm": int(sum(m > 40.0 for m in per_frame)),
            "rejected_reasons": {r["id"]: r["reason"] for r in rep["rejected"]},
            "seconds_total": round(rep["seconds"]["total"], 1),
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
            # the fitted run also in per-method poses (refined with it); the rest as scored
            _cli(["eval", str(run_dir), "--data", str(subject), "--split", "both", "--json",
                  str(metrics), "--frames", "4", "--res", "128", "--poses",
                  "both" if name == "fitted" else "shared"])
        out[name] = ours_s2m(metrics, shared=True)
        if name == "fitted" and ours_s2m(metrics, per_method=True):
            out["fitted_per_method"] = ours_s2m(metrics, per_method=True)
    if retrain:
        out["retrained_refit"] = retrained(work, fitted, log)
    for name in ("fitted", "fitted_per_method", "fitted_refit", "retrained_refit",
                 "true_refit"):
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
              str(metrics), "--frames", "4", "--res", "128", "--poses", "shared"])
    return ours_s2m(metrics, shared=True)


def ours_s2m(metrics: Path, shared: bool = False, per_method: bool = False) -> dict:
    """"ours" D_s2m (mm) per split of a ``scanimate eval --json`` file: of its headline table,
    of its shared-pose table (``shared``: the subject's poses) or of its per-method table
    (``per_method``: empty when the file has none)."""
    splits = json.loads(metrics.read_text())
    splits = splits.get("splits", splits)
    out = {}
    for s in ("interp", "extrap"):
        if s not in splits:
            continue
        res = splits[s]
        if shared:
            res = res.get("shared_poses", res)
        elif per_method and res.get("poses") != "per_method":
            continue
        out[s] = round(float(res["methods"]["ours"]["s2m_mm"]), 3)
    return out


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
    parser.add_argument("--every", type=int, default=0, metavar="N",
                        help="also fit every N-th scan of the default subject (row everyN)")
    parser.add_argument("--random", type=int, default=0, metavar="N",
                        help="also fit N scans drawn at random from every motion (row randomN)")
    parser.add_argument("--shuffle-names", action="store_true",
                        help="with --random: write each drawn scan under another one's name")
    args = parser.parse_args()
    rows = [r.strip() for r in args.rows.split(",") if r.strip()]
    if min(args.every, args.random) < 0:
        print("bench_fit: error: --every and --random must be >= 0", file=sys.stderr)
        return 2
    sparse = [f"every{args.every}"] * (args.every > 0) + [f"random{args.random}"] * (
        args.random > 0)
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
        for r in sparse:
            fig = fit_row(args.work, r, log, shuffle_names=args.shuffle_names)
            result["rows"][f"{r}-shuffled" if args.shuffle_names and r.startswith("random")
                           else r] = fig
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
                 "| s/later frame | refitted | rejected | > 40 mm | s total |",
                 "|---|---|---|---|---|---|---|---|---|---|"]
        for name, r in result["rows"].items():
            lines.append(f"| {name} | {r['mpjpe_mm']:.1f} | {r['rotation_deg']:.1f} "
                         f"({r['rotation_twist_deg']:.1f} / {r['rotation_swing_deg']:.1f}) | "
                         f"{r['rest_vertex_mm']:.1f} | {r['seconds_first_frame']:.1f} | "
                         f"{r['seconds_per_frame']:.2f} | {r['refitted']} | {r['rejected']} | "
                         f"{r['beyond_40mm']} | {r['seconds_total']:.0f} |")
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
                                ("fitted_per_method", "fitted, per-method poses (eval)"),
                                ("fitted_refit", "fitted, held-out poses refit"),
                                ("retrained_refit", "refit all, trained again, refit"),
                                ("true_refit", "true fits refit (a control)")):
                if name in d:
                    lines.append(f"  {label}: {d[name]} (ratio {d[f'ratio_{name}']})")
        return "\n".join(lines)

    return report("bench_fit", measure, table, args.json)


if __name__ == "__main__":
    raise SystemExit(main())

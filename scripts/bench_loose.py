"""Loose clothing, simulated: the method and its ablations against the baselines on the
Blender-simulated subjects (``scanimate synth --preset loose|loose-skirt|loose-trousers``).

    python scripts/bench_loose.py --root out/bench_loose --out out/bench_loose/table.json
    python scripts/bench_loose.py --subjects loose --rows ours,global --eval-frames 6 \\
        geometry.iterations=200

Per subject (synthesised once, the cloth solves cached under ``--cloth-cache``): the skinning
stage is trained once with ``--preset`` and shared, then one geometry stage per row, each
scored by ``scanimate eval`` on both held-out splits (D_s2m, Chamfer, D_n against the clean GT
posed meshes). Rows:

* ``ours``: the preset as it is, with its texture stage (fast: body-weight priors,
  ``geometry.prior=body``, and for cloth that hangs between the legs, as in all three loose
  subjects, the leg-mixed weights, the global pose encoding, near-surface distances and the
  recent motion: docs/loose_clothing.md); its eval also gives the ``rigged scan`` and
  ``naked body`` baselines and the colour error against the nearest training-scan point's
  colour;
* ``unbridged``: the preset with its settings for cloth between the legs switched off
  (``UNBRIDGED``: nearest weights, local encoding, pose alone), the fast preset before
  issue 29. It has a skinning stage of its own, shared by the rows marked (u);
* ``global`` (u): ``unbridged`` and ``geometry.pose_encoding=global`` (the paper's ablation);
* ``sdf_no_prior``: ``geometry.prior=none`` (the implicit surface learned whole);
* ``skin_no_prior``: ``skinning.net.forward_prior=none skinning.net.inverse_prior=none``
  (its own skinning stage, then the preset's geometry);
* ``motion`` (u): ``unbridged`` and ``geometry.motion_lags=[0.2,0.4]``
  (docs/method.md#recent-motion);
* ``pelvis``: ``unbridged`` and ``skinning.net.prior_field=pelvis
  geometry.pose_map_sees=descendants`` (its own skinning stage;
  docs/method.md#pelvis-weights);
* ``descendants`` (u): ``unbridged`` and ``geometry.pose_map_sees=descendants``, the pose map
  ``pelvis`` needs (a point weighted to the pelvis sees no joint with "ancestors");
* ``legs``: ``unbridged`` and ``skinning.net.prior_field=legs`` (its own skinning stage;
  docs/method.md#leg-mixed-weights);
* ``bridged``: the leg-mixed weights and the global pose encoding alone (the preset without
  its near-surface distances and recent motion for such cloth);
* ``bridged_near``: ``bridged`` and the near-surface distances (the preset without recent
  motion; docs/method.md#near-surface-distances);
* ``bridged_gap``: ``bridged`` and ``geometry.bridged_gap_share=0.25``
  (docs/method.md#cloth-between-the-legs-sampled-more);
* ``bridged_hip25``: ``bridged`` with ``canonical.bridged_hip_degrees=25`` (its own
  skinning stage): the leg-mixed weights in a canonical pose with spread legs, which closes
  the skinning cycle in the wide stances (``scripts/skinning_cycle.py``);
* ``priors_only``: the skinning stage not trained (``skinning.pretrain.epochs=0
  skinning.joint.epochs=0``): both nets' zero-initialised corrections leave the body-weight
  priors alone, with the preset's other settings; the row the learned skinning must beat.

Rows without their own skinning stage share the preset's (``runs/skinning``), but for (u).

``--collect`` trains nothing: it tabulates the rows whose ``runs/<row>/eval.json`` exist
(e.g. after an interrupted bench, or runs trained by hand the same way).

Overrides (``key=value``) go to every training run. Writes the JSON to ``--out`` and the
markdown table next to it (same name, ``.md``); prints the table. ``--merge A.json B.json``
joins the subjects of earlier runs into one table without training.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_common import report  # noqa: E402

SUBJECTS = ("loose", "loose-skirt", "loose-trousers")
# the fast preset's settings for cloth between the legs switched off: the preset as it was
# before issue 29 (nearest weights, local encoding, no near-surface term, the pose alone)
UNBRIDGED = ["skinning.net.bridged_prior_field=null", "geometry.bridged_pose_encoding=null",
             "geometry.bridged_near_surface=null", "geometry.bridged_motion_lags=null"]
# the leg-mixed weights and the global encoding alone (the earlier opt-in "bridged" settings)
BRIDGED = ["geometry.bridged_near_surface=null", "geometry.bridged_motion_lags=null"]
ROWS = {
    "ours": [],
    "unbridged": UNBRIDGED,
    "global": [*UNBRIDGED, "geometry.pose_encoding=global"],
    "sdf_no_prior": ["geometry.prior=none"],
    "skin_no_prior": ["skinning.net.forward_prior=none", "skinning.net.inverse_prior=none"],
    "motion": [*UNBRIDGED, "geometry.motion_lags=[0.2,0.4]"],
    "pelvis": [*UNBRIDGED, "skinning.net.prior_field=pelvis",
               "geometry.pose_map_sees=descendants"],
    "descendants": [*UNBRIDGED, "geometry.pose_map_sees=descendants"],
    "legs": [*UNBRIDGED, "skinning.net.prior_field=legs"],
    "bridged": BRIDGED,
    "bridged_near": ["geometry.bridged_motion_lags=null"],
    "bridged_gap": [*BRIDGED, "geometry.bridged_gap_share=0.25"],
    "bridged_hip25": [*BRIDGED, "canonical.bridged_hip_degrees=25"],
    "priors_only": ["skinning.pretrain.epochs=0", "skinning.joint.epochs=0"],
}
# rows that train their own skinning stage
OWN_SKINNING = ("skin_no_prior", "pelvis", "legs", "bridged_hip25", "priors_only")
# rows whose skinning stage is the one without the settings for cloth between the legs
# (trained once, as runs/skinning_unbridged); the others share the preset's (runs/skinning)
ON_UNBRIDGED = ("unbridged", "global", "motion", "descendants")
LABELS = {"ours": "ours ({preset})",
          "unbridged": "without the preset's settings for cloth between the legs",
          "global": "global pose encoding",
          "sdf_no_prior": "SDF without body prior", "skin_no_prior":
          "skinning without body-weight priors",
          "motion": "recent motion as input (lags 0.2, 0.4 s)",
          "pelvis": "pelvis weights far from the legs (pose map: descendants)",
          "descendants": "pose map: descendants",
          "legs": "leg-mixed weights off the legs",
          "bridged": "leg-mixed weights, global encoding (cloth between the legs)",
          "bridged_near": "leg-mixed weights, global encoding, near-surface distances",
          "bridged_gap": "leg-mixed, global, a quarter of E_LS's points between the legs",
          "bridged_hip25": "leg-mixed, global, canonical hips at 25 degrees",
          "priors_only": "body-weight priors alone (skinning not trained)",
          "rigged_scan": "rigged scan",
          "naked_body": "naked body"}
METRICS = (("s2m_mm", "D_s2m mm", 2), ("chamfer_mm", "Chamfer mm", 2), ("normal", "D_n", 4))


def _cli(argv: list[str]) -> None:
    from scanimate.cli import main as cli

    code = cli(argv)
    if code != 0:
        from scanimate.errors import InputError

        raise InputError(f"scanimate {' '.join(argv[:2])} ... exited with {code}")


def _copy_skinning(skin: Path, run: Path) -> None:
    if run.exists():
        shutil.rmtree(run)
    shutil.copytree(skin, run, ignore=shutil.ignore_patterns("logs", "geometry*", "texture*"))


def _scores(path: Path, methods: tuple[str, ...]) -> dict:
    splits = json.loads(path.read_text())["splits"]
    return {m: {s: {k: r["methods"][m][k] for k, _, _ in METRICS} | {"frames": len(r["frames"])}
                for s, r in splits.items() if m in r["methods"]} for m in methods}


def bench_subject(args, preset: str, log) -> dict:
    """Synthesise (once), train the rows, score them; JSON-able figures and timings."""
    from scanimate.data.subject_dir import SubjectDir

    subject = args.root / preset / "subject"
    runs = args.root / preset / "runs"
    timings: dict[str, float] = {}
    if args.collect and not SubjectDir(subject).has_meta():
        from scanimate.errors import InputError

        raise InputError("no subject.json (nothing to collect)", subject)
    if not SubjectDir(subject).has_meta():
        t0 = time.perf_counter()
        _cli(["synth", "--out", str(subject), "--preset", preset, "--force",
              "--cloth-cache", str(args.cloth_cache)])
        timings["synth"] = time.perf_counter() - t0
    meta = SubjectDir(subject).read_meta()
    common = ["--preset", args.preset, "--quiet", *args.overrides]
    evals = ["--res", str(args.res), "--split", "both", "--poses", "shared"]  # the true fits
    if args.eval_frames:
        evals += ["--frames", str(args.eval_frames)]

    def train(run: Path, stages: str, extra: list[str], resume: bool) -> None:
        t0 = time.perf_counter()
        _cli(["train", str(subject), "--out", str(run), "--stages", stages,
              "--resume" if resume else "--force", *common, *extra])
        timings[f"train {run.name} {stages}"] = round(time.perf_counter() - t0, 1)

    results: dict[str, dict] = {}
    colour: dict = {}
    skin = runs / "skinning"
    skin_unbridged = runs / "skinning_unbridged"
    if args.collect:
        return _collect(args, preset, subject, meta)
    if any(r not in OWN_SKINNING and r not in ON_UNBRIDGED for r in args.rows):
        log(f"{preset}: skinning")
        train(skin, "skinning", [], False)
    if any(r in ON_UNBRIDGED for r in args.rows):
        log(f"{preset}: skinning without the settings for cloth between the legs")
        train(skin_unbridged, "skinning", UNBRIDGED, False)
    for row in [r for r in args.rows if r != "ours"] + ["ours"]:
        run = runs / row
        log(f"{preset}: {row}")
        if row in OWN_SKINNING:
            train(run, "skinning,geometry", ROWS[row], False)
        else:
            _copy_skinning(skin_unbridged if row in ON_UNBRIDGED else skin, run)
            train(run, "geometry,texture" if row == "ours" else "geometry", ROWS[row], True)
        t0 = time.perf_counter()
        out = run / "eval.json"
        if row == "ours":
            extra = (["--baseline-run", str(runs / "global")] if "global" in args.rows else [])
            _cli(["eval", str(run), "--json", str(out), *evals, *extra])
            methods = ("ours", "rigged_scan", "naked_body")
            results |= _scores(out, methods)
            colour = _colours(out)
        elif row != "global":
            _cli(["eval", str(run), "--json", str(out), "--no-baselines", *evals])
            results[row] = _scores(out, ("ours",))["ours"]
        timings[f"eval {row}"] = round(time.perf_counter() - t0, 1)
    if "global" in args.rows:
        results["global"] = _scores(runs / "ours" / "eval.json", ("global_encoding",)
                                    )["global_encoding"]
    return _summary(subject, meta, results, timings) | ({"colour": colour} if colour else {})


def _colours(eval_json: Path) -> dict:
    """{method: {split: mean |dRGB|}} of an eval JSON's colour figures (empty without)."""
    data = json.loads(eval_json.read_text())
    splits = data.get("splits", data)
    out: dict[str, dict] = {}
    for split in ("interp", "extrap"):
        colour = (splits.get(split) or {}).get("color") or {}
        for method in ("ours", "nearest_scan"):
            if method in colour:
                out.setdefault(method, {})[split] = colour[method]
    return out


def _collect(args, preset: str, subject: Path, meta) -> dict:
    """The figures of the rows already scored under ``ROOT/preset/runs``; those scored against
    the held-out raw scans instead of the GT (``eval_scans.json``, ``scanimate eval --data`` a
    copy of the subject without ``gt/``) go to ``results_scans``."""
    out = _summary(subject, meta, _collected(args, preset, "eval.json"), {})
    scans = _collected(args, preset, "eval_scans.json")
    ours = args.root / preset / "runs" / "ours" / "eval.json"
    colour = _colours(ours) if ours.is_file() else {}
    return (out | ({"results_scans": scans} if scans else {})
            | ({"colour": colour} if colour else {}))


def _collected(args, preset: str, name: str) -> dict:
    runs = args.root / preset / "runs"
    results: dict[str, dict] = {}
    ours = runs / "ours" / name
    if ours.is_file():
        found = _scores(ours, ("ours", "rigged_scan", "naked_body", "global_encoding"))
        if found.pop("global_encoding"):
            results["global"] = _scores(ours, ("global_encoding",))["global_encoding"]
        results |= {k: v for k, v in found.items() if v}
    for row in args.rows:
        path = runs / row / name
        if row != "ours" and path.is_file():
            results[row] = _scores(path, ("ours",))["ours"]
    return results


def _summary(subject: Path, meta, results: dict, timings: dict) -> dict:
    """The bench's record of a subject (``meta``: its :class:`SubjectMeta`; synth's garments
    and cloth solve are among its ``extra`` keys)."""
    cloth = meta.extra.get("cloth") or {}
    return {"subject": str(subject), "garments": meta.extra.get("garments"),
            "frames": {k: len(v) for k, v in (meta.split or {}).items()},
            "cloth_seconds_per_frame": cloth.get("seconds_per_frame"),
            "cloth_vertices": cloth.get("vertices"), "solver": cloth.get("solver"),
            "results": results, "timings_s": timings}


def measure(args):
    def run(log) -> dict:
        subjects = {}
        for preset in args.subjects:
            subjects[preset] = bench_subject(args, preset, log)
            # written as it goes: an interrupted bench keeps the subjects it finished
            partial = {"preset": args.preset, "overrides": args.overrides,
                       "subjects": subjects}
            if args.out is not None:
                from scanimate.utils.io import atomic_write_json

                atomic_write_json(args.out.with_suffix(".partial.json"), partial)
        return {"preset": args.preset, "overrides": args.overrides, "res": args.res,
                "eval_frames": args.eval_frames, "subjects": subjects}
    return run


def table(result: dict) -> str:
    """Markdown: per subject, one row per method, D_s2m / Chamfer / D_n on interp and extrap."""
    lines = []
    for preset, sub in result["subjects"].items():
        spf = sub.get("cloth_seconds_per_frame")
        lines += [f"**{preset}** ({', '.join(sub['garments'] or [])}; frames "
                  + ", ".join(f"{k} {v}" for k, v in sub["frames"].items())
                  + (f"; {sub['cloth_vertices']} cloth vertices, {spf} s a solver frame"
                     if spf else "") + ")", ""]
        for key, title in (("results", "reference: clean GT posed meshes"),
                           ("results_scans", "reference: held-out raw scans")):
            if sub.get(key):
                lines += [f"{title}:", "", *_rows(sub[key], result["preset"]), ""]
        if sub.get("colour"):
            c = sub["colour"]
            parts = [f"{name} " + " / ".join(f"{c[m][sp]:.4f}" for sp in ("interp", "extrap")
                                             if sp in c[m])
                     for m, name in (("ours", "ours"),
                                     ("nearest_scan", "nearest training-scan point")) if m in c]
            lines += ["colour, mean abs RGB interp / extrap: " + ", ".join(parts), ""]
    return "\n".join(lines)


def _rows(results: dict, preset: str) -> list[str]:
    splits = [s for s in ("interp", "extrap") if any(s in r for r in results.values())]
    head = [f"{label} {s}" for s in splits for _, label, _ in METRICS]
    lines = ["| method | " + " | ".join(head) + " |", "|---" + "|---:" * len(head) + "|"]
    order = ["ours", "global", "sdf_no_prior", "skin_no_prior", "rigged_scan", "naked_body"]
    for method in [m for m in order if m in results]:
        res = results[method]
        cells = [f"{res[s][k]:.{d}f}" if s in res else "-" for s in splits for k, _, d in METRICS]
        lines.append(f"| {LABELS[method].format(preset=preset)} | " + " | ".join(cells) + " |")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path("out/bench_loose"))
    parser.add_argument("--subjects", default=",".join(SUBJECTS),
                        help=f"synth presets, comma-separated (default {','.join(SUBJECTS)})")
    parser.add_argument("--rows", default=",".join(ROWS),
                        help=f"rows to train, comma-separated from {', '.join(ROWS)}")
    parser.add_argument("--preset", default="fast", help="training preset")
    parser.add_argument("--res", type=int, default=128, help="eval marching-cubes resolution")
    parser.add_argument("--eval-frames", type=int, default=None, help="eval frames per split")
    parser.add_argument("--cloth-cache", type=Path, default=None,
                        help="cloth solver cache (default: ROOT/cloth_cache)")
    parser.add_argument("--out", type=Path, default=None,
                        help="JSON of the table (default ROOT/table.json; .md next to it)")
    parser.add_argument("--merge", type=Path, nargs="+", default=None, metavar="JSON",
                        help="no training: join these tables' subjects into --out (and .md)")
    parser.add_argument("--collect", action="store_true",
                        help="no training: tabulate the rows whose runs/<row>/eval.json exist")
    parser.add_argument("overrides", nargs="*", help="training overrides, key=value")
    args = parser.parse_args()
    if args.merge:
        tables = [json.loads(p.read_text()) for p in args.merge]
        joined = tables[0] | {"subjects": {k: v for t in tables for k, v in t["subjects"].items()}}
        args.out = args.out or args.root / "table.json"
        return report("bench_loose", lambda log: joined, table, args.out) or _write_md(args.out)
    args.subjects = [s for s in args.subjects.split(",") if s]
    args.rows = [r for r in args.rows.split(",") if r]
    unknown = [r for r in args.rows if r not in ROWS]
    if unknown or "ours" not in args.rows:
        parser.error(f"--rows: unknown {', '.join(unknown)}" if unknown else "--rows needs ours")
    args.cloth_cache = args.cloth_cache or args.root / "cloth_cache"
    args.out = args.out or args.root / "table.json"
    return report("bench_loose", measure(args), table, args.out) or _write_md(args.out)


def _write_md(path: Path) -> int:
    """The markdown table of the JSON at ``path`` next to it (``.md``); returns 0."""
    from scanimate.utils.io import atomic_write_text

    atomic_write_text(path.with_suffix(".md"), table(json.loads(path.read_text())) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

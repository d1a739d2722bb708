"""How the avatar's error grows as the training set shrinks, for the local and the global pose
encoding (the supplementary material's Figure 2 claim, measured).

    python scripts/bench_data_size.py --subject out/bench/subject --out out/bench/data_size
    python scripts/bench_data_size.py --subject DIR [--preset fast|paper] [--sizes 4,8,16,32,all]
        [--encodings local,global] [--seeds N] [--out DIR] [--write-threshold FILE] [key=value ...]

For every size a training subset is drawn evenly over the subject's training sequences
(:func:`scanimate.data.subset.select_training_subset`) and written as a subject folder of its
own that lists only those training frames (the held-out frames whole; files linked). The
skinning stages are trained once per subset (``scanimate train --stages skinning``); that run
is copied once per encoding and its geometry stage trained on top (``--stages geometry
--resume``, ``geometry.pose_encoding=local|global``). Each run is scored by ``scanimate eval``
on the full interp and extrap splits of ``--subject``: D_s2m, Chamfer and D_n (means over
frames), and the per-frame spread (std, min, max over frames). ``--seeds N`` repeats every
size with draws 0..N-1 (another subset of the same size, and the training ``seed``); the table
gives the mean over draws (and their standard deviation).

Writes ``OUT/data_size.json`` (every figure, the subsets' ids, seconds per training) and
``OUT/data_size.png`` (D_s2m against training frames, one line per encoding and split), prints
a markdown table. ``--write-threshold FILE`` also writes the table ``scanimate info`` warns
from (``src/scanimate/data/assets/data_size.json``): the smallest size from which the local
encoding's extrap D_s2m stays within ``--ratio`` times its full-set value. The overrides go to
every training run. Hours for the default subject on 2 CPU cores; see docs/data_size.md.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

from bench_common import report
from scanimate.cli import main as cli
from scanimate.data.subject_dir import SubjectDir
from scanimate.data.subset import (
    ids_by_sequence,
    select_training_subset,
    smallest_sufficient_size,
    write_subset_subject,
)
from scanimate.errors import ConfigError, InputError, ScanimateError
from scanimate.utils.io import atomic_write_json

ENCODINGS = ("local", "global")
SPLITS = ("interp", "extrap")
METRICS = ("s2m_mm", "chamfer_mm", "normal")
LABELS = {"s2m_mm": "D_s2m (mm)", "chamfer_mm": "Chamfer (mm)", "normal": "D_n"}


class StepFailed(ScanimateError):
    """A ``scanimate`` command the bench ran failed (it printed its own error line)."""


def parse_sizes(text: str) -> list[int | str]:
    """``"4,8,all"`` -> ``[4, 8, "all"]`` (ConfigError for anything else)."""
    sizes: list[int | str] = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        if item == "all":
            sizes.append("all")
        elif item.isdigit() and int(item) >= 1:
            sizes.append(int(item))
        else:
            raise ConfigError(f"--sizes: {item!r} is not a whole number >= 1 or 'all'")
    if not sizes:
        raise ConfigError("--sizes is empty")
    return sizes


def parse_encodings(text: str) -> list[str]:
    """``"local,global"`` -> ``["local", "global"]`` (ConfigError for an unknown one)."""
    names = [s.strip() for s in text.split(",") if s.strip()]
    unknown = [n for n in names if n not in ENCODINGS]
    if unknown or not names:
        raise ConfigError(f"--encodings: choose from {', '.join(ENCODINGS)}")
    return list(dict.fromkeys(names))


def plan_sizes(sizes: list[int | str], num_train: int) -> list[int | str]:
    """The sizes to train, smallest first: "all" for every size that keeps every frame
    (each kept once)."""
    out = {("all" if s == "all" or s >= num_train else s) for s in sizes}
    return sorted(out, key=lambda s: num_train if s == "all" else s)


def scanimate(argv: list[str], log_path: Path) -> None:
    """``scanimate ARGV`` in this process, its stdout to ``log_path`` (StepFailed if it
    fails; its error line is on stderr)."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a", encoding="utf-8") as log, contextlib.redirect_stdout(log):
        rc = cli(argv)
    if rc != 0:
        raise StepFailed(f"scanimate {argv[0]} failed (exit {rc}; log {log_path})")


def spread(values: list[float]) -> dict[str, float]:
    """Mean, std, min and max of per-frame values."""
    a = np.asarray(values, dtype=np.float64)
    return {"mean": float(a.mean()), "std": float(a.std()), "min": float(a.min()),
            "max": float(a.max())}


def split_scores(eval_json: dict) -> dict[str, dict]:
    """``scanimate eval --json``'s figures of "ours" -> per split {frames, per_frame (metric ->
    id -> value), and per metric its spread over frames}."""
    out = {}
    for split, res in eval_json["splits"].items():
        frames = res["methods"]["ours"]["per_frame"]
        per_frame = {m: {fid: float(v[m]) for fid, v in frames.items()} for m in METRICS}
        out[split] = {"frames": len(frames), "per_frame": per_frame,
                      **{m: spread(list(per_frame[m].values())) for m in METRICS}}
    return out


def train_and_score(args, subset_dir: Path, run_root: Path, seed: int, log) -> list[dict]:
    """Skinning once on the subset, geometry once per encoding on a copy, eval of each."""
    common = ["--preset", args.preset, "--quiet", *args.overrides, f"seed={seed}"]
    skin = run_root / "skinning"
    t0 = time.perf_counter()
    scanimate(["train", str(subset_dir), "--out", str(skin), "--stages", "skinning",
               "--force", *common], run_root / "skinning.log")
    skin_s = time.perf_counter() - t0
    log(f"  skinning {skin_s:.0f} s")
    rows = []
    for encoding in args.encodings:
        run = run_root / encoding
        if run.exists():
            shutil.rmtree(run)
        shutil.copytree(skin, run, ignore=shutil.ignore_patterns("logs", "geometry*",
                                                                 "texture*"))
        t0 = time.perf_counter()
        scanimate(["train", str(subset_dir), "--out", str(run), "--stages", "geometry",
                   "--resume", *common, f"geometry.pose_encoding={encoding}"],
                  run_root / f"{encoding}.log")
        geo_s = time.perf_counter() - t0
        scores = run / "eval.json"
        eval_args = ["eval", str(run), "--data", str(args.subject), "--json", str(scores),
                     "--res", str(args.res), "--points", str(args.points), "--no-baselines",
                     "--poses", "shared"]
        if args.eval_frames:
            eval_args += ["--frames", str(args.eval_frames)]
        t0 = time.perf_counter()
        scanimate(eval_args, run_root / f"{encoding}.log")
        eval_s = time.perf_counter() - t0
        splits = split_scores(json.loads(scores.read_text()))
        log(f"  {encoding}: geometry {geo_s:.0f} s, eval {eval_s:.0f} s; " + ", ".join(
            f"{s} D_s2m {r['s2m_mm']['mean']:.2f} mm" for s, r in splits.items()))
        rows.append({"encoding": encoding, "run": str(run), "splits": splits,
                     "seconds": {"skinning_shared": skin_s, "geometry": geo_s,
                                 "training": skin_s + geo_s, "eval": eval_s}})
    return rows


def summarise(runs: list[dict]) -> list[dict]:
    """One row per (size, encoding, split): per metric the mean over draws of the per-run
    means (``mean``), their standard deviation over draws (``draw_std``) and the per-frame
    spread pooled over draws (``frame_std``, ``min``, ``max``); mean training seconds."""
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        for split, s in r["splits"].items():
            groups.setdefault((r["size"], r["frames"], r["encoding"], split), []).append(
                {"scores": s, "seconds": r["seconds"]["training"]})
    rows = []
    for (size, frames, encoding, split), items in groups.items():
        row = {"size": size, "frames": frames, "encoding": encoding, "split": split,
               "draws": len(items), "eval_frames": items[0]["scores"]["frames"],
               "training_s": float(np.mean([i["seconds"] for i in items]))}
        for m in METRICS:
            means = [i["scores"][m]["mean"] for i in items]
            pooled = [v for i in items for v in i["scores"]["per_frame"][m].values()]
            row[m] = {"mean": float(np.mean(means)), "draw_std": float(np.std(means)),
                      "frame_std": float(np.std(pooled)), "min": float(np.min(pooled)),
                      "max": float(np.max(pooled))}
        rows.append(row)
    order = {e: i for i, e in enumerate(ENCODINGS)}
    rows.sort(key=lambda r: (r["frames"], order[r["encoding"]], SPLITS.index(r["split"])))
    return rows


def threshold(summary: list[dict], ratio: float, encoding: str = "local",
              split: str = "extrap", metric: str = "s2m_mm") -> dict | None:
    """The smallest training-set size from which ``encoding``'s ``split`` ``metric`` stays
    within ``ratio`` times its value on the full set (None without a full-set row)."""
    rows = [r for r in summary if r["encoding"] == encoding and r["split"] == split]
    full = [r for r in rows if r["size"] == "all"]
    if not full:
        return None
    errors = {r["frames"]: r[metric]["mean"] for r in rows}
    return {"min_training_frames": smallest_sufficient_size(errors, full[0][metric]["mean"],
                                                            ratio),
            "ratio": ratio, "metric": metric, "split": split, "encoding": encoding,
            "full_training_frames": full[0]["frames"], "full_error": full[0][metric]["mean"],
            "errors_by_frames": {str(k): v for k, v in sorted(errors.items())}}


def _cell(figures: dict, metric: str, draws: int) -> str:
    fmt = "{:.4f}" if metric == "normal" else "{:.2f}"
    text = fmt.format(figures["mean"])
    return text + (" ± " + fmt.format(figures["draw_std"]) if draws > 1 else "")


def format_table(result: dict) -> str:
    """The markdown table of ``result["summary"]``."""
    lines = [f"data size: {result['subject']} ({result['train_frames']} training frames in "
             f"{len(result['sequences'])} sequences), preset {result['preset']}, "
             f"{result['seeds']} draw(s), overrides {' '.join(result['overrides']) or 'none'}",
             "",
             "| size | frames | encoding | split | D_s2m (mm) | Chamfer (mm) | D_n | "
             "D_s2m per frame std / min / max | train (s) |",
             "|---|---:|---|---|---:|---:|---:|---:|---:|"]
    for r in result["summary"]:
        s = r["s2m_mm"]
        lines.append(
            f"| {r['size']} | {r['frames']} | {r['encoding']} | {r['split']} | "
            f"{_cell(s, 's2m_mm', r['draws'])} | {_cell(r['chamfer_mm'], 'chamfer_mm', r['draws'])}"
            f" | {_cell(r['normal'], 'normal', r['draws'])} | "
            f"{s['frame_std']:.2f} / {s['min']:.2f} / {s['max']:.2f} | {r['training_s']:.0f} |")
    t = result["threshold"]
    if t is not None:
        found = t["min_training_frames"]
        lines.append("")
        lines.append(f"{t['encoding']} {t['split']} D_s2m within {t['ratio']}x of the full set "
                     f"({t['full_error']:.2f} mm): "
                     + (f"from {found} frames on" if found is not None else "at no size"))
    lines.append(f"total {result['seconds_total']:.0f} s; plot {result['plot']}")
    return "\n".join(lines)


def plot(summary: list[dict], path: Path, metric: str = "s2m_mm") -> None:
    """A PNG of ``metric`` against training frames (log2 axis), one line per encoding and
    split (extrap solid, interp dashed), drawn with Pillow."""
    from PIL import Image, ImageDraw, ImageFont

    width, height, left, right, top, bottom = 820, 520, 80, 200, 50, 70
    image = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default()
    colours = {"local": (31, 119, 180), "global": (214, 39, 40)}
    frames = sorted({r["frames"] for r in summary})
    values = [r[metric]["mean"] for r in summary]
    x0, x1 = np.log2(frames[0]), np.log2(frames[-1])
    if x1 - x0 < 1e-9:
        x0, x1 = x0 - 1, x1 + 1
    pad = 0.06 * (x1 - x0)  # keep the end markers off the frame
    x0, x1 = x0 - pad, x1 + pad
    y1 = max(values) * 1.1 if values and max(values) > 0 else 1.0

    def xy(f: float, v: float) -> tuple[float, float]:
        x = left + (np.log2(f) - x0) / (x1 - x0) * (width - left - right)
        return float(x), float(height - bottom - v / y1 * (height - top - bottom))

    for k in range(6):  # y ticks
        v = y1 * k / 5
        _, y = xy(frames[0], v)
        draw.line([left - 4, y, left, y], fill=(0, 0, 0))
        draw.line([left, y, width - right, y], fill=(230, 230, 230))
        draw.text((left - 8, y), f"{v:.2f}", fill=(0, 0, 0), font=font, anchor="rm")
    draw.rectangle([left, top, width - right, height - bottom], outline=(0, 0, 0))
    for f in frames:  # x ticks at the measured sizes
        x, _ = xy(f, 0)
        draw.line([x, height - bottom, x, height - bottom + 4], fill=(0, 0, 0))
        draw.text((x, height - bottom + 8), str(f), fill=(0, 0, 0), font=font, anchor="mt")
    draw.text(((left + width - right) / 2, height - 25), "training frames (log scale)",
              fill=(0, 0, 0), font=font, anchor="mm")
    draw.text((left, top - 30), f"{LABELS[metric]} against training-set size", fill=(0, 0, 0),
              font=font)
    legend_y = top + 10
    for encoding in ENCODINGS:
        for split in ("extrap", "interp"):
            pts = sorted((r["frames"], r[metric]["mean"]) for r in summary
                         if r["encoding"] == encoding and r["split"] == split)
            if not pts:
                continue
            colour, dashed = colours[encoding], split == "interp"
            line = [xy(f, v) for f, v in pts]
            for a, b in zip(line, line[1:], strict=False):
                _segment(draw, a, b, colour, dashed)
            for x, y in line:
                draw.ellipse([x - 4, y - 4, x + 4, y + 4], fill=colour)
            lx = width - right + 15
            _segment(draw, (lx, legend_y), (lx + 30, legend_y), colour, dashed)
            draw.text((lx + 38, legend_y), f"{encoding} {split}", fill=(0, 0, 0), font=font,
                      anchor="lm")
            legend_y += 20
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path)


def _segment(draw, a: tuple[float, float], b: tuple[float, float], colour, dashed: bool):
    """A line a -> b (pixels), 3 px solid or 2 px dashed (8 on, 6 off)."""
    if not dashed:
        draw.line([a, b], fill=colour, width=3)
        return
    length = float(np.hypot(b[0] - a[0], b[1] - a[1]))
    step = 14.0
    for s in np.arange(0.0, length, step):
        e = min(s + 8.0, length)
        p = (a[0] + (b[0] - a[0]) * s / length, a[1] + (b[1] - a[1]) * s / length)
        q = (a[0] + (b[0] - a[0]) * e / length, a[1] + (b[1] - a[1]) * e / length)
        draw.line([p, q], fill=colour, width=2)


def measure(args, log) -> dict:
    """Every subset, training and evaluation; the result JSON (plot written)."""
    for item in args.overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not key=value")
        if item.split("=", 1)[0].strip() in ("seed", "geometry.pose_encoding"):
            raise ConfigError(f"leave {item.split('=', 1)[0]} out of the overrides: the bench "
                              "sets it (--seeds, --encodings)")
    subject = SubjectDir.open(args.subject)
    splits = subject.splits()
    if not splits["train"]:
        raise InputError("the subject has no training frames", subject.meta_path)
    if not (splits["interp"] or splits["extrap"]):
        raise InputError("the subject has no interp or extrap frames to score on",
                         subject.meta_path)
    by_seq = ids_by_sequence(splits["train"])
    sizes = plan_sizes(args.sizes, len(splits["train"]))
    started = time.perf_counter()
    subsets, runs = [], []
    for size in sizes:
        for seed in range(args.seeds):
            ids = select_training_subset(by_seq, size, seed=seed)
            name = f"size_{size}_draw_{seed}"
            subset_dir = args.out / "subsets" / name
            write_subset_subject(args.subject, subset_dir, ids, force=True)
            per_seq = {s: n for s, n in ((s, sum(i in set(ids) for i in v))
                                         for s, v in by_seq.items()) if n}
            subsets.append({"size": size, "draw": seed, "frames": len(ids), "ids": ids,
                            "per_sequence": per_seq, "subject_dir": str(subset_dir)})
            log(f"size {size} draw {seed}: {len(ids)} frames ({per_seq})")
            for row in train_and_score(args, subset_dir, args.out / "runs" / name, seed, log):
                runs.append({"size": size, "draw": seed, "frames": len(ids), **row})
    summary = summarise(runs)
    plot_path = args.out / "data_size.png"
    plot(summary, plot_path)
    result = {"subject": str(args.subject), "preset": args.preset, "overrides": args.overrides,
              "sizes_requested": args.sizes, "sizes": sizes, "encodings": args.encodings,
              "seeds": args.seeds, "train_frames": len(splits["train"]),
              "sequences": {s: len(v) for s, v in by_seq.items()},
              "eval": {"res": args.res, "points": args.points,
                       "frames_per_split": args.eval_frames,
                       "splits": {s: len(splits[s]) for s in SPLITS}},
              "subsets": subsets, "runs": runs, "summary": summary,
              "threshold": threshold(summary, args.ratio) if "local" in args.encodings
              else None,
              "plot": str(plot_path), "seconds_total": time.perf_counter() - started}
    if args.write_threshold is not None:
        write_threshold(result, args.write_threshold, log)
    return result


def write_threshold(result: dict, path: Path, log) -> None:
    """The table ``scanimate info`` warns from (:mod:`scanimate.data.subset`)."""
    t = result["threshold"]
    if t is None or t["min_training_frames"] is None:
        raise ConfigError("--write-threshold needs the local encoding and the size 'all' in "
                          "the run, and a size within the ratio")
    atomic_write_json(path, {
        "about": "Written by scripts/bench_data_size.py --write-threshold: the smallest "
                 "training-set size from which the encoding's error on the split stays within "
                 "ratio times its error on the full training set; scanimate info warns below "
                 "it. Null: not measured yet (no warning).",
        **{k: t[k] for k in ("min_training_frames", "ratio", "metric", "split", "encoding")},
        "measured": {"subject": Path(result["subject"]).name, "preset": result["preset"],
                     "overrides": result["overrides"], "draws": result["seeds"],
                     "full_training_frames": t["full_training_frames"],
                     "full_error": t["full_error"], "errors_by_frames": t["errors_by_frames"],
                     "date": date.today().isoformat()}})
    log(f"wrote {path}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subject", type=Path, required=True, help="subject directory")
    parser.add_argument("--preset", default="fast", help="training preset: fast or paper")
    parser.add_argument("--sizes", default="4,8,16,32,all",
                        help="training-set sizes, comma-separated ('all': the full set)")
    parser.add_argument("--encodings", default="local,global", help="local, global or both")
    parser.add_argument("--seeds", type=int, default=1,
                        help="draws per size: subsets and training seeds 0..N-1")
    parser.add_argument("--out", type=Path, default=Path("out/bench/data_size"),
                        help="folder for the subsets, runs, data_size.json and data_size.png")
    parser.add_argument("--res", type=int, default=128, help="eval marching-cubes resolution")
    parser.add_argument("--points", type=int, default=20000, help="eval points per mesh")
    parser.add_argument("--eval-frames", type=int, default=None,
                        help="at most N eval frames per split (default: all)")
    parser.add_argument("--ratio", type=float, default=1.5,
                        help="the threshold's error ratio to the full set")
    parser.add_argument("--write-threshold", type=Path, default=None,
                        help="also write the threshold table scanimate info warns from")
    parser.add_argument("overrides", nargs="*", help="train overrides, key=value")
    args = parser.parse_args(argv)

    def run(log) -> dict:
        args.sizes = parse_sizes(args.sizes)
        args.encodings = parse_encodings(args.encodings)
        if args.seeds < 1:
            raise ConfigError("--seeds must be >= 1")
        return measure(args, log)

    return report("bench_data_size", run, format_table, args.out / "data_size.json")


if __name__ == "__main__":
    sys.exit(main())

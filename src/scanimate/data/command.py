"""``scanimate info DIR``: check a subject directory and print a summary table."""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from scanimate.data.dataset import DataWarning, SubjectDataset
from scanimate.data.subset import few_frames_warning
from scanimate.data.units import UNITS, detect_units, detect_up_axis

DETECT_SCANS = 3
"""How many scans (first, middle, last) ``info`` checks for units and up axis."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``scanimate info``."""
    parser.add_argument("dir", metavar="DIR", help="subject directory")
    parser.add_argument(
        "--split", default=None, help="summarise only this split (train, interp, extrap)"
    )
    parser.add_argument(
        "--allow-pickle",
        action="store_true",
        help="read .pkl body fits (a pickle can run code: only for files you trust)",
    )


def summarise(dataset: SubjectDataset) -> list[tuple[str, str]]:
    """(label, value) rows describing ``dataset``; every frame must be loadable."""
    stats = dataset.stats()
    verts = np.array([s.n_vertices for s in stats])
    faces = np.array([s.n_faces for s in stats])
    holes = np.array([s.n_holes for s in stats])
    converted = [s.units for s in stats if s.units != "m"]
    per_split = ", ".join(f"{name} {len(ids)}" for name, ids in dataset.splits.items())
    frames = f"{per_split} ({len(dataset.all_ids)} in total)"
    if dataset.split is not None:
        frames += f"; summarising {dataset.split!r}: {len(dataset)}"
    n_gt = sum(dataset.gt_path(i) is not None for i in dataset.ids)
    canonical = dataset.gt_canonical()
    if canonical is None:
        canon = "no"
    else:
        canon = "yes, with weights" if canonical[1] is not None else "yes, no weights"
    units = "m"
    if converted:
        found = _counted(converted) if len(set(converted)) > 1 else converted[0]
        units = f"{found} -> m ({len(converted)} of {len(stats)} scans converted)"
    return [
        ("subject", dataset.info.name),
        ("directory", str(dataset.root)),
        ("body model", dataset.info.body_model),
        ("frames", frames),
        ("vertices/scan", f"mean {verts.mean():.0f}, min {verts.min()}, max {verts.max()}"),
        ("faces/scan", f"mean {faces.mean():.0f}, min {faces.min()}, max {faces.max()}"),
        ("holes/scan", f"mean {holes.mean():.1f}, min {holes.min()}, max {holes.max()}"),
        ("units", units),
        *detected_geometry(dataset),
        ("minimal body", "yes" if dataset.minimal_body() is not None else "no"),
        ("GT posed meshes", f"{n_gt} of {len(dataset)}" if n_gt else "no"),
        ("GT canonical", canon),
    ]


def _counted(values: list[str]) -> str:
    """"z" when all agree, else "z 2, y 1" (most common first)."""
    names = sorted(set(values), key=lambda v: (-values.count(v), v))
    return names[0] if len(names) == 1 else ", ".join(f"{v} {values.count(v)}" for v in names)


def detected_geometry(dataset: SubjectDataset) -> list[tuple[str, str]]:
    """Rows "detected units" and "up axis" from up to :data:`DETECT_SCANS` scans, as stored
    in their files (:mod:`scanimate.data.units`); says when the loader reads them otherwise."""
    ids = dataset.ids
    picks = sorted({0, len(ids) // 2, len(ids) - 1})[:DETECT_SCANS]
    units, ups, loader = [], [], []
    for i in picks:
        with warnings.catch_warnings():  # validate() has reported this scan's warnings
            warnings.simplefilter("ignore")
            frame = dataset[i]
        raw = frame.scan.vertices / UNITS[frame.units]  # back to the file's unit
        up = detect_up_axis(raw, frame.scan.faces)
        ups.append(up)
        units.append(detect_units(raw, up=up)[0])
        loader.append(frame.units)
    checked = f"{len(picks)} of {len(ids)} scans checked"
    detected = f"{_counted(units)} ({checked})"
    if units != loader:
        detected += f"; the loader reads them as {_counted(loader)}"
    up_row = f"{_counted(ups)} ({checked})"
    if set(ups) != {"y"}:
        up_row += "; the pipeline expects y up"
    return [("detected units", detected), ("up axis", up_row)]


def run(args: argparse.Namespace) -> int:
    """Validate the subject directory, print the summary, return 0 (InputError otherwise)."""
    dataset = SubjectDataset(args.dir, split=args.split, allow_pickle=args.allow_pickle)
    for message in dataset.validate():
        warnings.warn(message, DataWarning, stacklevel=2)
    few = few_frames_warning(len(dataset.splits["train"]))  # the data-size bench's table
    if few is not None:
        warnings.warn(f"{args.dir}: {few}", DataWarning, stacklevel=2)
    rows = summarise(dataset)
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(f"{label:<{width}}  {value}")
    return 0

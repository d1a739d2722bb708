"""Smaller training sets of one subject: which frames a training set of a given size keeps
(:func:`select_training_subset`, spread evenly over the training sequences), the subject folder
that trains on only those (:func:`write_subset_subject`), and the training-set size below which
``scanimate info`` warns (:func:`few_frames_warning`, read from the table
``scripts/bench_data_size.py`` measures, :data:`DATA_SIZE_TABLE`).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from scanimate.data.subject_dir import SubjectDir, parse_frame_id
from scanimate.errors import InputError

DATA_SIZE_TABLE = Path(__file__).parent / "assets" / "data_size.json"
"""What the data-size bench measured: ``min_training_frames`` (null until measured), the
``ratio``, ``metric``, ``split`` and ``encoding`` it was measured for, and ``measured`` (the
subject, preset and per-size errors it came from)."""


def ids_by_sequence(ids: Sequence[str]) -> dict[str, list[str]]:
    """Frame ids grouped by sequence (:func:`~scanimate.data.subject_dir.parse_frame_id`),
    sequences in order of first appearance, each keeping the order of ``ids``."""
    out: dict[str, list[str]] = {}
    for fid in ids:
        out.setdefault(parse_frame_id(fid)[0], []).append(fid)
    return out


def _allocate(lengths: list[int], size: int) -> list[int]:
    """Frames per sequence for ``size`` frames in all (``len(lengths) <= size < sum``):
    proportional to the lengths (largest remainders, ties to the earlier sequence), at least
    one each."""
    total = sum(lengths)
    quotas = [size * n / total for n in lengths]
    counts = [int(np.floor(q)) for q in quotas]
    by_remainder = sorted(range(len(lengths)), key=lambda i: (-(quotas[i] - counts[i]), i))
    for i in by_remainder[: size - sum(counts)]:
        counts[i] += 1
    for i in range(len(counts)):
        while counts[i] == 0:  # a short sequence: one frame from the best-served one
            donor = max((j for j in range(len(counts)) if counts[j] > 1),
                        key=lambda j: (counts[j] / lengths[j], -j))
            counts[donor] -= 1
            counts[i] += 1
    return counts


def _even_picks(n: int, k: int, phase: float) -> list[int]:
    """``k`` of ``range(n)``, one in each of ``k`` equal strata, at fraction ``phase`` in
    [0, 1) of its stratum (0.5: the strata's centres)."""
    return [int(np.floor((j + phase) * n / k)) for j in range(k)]


def select_training_subset(ids_by_sequence: Mapping[str, Sequence[str]],
                           size: int | str | None, seed: int = 0) -> list[str]:
    """The frames a training set of ``size`` frames keeps, spread evenly over the sequences.

    Each sequence gets a share proportional to its length (at least one frame when ``size``
    is at least the number of sequences; with fewer frames than sequences, ``size``
    sequences spread over their order get one each), taken from equal strata of the
    sequence. Seed 0 takes the strata's centres; another seed moves every pick by the same
    pseudo-random fraction of a stratum (and picks other sequences when there are fewer
    frames than sequences): a second draw of the same size. Deterministic.

    Args:
        ids_by_sequence: sequence -> its training frame ids in order (:func:`ids_by_sequence`).
        size: frames to keep; None, "all" or at least the frame count keeps every frame.
        seed: which draw (0: the centred one).

    Returns:
        The kept ids, in the order of ``ids_by_sequence`` (sequence, then frame).

    Raises:
        ValueError: ``size`` below 1 or not a whole number or "all".
    """
    seqs = [(name, list(ids)) for name, ids in ids_by_sequence.items() if len(ids)]
    every = [fid for _, ids in seqs for fid in ids]
    if size is None or size == "all":
        return every
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise ValueError(f"size must be a whole number >= 1 or 'all', got {size!r}")
    if size >= len(every):
        return every
    rng = np.random.default_rng(seed)
    phase = 0.5 if seed == 0 else float(rng.random())
    lengths = [len(ids) for _, ids in seqs]
    if size < len(seqs):
        if seed == 0:
            chosen = set(np.round(np.linspace(0, len(seqs) - 1, size)).astype(int).tolist())
        else:
            chosen = set(rng.choice(len(seqs), size, replace=False).tolist())
        counts = [int(i in chosen) for i in range(len(seqs))]
    else:
        counts = _allocate(lengths, int(size))
    return [ids[p] for (_, ids), k in zip(seqs, counts, strict=True)
            for p in _even_picks(len(ids), k, phase)]


def _link(target: Path, link: Path) -> None:
    """``link`` -> ``target`` (absolute symlink; a copy where links are not allowed)."""
    target = target.resolve()
    try:
        os.symlink(target, link, target_is_directory=target.is_dir())
    except OSError:
        if target.is_dir():
            shutil.copytree(target, link)
        else:
            shutil.copy2(target, link)


def write_subset_subject(source: str | Path, out: str | Path, train_ids: Sequence[str],
                         force: bool = False) -> SubjectDir:
    """A subject folder at ``out`` that trains on ``train_ids`` only: its ``subject.json``
    is the source's with the train split cut to ``train_ids`` (and ``subset`` recording
    the source and the count), every other split whole. Its frames (the kept training frames
    and every held-out one), minimal body and ground truth are symlinks to the source's
    (copies where the file system has no links). Written whole or not at all
    (:meth:`SubjectDir.create`).

    Raises:
        InputError: an id not in the source's train split; ``out`` not empty without
            ``force``.
    """
    src = SubjectDir.open(source)
    splits = src.splits()
    known = set(splits["train"])
    missing = [fid for fid in train_ids if fid not in known]
    if missing:
        raise InputError(f"not in the train split: {', '.join(missing[:3])}", src.meta_path)
    keep = set(train_ids)
    new_split = {name: ([i for i in ids if i in keep] if name == "train" else list(ids))
                 for name, ids in splits.items()}
    listed = {fid for ids in new_split.values() for fid in ids}
    files = src.frame_files()
    with SubjectDir.create(out, force=force) as new:
        frames = new.root / "frames"
        frames.mkdir()
        for fid in files:
            if fid in listed:
                for path in (files[fid].scan, files[fid].fit):
                    _link(path, frames / path.name)
        body = src.find_minimal_body()
        if body is not None:
            _link(body, new.root / body.name)
        if src.gt_dir.is_dir():
            _link(src.gt_dir, new.gt_dir)
        subset = {"of": str(src.root.resolve()), "train_frames": len(new_split["train"]),
                  "source_train_frames": len(splits["train"])}
        new.write_meta(replace(src.meta, split=new_split,
                               extra={**src.meta.extra, "subset": subset}))
    return SubjectDir(out)


def smallest_sufficient_size(errors: Mapping[int, float], full_error: float,
                             ratio: float) -> int | None:
    """The smallest training-set size from which on every measured size's error is within
    ``ratio`` times ``full_error`` (the full set's), None when no size is."""
    sizes = sorted(errors)
    ok = [errors[s] <= ratio * full_error for s in sizes]
    for i, size in enumerate(sizes):
        if all(ok[i:]):
            return size
    return None


def read_data_size_table(path: str | Path | None = None) -> dict | None:
    """The data-size table (``path``, default :data:`DATA_SIZE_TABLE`) when it holds a
    measurement (``min_training_frames`` a whole number), else None (also for a missing
    file)."""
    path = Path(DATA_SIZE_TABLE if path is None else path)
    if not path.is_file():
        return None
    try:
        table = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable data-size table ({exc})", path) from exc
    if not isinstance(table, dict):
        raise InputError("the data-size table must hold a JSON object", path)
    frames = table.get("min_training_frames")
    if frames is None:
        return None
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise InputError(f"'min_training_frames' must be a whole number >= 1, got {frames!r}",
                         path)
    return table


def few_frames_warning(num_train: int, path: str | Path | None = None) -> str | None:
    """The line ``scanimate info`` warns with for a subject of ``num_train`` training frames,
    below the size the data-size bench measured (``path``: its table, default
    :data:`DATA_SIZE_TABLE`); None at or above it, or while the table holds no measurement."""
    table = read_data_size_table(path)
    if table is None or num_train >= table["min_training_frames"]:
        return None
    need = table["min_training_frames"]
    what = f"{table.get('split', 'extrap')} {table.get('metric', 's2m_mm')}"
    return (f"{num_train} training frame(s): the data-size bench measured the "
            f"{table.get('encoding', 'local')} encoding's {what} within "
            f"{table.get('ratio', 1.5)}x of the full training set's from {need} frames on; "
            f"expect larger errors on new poses (docs/data_size.md)")

"""A copy of a subject whose frames are separate scans under sequence names: every frame of
every sequence renamed ``pose_NNNN`` in a random order, at one frame rate (30 by default),
the splits, the fits and the ground truth kept with their frames. It is what a scan booth's
numbered poses look like to the pipeline, for measuring what the recent motion
(docs/method.md#recent-motion) does with a history that is not one.

    python scripts/unordered_subject.py SUBJECT OUT [--seed 7] [--fps 30]

The frames and the ground-truth meshes are linked, not copied; ``renamed.json`` maps the old
ids to the new.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from scanimate.data.subject_dir import SubjectDir


def renaming(ids: list[str], seed: int) -> dict[str, str]:
    """old id -> ``pose_NNNN``, the new numbers in a random order of ``ids``."""
    order = np.random.default_rng(seed).permutation(len(ids))
    return {ids[k]: f"pose_{n:04d}" for n, k in enumerate(order)}


def _link_renamed(src_dir: Path, dst_dir: Path, new: dict[str, str]) -> None:
    """Link every file ``<id>.<rest>`` of ``src_dir`` as ``<new id>.<rest>`` (others as is)."""
    dst_dir.mkdir(parents=True, exist_ok=True)
    for path in sorted(src_dir.iterdir()):
        stem, dot, rest = path.name.partition(".")
        name = f"{new.get(stem, stem)}{dot}{rest}"
        os.symlink(path.resolve(), dst_dir / name)


def unordered_copy(subject: Path, out: Path, seed: int = 7, fps: float = 30.0) -> dict[str, str]:
    """Write the copy (module docstring) and return the renaming."""
    src, dst = SubjectDir(subject), SubjectDir(out)
    meta = json.loads(src.meta_path.read_text())
    ids = sorted(src.frame_ids())
    new = renaming(ids, seed)
    dst.root.mkdir(parents=True)
    _link_renamed(src.frames_dir, dst.frames_dir, new)
    if src.gt_dir.is_dir():
        _link_renamed(src.gt_dir, dst.gt_dir, new)
        if src.gt_poses_path.is_file():  # its ids renamed: written, not linked
            with np.load(src.gt_poses_path) as data:
                arrays = {k: data[k] for k in data.files}
            arrays["ids"] = np.array([new.get(str(i), str(i)) for i in arrays["ids"]])
            dst.gt_poses_path.unlink()
            np.savez(dst.gt_poses_path, **arrays)
    for path in sorted(src.root.iterdir()):
        if path.is_file() and path not in (src.meta_path, src.fit_report_path):
            os.symlink(path.resolve(), dst.root / path.name)
    if meta.get("split"):
        meta["split"] = {k: [new[i] for i in v] for k, v in meta["split"].items()}
    meta.pop("motions", None)
    meta["fps"] = float(fps)
    meta["name"] = dst.root.name
    dst.meta_path.write_text(json.dumps(meta, indent=1))
    (dst.root / "renamed.json").write_text(json.dumps(new, indent=1))
    return new


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("subject", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--fps", type=float, default=30.0)
    args = parser.parse_args()
    new = unordered_copy(args.subject, args.out, args.seed, args.fps)
    print(f"{len(new)} frames renamed pose_0000 ... at {args.fps:g} fps -> {args.out}")


if __name__ == "__main__":
    main()

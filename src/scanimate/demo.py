"""``scanimate demo``: the README's main job on the built-in default subject.

Today it runs the stages that exist: synthesise the default subject (scans + ground truth),
write its preview contact sheet and print the dataset summary. Training, animation, rendering
and the report are later stages; the command says so instead of pretending.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import time
from pathlib import Path

from scanimate.errors import InputError

log = logging.getLogger(__name__)

NOT_YET = ("skinning training", "canonicalisation", "geometry", "texture", "animation",
           "rendering", "evaluation report")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    parser.add_argument("--preset", default="default", choices=("tiny", "default"),
                        help="size of the synthetic subject")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--force", action="store_true",
                        help="replace an existing subject in the output folder")


def run(args: argparse.Namespace) -> int:
    from scanimate.data.command import summarise
    from scanimate.data.dataset import SubjectDataset
    from scanimate.synth.subject import synthesize_subject

    out = Path(args.out)
    subject_dir = out / "subject"
    if subject_dir.exists() and any(subject_dir.iterdir()):
        if not args.force:
            raise InputError("already holds a subject; pass --force to make it again",
                             subject_dir)
        shutil.rmtree(subject_dir)
    t0 = time.perf_counter()
    synthesize_subject(subject_dir, preset=args.preset, seed=args.seed, preview=True)
    elapsed = time.perf_counter() - t0
    rows = summarise(SubjectDataset(subject_dir))
    width = max(len(label) for label, _ in rows)
    print("\n".join(f"{label:<{width}}  {value}" for label, value in rows))
    print(f"synthesised the {args.preset} subject in {elapsed:.1f} s -> {subject_dir}")
    print(f"preview: {subject_dir / 'preview.png'}")
    print("not built yet (later stages of the pipeline): " + ", ".join(NOT_YET))
    return 0

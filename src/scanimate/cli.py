"""The ``scanimate`` command line: one subcommand per pipeline step.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``; this file only wires them together and turns
:class:`scanimate.errors.ScanimateError` into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import sys
import warnings

from scanimate import __version__
from scanimate.errors import ScanimateError

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "synth": ("scanimate.synth.command", "synthesise a scanned subject with ground truth"),
    "fit": ("scanimate.fit.command", "fit the body to a folder of raw scans (a subject)"),
    "info": ("scanimate.data.command", "summarise a subject directory"),
    "train": ("scanimate.train.command", "train the avatar's stages on a subject"),
    "eval-skinning": ("scanimate.eval.skinning_command",
                      "skinning figures against ground truth"),
    "animate": ("scanimate.animate.command", "pose a trained avatar with a motion"),
    "refit": ("scanimate.refit.command",
              "refine the subject's body poses with a trained avatar (a subject)"),
    "eval": ("scanimate.eval.command", "surface metrics on a split, with baselines"),
    "render": ("scanimate.render.command", "headless pictures and videos of meshes"),
    "export": ("scanimate.export.command", "the rigged avatar as a skinned GLB"),
    "view": ("scanimate.view.command", "the avatar in a web browser (three.js viewer)"),
    "demo": ("scanimate.demo", "run the main job on the built-in default subject"),
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only`` set, just that subcommand's module is imported (a light
    start-up for ``scanimate info`` and friends)."""
    parser = argparse.ArgumentParser(
        prog="scanimate",
        description="Animatable clothed avatars from raw 3D scans (SCANimate).",
    )
    parser.add_argument("--version", action="version", version=f"scanimate {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or name == only:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def _format_warning(message, category, filename, lineno, line=None) -> str:
    return f"scanimate: warning: {message}\n"


@contextlib.contextmanager
def flushed_denormals():
    """Treat denormal floats as zero on the CPU while a command runs, then restore the calling
    thread's mode. Set before torch starts its worker threads (each keeps the mode it started
    with). Trained nets can push values into the denormal range, where CPU arithmetic is many
    times slower: the fast texture stage ran 7.9x slower per iteration without this
    (``scripts/bench_denormals.py``); results are unchanged to the printed digits."""
    import torch

    tiny = float.fromhex("0x0.0000000000001p-1022")  # the smallest denormal double
    was_flushed = tiny * 1.0 == 0.0
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(was_flushed)


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _format_warning
    argv = list(sys.argv[1:] if argv is None else argv)
    chosen = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(chosen if chosen in COMMANDS else None)
    args, extra = parser.parse_known_args(argv)
    # key=value overrides may come after options; argparse leaves those as extras
    if extra and hasattr(args, "overrides") and all("=" in e and not e.startswith("-")
                                                    for e in extra):
        args.overrides = list(args.overrides or []) + extra
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(message)s",
    )
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        with flushed_denormals():
            return int(args._run(args) or 0)
    except ScanimateError as exc:
        print(f"scanimate: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:  # disk full, permission denied, ...: one line, no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"scanimate: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("scanimate: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

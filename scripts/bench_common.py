"""What the benchmark scripts share: run the measurement, print its table, write its JSON."""

from __future__ import annotations

import resource
import sys
from collections.abc import Callable
from pathlib import Path


def report(name: str, measure: Callable[[Callable[[str], None]], dict],
           table: Callable[[dict], str], json_path: Path | None) -> int:
    """Call ``measure(log)`` (``log`` prints a progress line on stderr), print ``table`` of its
    result and write the result to ``json_path`` (atomically; skipped when None). Bad input is
    one line, ``<name>: error: ...``, and the error's exit code, as the ``scanimate`` command
    gives it."""
    import torch

    from scanimate.errors import ScanimateError
    from scanimate.utils.io import atomic_write_json

    torch.set_flush_denormal(True)  # as the scanimate command runs
    try:
        result = measure(lambda m: print(m, file=sys.stderr, flush=True))
    except ScanimateError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    print(table(result), flush=True)
    if json_path is not None:
        atomic_write_json(json_path, result)
        print(f"wrote {json_path}")
    return 0


def peak_rss_mb() -> float:
    """Maximum resident set size of this process so far (MiB; Linux reports KiB)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0

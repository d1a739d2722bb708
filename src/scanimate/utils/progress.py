"""The project's progress bars: tqdm on a terminal, a few lines in a log.

On a terminal a bar redraws in place as tqdm does. Written to a file or a pipe (a log, CI),
every redraw is kept as text, so there the bar is drawn at most once every
:data:`LOG_INTERVAL_S` seconds, whatever asks for it (its updates, ``set_postfix``, an explicit
``refresh``), plus its first and its last state (the last with the final postfix, e.g. the
losses) when it is closed.
"""

from __future__ import annotations

import sys
import time
from typing import IO

from tqdm import tqdm

LOG_INTERVAL_S = 30.0
"""Seconds between two drawings of a bar whose stream is not a terminal."""


def is_terminal(stream: IO | None) -> bool:
    """Whether ``stream`` is an interactive terminal (False for files, pipes, closed streams)."""
    try:
        return bool(stream is not None and stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class ProgressBar(tqdm):
    """A tqdm bar that, on a stream that is not a terminal, draws at most every
    ``log_interval`` seconds (and when closed). Takes tqdm's arguments; ``file`` defaults to
    stderr."""

    def __init__(self, *args, log_interval: float = LOG_INTERVAL_S, **kwargs):
        stream = kwargs.get("file")
        self._throttled = not is_terminal(sys.stderr if stream is None else stream)
        self._log_interval = float(log_interval)
        self._drawn_at = -float("inf")
        if self._throttled:
            kwargs["mininterval"] = max(kwargs.get("mininterval", 0.1), self._log_interval)
            kwargs["maxinterval"] = max(kwargs.get("maxinterval", 10.0), self._log_interval)
        super().__init__(*args, **kwargs)

    def refresh(self, nolock: bool = False, lock_args=None):
        """tqdm's refresh, skipped on a non-terminal stream within ``log_interval`` seconds of
        the last drawing."""
        if self._throttled:
            now = getattr(self, "_time", time.time)()
            if now - self._drawn_at < self._log_interval:
                return False
            self._drawn_at = now
        return super().refresh(nolock=nolock, lock_args=lock_args)


def progress_bar(*args, **kwargs) -> ProgressBar:
    """A :class:`ProgressBar` (tqdm's arguments: ``total``, ``desc``, ``unit``, ``disable``,
    ``file``, ...)."""
    return ProgressBar(*args, **kwargs)

"""Errors that reach the user as one line and exit code 2 (never a traceback)."""

from __future__ import annotations

from pathlib import Path


class ScanimateError(Exception):
    """A problem the user can fix: bad input, a bad option, a missing file.

    The message is a single line; when ``path`` is given it is named first.
    """

    exit_code = 2

    def __init__(self, message: str, path: str | Path | None = None):
        self.path = None if path is None else str(path)
        self.message = " ".join(str(message).split())
        super().__init__(f"{self.path}: {self.message}" if self.path else self.message)


class InputError(ScanimateError):
    """Unreadable, malformed or inconsistent input data."""


class ConfigError(ScanimateError):
    """An unknown or invalid configuration key or command-line option."""

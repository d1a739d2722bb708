"""Atomic file writing: a file is either fully written or not touched at all.

Every helper writes to a hidden temporary file in the destination's folder, flushes it to
disk and then renames it over the destination with :func:`os.replace` (atomic on POSIX and
Windows when both names are on the same file system). If anything fails before the rename,
the temporary file is removed and the destination keeps its old content (or stays absent).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from scanimate.errors import InputError

# Read the process umask once (os.umask can only be read by setting it) so that atomically
# written files get the same permissions as files made by a plain open().
_UMASK = os.umask(0o022)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_write(
    path: str | Path,
    mode: str = "wb",
    encoding: str | None = None,
    newline: str | None = None,
    make_parents: bool = True,
) -> Iterator[IO[Any]]:
    """Open a temporary file that replaces ``path`` when the ``with`` block ends cleanly.

    Args:
        path: the destination file.
        mode: "wb" (binary) or "w" (text).
        encoding: text encoding for mode "w" (default utf-8).
        newline: passed to :func:`open` in text mode.
        make_parents: create missing parent folders first.

    Yields:
        The open temporary file. If the block raises, the temporary file is deleted, the
        exception propagates and ``path`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    if mode == "w" and encoding is None:
        encoding = "utf-8"
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, mode, encoding=encoding, newline=newline) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        try:
            os.chmod(tmp, 0o666 & ~_UMASK)
        except OSError:  # pragma: no cover - e.g. file systems without permissions
            pass
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as handle:
        handle.write(data)


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (no newline translation)."""
    with atomic_write(path, "w", encoding=encoding, newline="") as handle:
        handle.write(text)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def atomic_write_json(
    path: str | Path, obj: Any, indent: int | None = 2, sort_keys: bool = False
) -> None:
    """Write ``obj`` as JSON (with a trailing newline) to ``path`` atomically.

    NumPy arrays and scalars are written as lists and numbers, paths as strings.
    """
    text = json.dumps(obj, indent=indent, sort_keys=sort_keys, default=_json_default)
    atomic_write_text(path, text + "\n")


def atomic_save_npz(
    path: str | Path,
    arrays: Mapping[str, Any] | None = None,
    /,
    *,
    compressed: bool = True,
    level: int | None = None,
    **named: Any,
) -> None:
    """Save arrays to an ``.npz`` archive at ``path`` atomically.

    Unlike :func:`numpy.savez`, no ``.npz`` suffix is appended to ``path``.

    Args:
        path: the destination file.
        arrays: name -> array; merged with the keyword arrays ``named``.
        compressed: use :func:`numpy.savez_compressed` (default) instead of
            :func:`numpy.savez`.
        level: a compressed archive's zlib level, 1 (fastest) to 9 (smallest); None is
            numpy's own. The archive reads the same with :func:`numpy.load` either way.
    """
    data = dict(arrays or {})
    data.update(named)
    if compressed and level is not None:
        if not 1 <= level <= 9:
            raise ValueError(f"zlib level must be 1 to 9, got {level}")
        with atomic_write(path, "wb") as handle, zipfile.ZipFile(
                handle, "w", zipfile.ZIP_DEFLATED, allowZip64=True, compresslevel=level) as zf:
            for name, value in data.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
        return
    save = np.savez_compressed if compressed else np.savez
    with atomic_write(path, "wb") as handle:
        save(handle, **data)


def check_output_dir(out: str | Path, force: bool) -> None:
    """Refuse an output folder that would be replaced unasked: a path that is a file, or a
    non-empty folder without ``force`` (raises InputError naming it)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a directory", out)
    if out.is_dir() and any(out.iterdir()) and not force:
        raise InputError("output folder is not empty; pass --force to replace it", out)


def replace_directory(complete: str | Path, out: str | Path) -> None:
    """Move the finished folder ``complete`` (a sibling of ``out``) to ``out``; an existing
    ``out`` is moved aside first and deleted only once the new one is in place."""
    complete, out = Path(complete), Path(out)
    if not out.exists():
        os.replace(complete, out)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
    os.replace(out, old / out.name)
    os.replace(complete, out)
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_directory(out: str | Path) -> Iterator[Path]:
    """A new empty folder beside ``out`` to write a whole output folder into: when the block
    ends, it takes ``out``'s place (:func:`replace_directory`); on any error it is deleted and
    ``out`` is left as it was. Missing parents of ``out`` are created."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        yield tmp
        replace_directory(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise

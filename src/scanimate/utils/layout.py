"""Folder layouts written as tables: :class:`LayoutPath`, a read-only path attribute.

A class that knows a folder's layout (:class:`scanimate.data.subject_dir.SubjectDir`,
:class:`scanimate.models.trained_run.TrainedRun`) names its fixed files one a line::

    class Run:
        config_path = LayoutPath("config.yaml")                  # self.root / "config.yaml"
        gt_dir = LayoutPath("gt")
        gt_weights_path = LayoutPath("weights.npy", "gt_dir")    # self.gt_dir / "weights.npy"
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, overload


class LayoutPath:
    """``getattr(obj, base) / name`` as a read-only attribute of ``obj``.

    Args:
        name: the file or folder name (may hold "/").
        base: the attribute holding the folder it is in (``root``, or another
            :class:`LayoutPath`).
        doc: the attribute's docstring (default: where it is).
    """

    def __init__(self, name: str, base: str = "root", doc: str | None = None) -> None:
        self.name, self.base = name, base
        self.attr = name
        self.__doc__ = doc or f"``{base} / {name!r}``."

    def __set_name__(self, owner: type, attr: str) -> None:
        self.attr = attr

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> LayoutPath: ...

    @overload
    def __get__(self, obj: object, owner: type | None = None) -> Path: ...

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        return Path(getattr(obj, self.base)) / self.name

    def __set__(self, obj: Any, value: Any) -> None:
        raise AttributeError(f"{self.attr} is part of the folder's layout (read-only)")

"""scanimate.data: subject folders (:class:`SubjectDir`, their ``subject.json``
:class:`SubjectMeta`), their frames in metres, meshes, motions, units.

``SubjectDir`` and ``SubjectMeta`` are imported on first use, so that importing a light module
of the package (``scanimate.data.units``) does not load the mesh readers.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from scanimate.data.subject_dir import SubjectDir, SubjectMeta

__all__ = ["SubjectDir", "SubjectMeta"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from scanimate.data import subject_dir

        return getattr(subject_dir, name)
    raise AttributeError(f"module 'scanimate.data' has no attribute {name!r}")

"""Synthetic scanned subjects with exact ground truth (``scanimate synth``).

Modules: :mod:`~scanimate.synth.garments` (garment regions, ease, colours on the rest body),
:mod:`~scanimate.synth.skirt` (the skirt tube), :mod:`~scanimate.synth.clothed` (the clothed
surface and its skinning weights), :mod:`~scanimate.synth.deform` (pose-dependent folds and
sag), :mod:`~scanimate.synth.motions` (procedural motions, motion files),
:mod:`~scanimate.synth.scanner` (re-meshing, holes, noise), :mod:`~scanimate.synth.frames`
(per-frame work, worker processes), :mod:`~scanimate.synth.layout` (files on disk, the
preview contact sheet), :mod:`~scanimate.synth.subject` (presets, :func:`synthesize_subject`),
:mod:`~scanimate.synth.command` (CLI). Mesh operations live in :mod:`scanimate.mesh`, the
numpy kinematics in :mod:`scanimate.body.lbs_numpy`, the renderer in
:mod:`scanimate.render.raster`.

``from scanimate.synth import synthesize_subject`` imports the heavy parts on first use.
"""

from __future__ import annotations

__all__ = ["PRESETS", "make_config", "synthesize_subject"]


def __getattr__(name: str):
    if name in __all__:
        from scanimate.synth import subject

        return getattr(subject, name)
    raise AttributeError(f"module 'scanimate.synth' has no attribute {name!r}")

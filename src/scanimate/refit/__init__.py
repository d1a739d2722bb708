"""Refitting body poses with a trained avatar.

``scanimate fit`` poses the naked body inside the clothes of each scan; the trained avatar wears
those clothes, so it can be matched to a scan far more closely. ``scanimate refit RUN --out
SUBJECT`` optimises each chosen frame's pose and translation so that the avatar's skinned
canonical surface (:mod:`scanimate.animate.refine`) meets the scan
(:mod:`~scanimate.refit.refine` over :mod:`scanimate.fit.surface_refine`: the data terms of
:mod:`scanimate.fit.energy` with the fit's priors), and writes a copy of the subject with the
refined fits (:mod:`~scanimate.refit.output`). The body's shape is kept.
"""

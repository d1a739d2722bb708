"""Physically simulated garments for ``scanimate synth`` (Blender's cloth solver).

Modules: :mod:`~scanimate.synth.cloth.templates` (rest-pose garment meshes, pins, colours),
:mod:`~scanimate.synth.cloth.schedule` (the simulated time line of one motion: ramp from the
rest pose, settling, the motion at sub-frame rate), :mod:`~scanimate.synth.cloth.simulate`
(input files, the solver process, the cache), :mod:`~scanimate.synth.cloth.dressing` (a
subject's garment through all its motions, the GT mesh it adds) and
:mod:`~scanimate.synth.cloth.blender_process`, the only module that imports ``bpy``.

Blender is GPL: that module is never imported by the package; it runs as a process of its own
(``python blender_process.py IN.npz OUT.npz``, with a Python that has the optional ``bpy``
wheel, ``pip install scanimate[sim]``) and talks to the package through ``.npz`` files only.
"""

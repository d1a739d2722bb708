"""The trained models of a run (skinning, geometry, texture), the scans they work on, and
:class:`~scanimate.models.trained_run.TrainedRun`, which builds, saves and loads them."""

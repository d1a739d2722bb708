"""Body fitting: one shape and a per-frame pose and translation for raw clothed scans.

``scanimate fit SCANS --out SUBJECT`` reads a folder of scans (:mod:`~scanimate.fit.scans`),
fits the body with the project's own kinematics (:mod:`~scanimate.fit.energy` for the terms,
:mod:`~scanimate.fit.prior` for the priors, :mod:`~scanimate.fit.solver` for the schedule) and
writes the subject layout that ``scanimate train`` reads, with a report
(:mod:`~scanimate.fit.report`). No learned weights are used.
"""

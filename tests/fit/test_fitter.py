"""scanimate.fit.fitter.mean_shape: which frames fit the shape alone, how many, and the mean."""

from pathlib import Path

import torch

from scanimate.fit.fitter import mean_shape
from scanimate.fit.scans import ScanFile
from scanimate.fit.solver import FitState


class _Solver:
    """Records the frames it is asked to initialise; each gets betas = its call number."""

    def __init__(self):
        self.calls = []

    def initialise(self, target, betas=None, fit_shape=True):
        assert betas is None and fit_shape  # each with a shape of its own
        self.calls.append(target)
        k = float(len(self.calls))
        return FitState(torch.zeros(1, 72), torch.zeros(1, 3), torch.full((1, 10), k)), {}


def _order(names):
    return [ScanFile(Path(f"{n}.ply"), n, n.rsplit("_", 1)[0], int(n.rsplit("_", 1)[1]))
            for n in names]


def test_the_first_frame_of_each_of_the_first_sequences():
    order = _order(["arms_0000", "arms_0001", "kick_0000", "kick_0001", "walk_0000",
                    "walk_0001"])
    solver = _Solver()
    betas, ids = mean_shape(solver, order, {f.id: f.id for f in order}, 2)
    assert ids == ["arms_0000", "kick_0000"] and solver.calls == ids
    assert torch.allclose(betas, torch.full((1, 10), 1.5))  # the mean of calls 1 and 2
    assert mean_shape(_Solver(), order, {f.id: f.id for f in order}, 9)[1] == [
        "arms_0000", "kick_0000", "walk_0000"]
    assert mean_shape(_Solver(), order, {f.id: f.id for f in order}, 0)[1] == ["arms_0000"]

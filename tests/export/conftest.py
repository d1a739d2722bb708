"""Fixtures the export tests share."""

import numpy as np
import pytest

from scanimate.body import load_body_model


@pytest.fixture(scope="module")
def body():
    """The small anny24 body, its rest joints (J, 3) float64 and random vertex colours."""
    model = load_body_model("anny24-small")
    rest_joints = model.shape()[1][0].numpy().astype(np.float64)
    colors = np.random.default_rng(0).random((model.num_vertices, 3))
    return model, rest_joints, colors

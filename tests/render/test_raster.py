"""The numpy renderer."""

import numpy as np

from scanimate.render import raster


def test_a_facing_triangle_is_drawn_and_its_back_is_dark():
    v = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2]])  # counter-clockwise seen from +z, the camera at yaw 0
    white = np.ones((3, 3))
    front = raster.render(v, f, white, size=(32, 32))
    back = raster.render(v, f[:, ::-1], white, size=(32, 32))
    assert front.shape == (32, 32, 3) and front.dtype == np.uint8
    assert tuple(front[0, 0]) == raster.BACKGROUND
    assert front[16, 16].min() > 100 and back[16, 16].max() < 60

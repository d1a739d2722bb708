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


def test_a_body_in_front_of_the_scan_is_drawn_red_and_the_scan_grey_beside_it():
    scan = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    body = np.array([[-0.3, -0.6, 0.5], [0.3, -0.6, 0.5], [0.0, 0.0, 0.5]])  # nearer the camera
    f = np.array([[0, 1, 2]])
    box = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    image = raster.render_body_over_scan(scan, f, body, f, size=(64, 64), bounds=box)
    drawn = np.any(image != raster.BACKGROUND, axis=-1)
    red = drawn & (image[..., 0].astype(int) - image[..., 1].astype(int) > 60)
    grey = drawn & (np.abs(image[..., 0].astype(int) - image[..., 1].astype(int)) < 10)
    assert red.sum() > 20 and grey.sum() > red.sum()  # the scan is larger than the body
    assert (red | grey).sum() == drawn.sum()  # nothing else is drawn

"""The one colour ramp function against a loop over the values, for each ramp."""

import numpy as np
import pytest

from scanimate.render.colormap import BLUE_YELLOW_RED, HEAT, VIRIDIS, colormap


def _naive(values, vmax, vmin, stops):
    out = []
    for x in values:
        if np.isnan(x):
            out.append([0.5, 0.5, 0.5])
            continue
        t = min(max((x - vmin) / (vmax - vmin), 0.0), 1.0) * (len(stops) - 1)
        k = min(int(t), len(stops) - 2)
        out.append([stops[k][c] + (t - k) * (stops[k + 1][c] - stops[k][c]) for c in range(3)])
    return np.array(out)


@pytest.mark.parametrize("stops", [VIRIDIS, HEAT, BLUE_YELLOW_RED])
def test_matches_loop(stops):
    values = np.concatenate([np.linspace(-0.5, 2.5, 61), [np.nan, 0.0, 2.0]])
    got = colormap(values, 2.0, 0.0, stops=stops)
    assert got.shape == (64, 3) and got.dtype == np.float64
    np.testing.assert_allclose(got, _naive(values, 2.0, 0.0, stops), atol=1e-15)
    assert np.array_equal(got[-2], stops[0]) and np.array_equal(got[-1], stops[-1])
    assert got[-3].tolist() == [0.5, 0.5, 0.5]  # NaN


def test_heat_and_blue_yellow_red_reproduce_the_eval_pictures():
    # the evaluation's error pictures: 5 stops by np.interp, and a 3-stop blue-yellow-red
    d_mm = np.linspace(0.0, 30.0, 301)
    t = np.clip(d_mm / 20.0, 0.0, 1.0)
    heat = np.stack([np.interp(t, np.linspace(0, 1, 5), HEAT[:, c]) for c in range(3)], 1)
    np.testing.assert_allclose(colormap(d_mm, 20.0, stops=HEAT), heat, atol=1e-15)
    blue, yellow, red = BLUE_YELLOW_RED
    tt = t[:, None]
    two = np.where(tt < 0.5, blue + (yellow - blue) * 2 * tt, yellow + (red - yellow) *
                   (2 * tt - 1))
    np.testing.assert_allclose(colormap(d_mm, 20.0, stops=BLUE_YELLOW_RED), two, atol=1e-15)

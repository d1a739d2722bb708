"""The one sRGB curve (IEC 61966-2-1) and the colour arrays of :mod:`scanimate.data.meshio`."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from scanimate.data.meshio import colour
from scanimate.export import gltf


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.integers(1, 50), elements=st.floats(0.0, 1.0)))
def test_srgb_round_trip(values):
    # exact but for the standard's own rounding of its break points (0.04045 is 12.92 times
    # 0.0031308 to 4 digits): values between the two breaks move by under 1e-7
    np.testing.assert_allclose(colour.srgb_to_linear(colour.linear_to_srgb(values)), values,
                               atol=1e-7)
    np.testing.assert_allclose(colour.linear_to_srgb(colour.srgb_to_linear(values)), values,
                               atol=1e-7)


def test_srgb_curve_is_the_standard_one():
    # the two pieces meet at the standard's break points, and the ends stay fixed
    for linear in (0.0031308, 0.0031308 * (1 + 1e-9)):  # just below and above the break
        assert colour.linear_to_srgb(linear) == pytest.approx(0.04045, rel=1e-4)
    for encoded in (0.04045, 0.04045 * (1 + 1e-9)):
        assert colour.srgb_to_linear(encoded) == pytest.approx(0.0031308, rel=1e-4)
    np.testing.assert_allclose(colour.linear_to_srgb(np.array([0.0, 1.0])), [0.0, 1.0],
                               atol=1e-12)
    ramp = np.linspace(0.0, 1.0, 257)
    encoded = colour.linear_to_srgb(ramp)
    assert np.all(np.diff(encoded) > 0) and np.all(encoded >= ramp - 1e-12)  # monotone, brightens
    # out-of-range values are clipped, shapes kept
    np.testing.assert_allclose(colour.linear_to_srgb(np.array([[-1.0, 2.0]])), [[0.0, 1.0]],
                               atol=1e-12)


def test_export_uses_the_data_layer_curve():
    assert gltf.linear_to_srgb is colour.linear_to_srgb
    assert gltf.srgb_to_linear is colour.srgb_to_linear


def test_colour_arrays_between_uint8_and_float():
    rgb = np.array([[0, 128, 255], [10, 20, 30]], np.uint8)
    as_float = colour.colors_to_float(rgb)
    assert as_float.dtype == np.float32 and as_float.shape == (2, 3)
    assert np.array_equal(colour.colors_to_uint8(as_float), rgb)
    rgba16 = np.array([[0, 32768, 65535, 7]], np.uint16)  # 16-bit, alpha dropped
    np.testing.assert_allclose(colour.colors_to_float(rgba16), [[0, 32768 / 65535, 1]])
    on_255 = colour.colors_to_float(np.array([[255.0, 51.0, 0.0]]))  # floats on 0..255
    np.testing.assert_allclose(on_255, [[1.0, 0.2, 0.0]], atol=1e-7)
    with pytest.raises(ValueError, match="colors must be"):
        colour.colors_to_float(np.zeros((3, 2)))

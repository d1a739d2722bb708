"""scanimate.data.units: the one unit policy for meshes (to_metres) and the BVH detectors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from scanimate.body.skeleton import JOINT_INDEX
from scanimate.data.meshio import Mesh
from scanimate.data.retarget import detect_bvh_up_axis
from scanimate.data.units import (
    BVH_UNITS,
    MM_DIAGONAL,
    NOMINAL_HIP_HEIGHT,
    UNIT_TOLERANCE,
    UNITS,
    detect_bvh_units,
    detect_units,
    to_metres,
)

SIZE_M = (0.5, 1.7, 0.3)  # a standing person's bounding box (x, y up, z), metres


def box(size) -> Mesh:
    """An axis-aligned box from the origin to ``size`` (3,), as 12 triangles."""
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=3))) * np.asarray(size)
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return Mesh(corners, faces)


@pytest.mark.parametrize("unit", ["m", "cm", "mm"])
def test_auto_detects_and_scales(unit):
    raw = box(np.array(SIZE_M) / UNITS[unit])
    before = raw.vertices.copy()
    mesh, found = to_metres(raw, "auto")
    assert found == unit
    np.testing.assert_allclose(np.ptp(mesh.vertices, axis=0), SIZE_M, rtol=1e-12)
    np.testing.assert_array_equal(raw.vertices, before)  # the input is not scaled in place
    assert to_metres(raw, "auto", up="y")[1] == unit
    assert to_metres(raw, unit)[1] == unit  # declared as it is: taken as declared


@pytest.mark.parametrize("unit", ["cm", "mm"])
def test_declared_centimetres_and_millimetres_are_trusted(unit):
    mesh, found = to_metres(box(SIZE_M), unit)  # metre-sized, but declared otherwise
    assert found == unit
    np.testing.assert_allclose(np.ptp(mesh.vertices, axis=0), np.array(SIZE_M) * UNITS[unit])


def test_declared_metres_are_trusted_below_the_diagonal():
    raw = box(SIZE_M)
    mesh, found = to_metres(raw, "m")
    assert found == "m" and mesh is raw  # nothing to scale
    side = 0.99 * MM_DIAGONAL / np.sqrt(3.0)  # implausible as a person, but under the rule
    mesh, found = to_metres(box((side, side, side)), "m")
    assert found == "m" and np.isclose(np.ptp(mesh.vertices[:, 1]), side)
    assert to_metres(box(np.array(SIZE_M) * 10.0), "m")[1] == "m"  # 17 m tall: still trusted


@pytest.mark.parametrize("unit", ["cm", "mm"])
def test_declared_metres_over_the_diagonal_are_detected(unit):
    raw = box(np.array(SIZE_M) / UNITS[unit])
    assert raw.diagonal() > MM_DIAGONAL
    mesh, found = to_metres(raw, "m")
    assert found == unit
    np.testing.assert_allclose(np.ptp(mesh.vertices, axis=0), SIZE_M, rtol=1e-12)


def test_diagonal_rule_reads_millimetres_where_detection_says_metres():
    side = 1.01 * MM_DIAGONAL / np.sqrt(3.0)  # just over the rule; nearest a height in metres
    raw = box((side, side, side))
    assert detect_units(raw.vertices)[0] == "m" and raw.diagonal() > MM_DIAGONAL
    mesh, found = to_metres(raw, "m")
    assert found == "mm"
    assert np.isclose(np.ptp(mesh.vertices[:, 0]), side * UNITS["mm"])


def test_auto_measures_along_up_and_falls_back_when_flat():
    raw = box((170.0, 0.0, 30.0))  # centimetres, flat along y
    with pytest.raises(ValueError):
        detect_units(raw.vertices, up="y")
    assert to_metres(raw, "auto", up="y")[1] == "cm"  # by the largest extent instead
    with pytest.raises(ValueError, match="unit must be one of m, cm, mm or 'auto'"):
        to_metres(box(SIZE_M), "inch")


@pytest.mark.parametrize("name", list(BVH_UNITS))
def test_bvh_units_from_the_hip_height(name):
    hip_height = NOMINAL_HIP_HEIGHT / BVH_UNITS[name]  # file units
    points = np.array([[0.0, -0.05 * hip_height, 0.0], [0.0, 0.0, 0.0],
                       [0.1, 1.8 * hip_height, 0.0]])
    hip = np.array([0.0, 0.95 * hip_height, 0.0])
    found, height = detect_bvh_units(points, hip)
    assert found == name and np.isclose(height, hip_height)


def test_bvh_units_unknown():
    factors = np.array(list(BVH_UNITS.values()))
    # the hip height (file units) whose guess is furthest, in ratio, from every named unit
    between = np.sqrt(factors.max() * np.sort(factors)[-2])  # between m and cgspeed
    hip = NOMINAL_HIP_HEIGHT / between
    assert np.min(np.abs(np.log(between / factors))) > np.log(UNIT_TOLERANCE)
    points = np.array([[0.0, 0.0, 0.0], [0.0, 2 * hip, 0.0]])
    assert detect_bvh_units(points, np.array([0.0, hip, 0.0])) == ("unknown", hip)
    assert detect_bvh_units(points, np.zeros(3))[0] == "unknown"  # hip on the floor


@pytest.mark.parametrize("axis,sign", [(0, 1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)])
def test_bvh_up_axis_from_feet_to_head(axis, sign):
    up = np.zeros(3)
    up[axis] = sign
    side = np.roll(np.array([1.0, 0.0, 0.0]), axis + 1)  # some axis across the body
    names = ["pelvis", "left_ankle", "right_ankle", "head"]
    rest = np.array([0.9 * up, 0.05 * up + 0.1 * side, 0.05 * up - 0.1 * side, 1.7 * up])
    rest = rest + 0.2 * side  # no point at the origin: only directions count
    idx = {JOINT_INDEX[n]: i for i, n in enumerate(names)}
    axes, name = detect_bvh_up_axis(rest, idx)
    assert name == ("" if sign > 0 else "-") + "xyz"[axis]
    np.testing.assert_allclose(axes @ up, [0.0, 1.0, 0.0], atol=1e-12)
    assert np.isclose(np.linalg.det(axes), 1.0)


def test_bvh_up_axis_assumed_without_feet_or_head():
    axes, name = detect_bvh_up_axis(np.array([[0.0, 0.0, 3.0]]), {JOINT_INDEX["pelvis"]: 0})
    assert name == "y (assumed)" and np.array_equal(axes, np.eye(3))

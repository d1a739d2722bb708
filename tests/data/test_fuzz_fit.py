"""Fuzz the pose (body fit) reader: random bytes and mutated valid files either load or raise
InputError, nothing else."""

import io

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scanimate.data.dataset import read_fit
from scanimate.errors import InputError


def _valid_npz() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, pose=np.zeros(72), transl=np.zeros(3), betas=np.zeros(10))
    return buf.getvalue()


VALID = _valid_npz()


def _try(tmp_path, data: bytes, name: str = "fit.npz") -> None:
    path = tmp_path / name
    path.write_bytes(data)
    try:
        fit = read_fit(path)
    except InputError:
        return
    assert fit is not None


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=400))
def test_random_bytes(tmp_path, data):
    _try(tmp_path, data)


@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, len(VALID) - 1), st.integers(0, 255), st.integers(1, len(VALID)))
def test_mutated_npz(tmp_path, position, value, cut):
    data = bytearray(VALID[:cut])
    if position < len(data):
        data[position] = value
    _try(tmp_path, bytes(data))


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=80),
       st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5))
def test_arbitrary_arrays(tmp_path, pose, transl):
    buf = io.BytesIO()
    np.savez(buf, pose=np.array(pose), transl=np.array(transl))
    _try(tmp_path, buf.getvalue())

"""Fuzz the pose (body fit) reader: random bytes, mutated valid files and arbitrary arrays either
load as a usable fit (pose (72,), transl (3,), betas (K,), all finite float64) or raise a
one-line InputError naming the file (docs/bad_inputs.md, rows 6-8), nothing else."""

import io
import math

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
FINITE = st.floats(-10.0, 10.0)
"""Angles (radians) and offsets (metres) of a plausible fit."""
ANY = st.floats(allow_nan=True, allow_infinity=True)
"""Any float, NaN and inf included."""


def _arrays(length: int, longest: int):
    """Lists of ``length`` finite floats, of ``length`` any floats, or of any length."""
    return st.one_of(st.lists(FINITE, min_size=length, max_size=length),
                     st.lists(ANY, min_size=length, max_size=length),
                     st.lists(ANY, max_size=longest))


def _try(tmp_path, data: bytes, name: str = "fit.npz") -> tuple | InputError:
    """What the reader makes of ``data``: a checked fit (pose, transl, betas), or the
    InputError it raised, checked to be one line naming the file."""
    path = tmp_path / name
    path.write_bytes(data)
    try:
        fit = read_fit(path)
    except InputError as exc:
        text = str(exc)
        assert text.startswith(f"{path}: ") and "\n" not in text and exc.message, text
        return exc
    pose, transl, betas = fit
    assert pose.shape == (72,) and transl.shape == (3,) and betas.ndim == 1
    for array in fit:
        assert array.dtype == np.float64 and np.isfinite(array).all()
    return fit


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
@given(_arrays(72, 80), _arrays(3, 5))
def test_arbitrary_arrays(tmp_path, pose, transl):
    """Arrays of the right lengths with only finite values load, unchanged; any NaN or inf is
    refused with the array named; a wrong length is refused."""
    buf = io.BytesIO()
    np.savez(buf, pose=np.array(pose, dtype=np.float64), transl=np.array(transl,
                                                                         dtype=np.float64))
    got = _try(tmp_path, buf.getvalue())
    finite = {"pose": all(map(math.isfinite, pose)), "transl": all(map(math.isfinite, transl))}
    if len(pose) == 72 and len(transl) == 3 and all(finite.values()):
        assert not isinstance(got, InputError), got
        np.testing.assert_array_equal(got[0], pose)
        np.testing.assert_array_equal(got[1], transl)
        assert got[2].shape == (0,)
        return
    assert isinstance(got, InputError)
    if not finite["pose"]:  # checked before any shape
        assert "'pose' contains NaN or inf" in got.message, got.message
    elif len(pose) == 72 and not finite["transl"]:
        assert "'transl' contains NaN or inf" in got.message, got.message

"""scanimate.utils.workers: jobs in spawned processes, in order, with an inline fallback."""

import multiprocessing as mp
import os

import pytest

from scanimate.utils.workers import MIN_JOBS, default_workers, map_in_workers


def _square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def _fail_on(x: int) -> int:
    if x == 3:
        raise ValueError(f"job {x} is bad")
    return x


def _die_in_workers() -> None:
    if mp.parent_process() is not None:
        raise RuntimeError("this worker cannot start")


def test_results_in_job_order_from_other_processes():
    out = list(map_in_workers(_square_and_pid, range(8), workers=2))
    assert [v for v, _ in out] == [x * x for x in range(8)]
    assert all(pid != os.getpid() for _, pid in out)


def test_one_worker_or_few_jobs_run_inline():
    out = list(map_in_workers(_square_and_pid, range(8), workers=1))
    assert {pid for _, pid in out} == {os.getpid()}
    out = list(map_in_workers(_square_and_pid, range(MIN_JOBS - 1), workers=2))
    assert {pid for _, pid in out} == {os.getpid()}


def test_a_job_error_reaches_the_caller():
    with pytest.raises(ValueError, match="job 3 is bad"):
        list(map_in_workers(_fail_on, range(6), workers=2))


def test_workers_that_cannot_start_fall_back_inline():
    with pytest.warns(RuntimeWarning, match="worker processes failed"):
        out = list(map_in_workers(_square_and_pid, range(6), workers=2,
                                  initializer=_die_in_workers))
    assert [v for v, _ in out] == [x * x for x in range(6)]
    assert {pid for _, pid in out} == {os.getpid()}


def test_default_workers_is_bounded():
    assert 1 <= default_workers(limit=3) <= 3


def _one_line(message, category, filename, lineno, line=None) -> str:
    return f"one line: {message}\n"


def _warn(x: int) -> int:
    import warnings

    warnings.warn(f"job {x} warns", UserWarning, stacklevel=1)
    return x


def test_a_worker_prints_warnings_as_the_caller_does(capfd, monkeypatch):
    import warnings

    monkeypatch.setattr(warnings, "formatwarning", _one_line)
    assert list(map_in_workers(_warn, range(4), workers=2)) == [0, 1, 2, 3]
    err = capfd.readouterr().err
    assert "one line: job 0 warns" in err and "UserWarning" not in err

"""Independent jobs in spawned worker processes, in order, with an inline fallback.

Workers are spawned, not forked: the parent may already have used torch's thread pool (or
embree), which a fork would copy in a broken state. Each job's function must be a module-level
function and its arguments and results picklable. If the workers cannot start (for example a
calling script without an ``if __name__ == "__main__":`` guard, whose module a spawned worker
re-imports), the jobs run in the calling process instead, with a warning. An exception raised
by a job reaches the caller unchanged either way.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import warnings
from collections.abc import Callable, Iterable, Iterator
from typing import Any

MIN_JOBS = 4
"""Fewer jobs than this run inline: a worker's start-up (imports) would cost more."""


def default_workers(limit: int = 4) -> int:
    """Worker processes for CPU-bound jobs: the cores this process may use, at most ``limit``."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, limit))


THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Environment variables that size the thread pools of OpenMP (torch, pykdtree) and BLAS."""


def _start_worker(threads: int, formatwarning: Callable[..., str],
                  initializer: Callable[..., None] | None, initargs: tuple) -> None:
    """A worker's first step: ``threads`` threads for its numerical libraries, so that the
    workers together do not oversubscribe the cores (the environment is set before the jobs'
    modules load OpenMP: torch, pykdtree; numpy's BLAS has loaded already), the caller's way
    of printing warnings (``scanimate``'s one-line form), then the caller's initializer."""
    for name in THREAD_VARIABLES:
        os.environ[name] = str(threads)
    import sys

    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)
    warnings.formatwarning = formatwarning  # a job's warnings read as the caller's do
    if initializer is not None:
        initializer(*initargs)


def map_in_workers(fn: Callable[[Any], Any], jobs: Iterable[Any], workers: int,
                   initializer: Callable[..., None] | None = None, initargs: tuple = (),
                   ) -> Iterator[Any]:
    """``fn(job)`` for every job, yielded in the jobs' order.

    Args:
        fn: module-level function of one job.
        jobs: the jobs (materialised into a list first).
        workers: processes to use; 1 (or fewer than :data:`MIN_JOBS` jobs) runs inline.
        initializer, initargs: run once in each worker before its first job, and once in
            this process before the jobs that run inline.

    Each worker's numerical libraries get ``cores // workers`` threads (at least one): a
    caller that computes while it consumes the results would share the cores with them, and
    both would slow down (see the fitter, which reads all its scans first). Jobs are
    sent at the first ``next()``; closing the iterator early cancels those not yet started.
    """
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    jobs = list(jobs)
    done = 0
    if workers > 1 and len(jobs) >= MIN_JOBS:
        try:
            count = min(workers, len(jobs))
            threads = max(1, default_workers(limit=1 << 16) // count)
            pool = ProcessPoolExecutor(count, mp.get_context("spawn"), _start_worker,
                                       (threads, warnings.formatwarning, initializer,
                                        initargs))
            try:
                for result in pool.map(fn, jobs):
                    done += 1
                    yield result
            finally:  # a caller that stops early (an error, or close()) cancels the rest
                pool.shutdown(wait=True, cancel_futures=True)
            return
        except BrokenProcessPool:
            warnings.warn("worker processes failed (is the calling script missing an "
                          "`if __name__ == '__main__':` guard?); continuing in this process",
                          RuntimeWarning, stacklevel=2)
    if initializer is not None and done < len(jobs):
        initializer(*initargs)
    for job in jobs[done:]:
        yield fn(job)

"""The walks of a study, run in worker processes: one pool, one Ctrl-C policy, one progress.

Sweeps (sim/studies/sweep.py), the stability estimate (sim/studies/stability.py) and the muscle fit's
--fastest search each walk the closed loop many times with picklable arguments. `map_walks`
runs `fn` over them in `jobs` processes (1: in this one), yields the results in order and
reports progress. Workers ignore Ctrl-C; the parent gets the KeyboardInterrupt, cancels the
walks not yet started, waits for the ones under way, and re-raises: a caller that wants the
results so far keeps what it was yielded.
"""
from __future__ import annotations

import os
import signal
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, Iterator, Sequence, TypeVar

A = TypeVar("A")
R = TypeVar("R")


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def map_walks(fn: Callable[[A], R], items: Sequence[A], jobs: int | None = None,
              progress: Callable[[int, int], None] | None = None) -> Iterator[R]:
    """fn(item) for each item, in order; `jobs` defaults to one process per CPU core."""
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(items)))
    if jobs == 1:
        results: Iterator[R] = map(fn, items)
        pool = None
    else:
        pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint)
        results = pool.map(fn, items)
    try:
        for done, result in enumerate(results, start=1):
            if progress:
                progress(done, len(items))
            yield result
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

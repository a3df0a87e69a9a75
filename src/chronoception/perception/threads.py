"""Threads for independent compiled work (per-sensor fits, per-window scan features).

The Kalman recursions, the scan matcher and the scan-change likelihoods run compiled
without the GIL (numba ``nogil``), so plain threads use every core without copying
the data into other processes; results come back in order, so nothing depends on
the number of threads.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

_T = TypeVar("_T")
_I = TypeVar("_I")

__all__ = ["map_threads", "n_threads"]


def n_threads(n_jobs: int | None) -> int:
    """Threads to use: ``n_jobs``, or every core this process may use (None)."""
    if n_jobs is None:
        return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    if not isinstance(n_jobs, int) or isinstance(n_jobs, bool) or n_jobs < 1:
        raise ValueError(f"'n_jobs' must be a positive integer or None, got {n_jobs!r}")
    return n_jobs


def map_threads(fn: Callable[[_I], _T], items: Iterable[_I], threads: int) -> list[_T]:
    """``[fn(x) for x in items]`` on ``threads`` threads, in order."""
    todo = list(items)
    if threads <= 1 or len(todo) < 2:
        return [fn(x) for x in todo]
    with ThreadPoolExecutor(max_workers=min(threads, len(todo))) as pool:
        return list(pool.map(fn, todo))

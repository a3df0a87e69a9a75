"""Timing helpers shared by the benchmark sections."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

__all__ = ["best_time"]


def best_time(fn: Callable[[], object], repeats: int, min_time: float = 0.05) -> float:
    """Best wall time of ``fn`` over ``repeats`` rounds (each at least ``min_time`` long)."""
    fn()  # warm-up (JIT, caches)
    best = math.inf
    for _ in range(repeats):
        loops = 0
        start = time.perf_counter()
        while True:
            fn()
            loops += 1
            elapsed = time.perf_counter() - start
            if elapsed >= min_time:
                break
        best = min(best, elapsed / loops)
    return best

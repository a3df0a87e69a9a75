"""Timing helpers shared by the benchmark sections."""

from __future__ import annotations

import math
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["best_time", "chronoception_command", "timed_process"]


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


def chronoception_command() -> list[str]:
    """The argv that runs ``chronoception`` as a user does: the console script next to
    this interpreter, or, where it is not installed, its code run by the interpreter."""
    script = Path(sys.executable).with_name("chronoception")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from chronoception.cli import main; main()"]


def timed_process(
    argv: list[str], **run_options: Any
) -> tuple[subprocess.CompletedProcess[Any], float, float]:
    """Run ``argv`` in a fresh process (:func:`subprocess.run` with ``run_options``): the
    finished process, its wall seconds and its CPU seconds (user + system, with its own
    children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(argv, **run_options)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return done, wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime

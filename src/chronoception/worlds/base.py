"""The world protocol: anything that records sensor frames as time passes."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["World", "record_runs"]


@runtime_checkable
class World(Protocol):
    """A source of sensor frames recorded at a fixed rate.

    ``advance(duration_s)`` moves the world forward and returns the timestamps
    [n] (seconds since ``reset``) and frames [n, M] of the scans taken in that
    time; calls continue one process, so consecutive calls tile time.
    """

    @property
    def n_sensors(self) -> int: ...

    @property
    def rate_hz(self) -> float: ...

    def reset(self, seed: int | np.random.Generator | None = None) -> None: ...

    def advance(self, duration_s: float) -> tuple[FloatArray, FloatArray]: ...


def record_runs(
    world: World,
    seeds: Iterable[int | np.random.Generator],
    duration_s: float,
    warmup_s: float = 0.0,
) -> list[tuple[FloatArray, FloatArray]]:
    """One recording (timestamps, frames) of ``duration_s`` per seed, each after a reset
    with that seed and ``warmup_s`` seconds dropped (a world just reset, e.g. a robot and
    obstacles placed at random, need not yet look like one that has been running)."""
    runs = []
    for seed in seeds:
        world.reset(seed)
        if warmup_s > 0:
            world.advance(warmup_s)
        runs.append(world.advance(duration_s))
    return runs

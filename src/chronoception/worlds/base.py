"""The world protocol: anything that records sensor frames as time passes."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["World"]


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

"""Clock baselines the paper's perception is compared against.

The estimator in :mod:`.estimation` never reads timestamps or counts frames as
a clock; these baselines do exactly that, so the two can be compared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CountingClock", "IdealClock"]


@dataclass(frozen=True)
class IdealClock:
    """Perfect time: returns the true interval."""

    def perceive(self, true_interval_s: float, n_frames: int) -> float:
        return float(true_interval_s)


@dataclass(frozen=True)
class CountingClock:
    """A frame-counting clock: (frames - 1) x the nominal period.

    With ``tick_cv = 0`` this is an exact counter of a fixed-rate sensor (quantised
    to one period); ``tick_cv > 0`` adds pacemaker-accumulator noise (Treisman
    1963): the period of each tick is drawn with that coefficient of variation,
    which gives a sd growing like sqrt(tau) (not Weber's law).
    """

    rate_hz: float
    tick_cv: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"'rate_hz' must be > 0, got {self.rate_hz}")
        if not (math.isfinite(self.tick_cv) and self.tick_cv >= 0):
            raise ValueError(f"'tick_cv' must be >= 0, got {self.tick_cv}")

    def count(self, n_frames: int, rng: np.random.Generator | None = None) -> float:
        """Elapsed time from a count of ``n_frames`` frames (first to last)."""
        if n_frames < 1:
            raise ValueError("'n_frames' must be >= 1")
        ticks = n_frames - 1
        if self.tick_cv == 0 or ticks == 0:
            return ticks / self.rate_hz
        gen = rng if rng is not None else np.random.default_rng()
        # sum of `ticks` periods, each with mean 1/rate and the given CV
        return float(
            ticks / self.rate_hz
            + gen.standard_normal() * self.tick_cv * math.sqrt(ticks) / self.rate_hz
        )

    def perceive(self, true_interval_s: float, n_frames: int) -> float:
        return self.count(n_frames)

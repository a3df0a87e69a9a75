"""The timer protocol, the timer config protocol and the :data:`TIMERS` registry.

The timers themselves live in :mod:`chronoception.learning.timers` (which needs the
perception stack); they are registered here by location, so that the names and help of
every timer are known without importing it (``chronoception train --help`` answers at
once). A new timer is a config dataclass and a class with ``perceive`` (any module) and
one ``TIMERS.register`` line below, or a ``TIMERS.register(name, Config)`` call in user
code.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from chronoception.registry import Registry
from chronoception.worlds.base import World

from ..arrays import FloatArray

__all__ = ["TIMERS", "Timer", "TimerConfig"]


class Timer(Protocol):
    """One agent's (or a shared, frame-free) timer."""

    def perceive(self, interval_s: FloatArray, frames: Sequence[FloatArray] | None) -> FloatArray:
        """Perceived intervals (s) for true ``interval_s`` [n] and the frames of each."""
        ...


class TimerConfig(Protocol):
    """A timer's parameters (a frozen dataclass, every field with a default); ``build``
    makes one agent's timer; ``needs_frames`` says whether agents must run a world."""

    @property
    def needs_frames(self) -> bool:
        """True if the timer reads sensor frames (every agent then runs its own world)."""
        ...

    def build(self, world: World | None, rng: np.random.Generator) -> Timer:
        """The timer of one agent (``world`` already reset with the agent's stream)."""
        ...


#: Every timer the commands and sweeps know by name: ``TIMERS.names()``, ``TIMERS["gp"]``.
TIMERS: Registry[TimerConfig] = Registry("timer")
TIMERS.register(
    "gp",
    "chronoception.learning.timers:GPTimerConfig",
    "GP perception of elapsed time from the frames",
)
TIMERS.register(
    "ideal", "chronoception.learning.timers:IdealTimerConfig", "the true interval (an ideal clock)"
)
TIMERS.register(
    "counting",
    "chronoception.learning.timers:CountingTimerConfig",
    "counts the frames between the tones",
)

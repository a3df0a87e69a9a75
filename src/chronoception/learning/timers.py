"""How the agent perceives the interval between the two tones: pluggable timers.

A timer config (:class:`IdealTimerConfig`, :class:`CountingTimerConfig`,
:class:`GPTimerConfig`, registered in :data:`TIMERS` as ``"ideal"``, ``"counting"`` and
``"gp"`` by :mod:`.timer_base`) says which timer an agent uses; its ``build(world, rng)``
makes one agent's :class:`Timer` from its world and random streams. At the second tone the trainer calls
``timer.perceive(interval_s, frames)``; ``frames`` are the frames the world recorded from
the first tone to the second (including the last frame at the first tone), one array per
agent, or ``None`` for timers that need no world.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from chronoception.learning.timer_base import TIMERS, Timer, TimerConfig
from chronoception.perception import (
    Calibration,
    CountingClock,
    calibrate,
    estimate_elapsed_time,
    nearest_frames,
)
from chronoception.perception.batch import BatchedMapEstimator
from chronoception.worlds.base import World

from ..arrays import FloatArray, Int64Array, IntArray

__all__ = [
    "TIMERS",
    "BatchedGPTimer",
    "CountingTimer",
    "CountingTimerConfig",
    "GPTimer",
    "GPTimerConfig",
    "IdealTimer",
    "IdealTimerConfig",
    "Timer",
    "TimerConfig",
    "batch_gp_timers",
]


class IdealTimer:
    """Perceives the true interval (the vectorised form of perception's :class:`IdealClock`)."""

    def perceive(self, interval_s: FloatArray, frames: Sequence[FloatArray] | None) -> FloatArray:
        """The true intervals, unchanged."""
        return np.array(interval_s, dtype=np.float64)


@dataclass(frozen=True)
class IdealTimerConfig:
    """An ideal clock: tau_hat = tau. The upper bound on what timing can give."""

    @property
    def needs_frames(self) -> bool:
        """No world needed."""
        return False

    def build(self, world: World | None, rng: np.random.Generator) -> Timer:
        """A shared :class:`IdealTimer`."""
        return IdealTimer()


class CountingTimer:
    """Counts the world's frames between the tones (perception's :class:`CountingClock`)."""

    def __init__(self, clock: CountingClock, rng: np.random.Generator) -> None:
        self.clock = clock
        self.rng = rng

    def perceive(self, interval_s: FloatArray, frames: Sequence[FloatArray] | None) -> FloatArray:
        """(frames - 1) / rate_hz, with pacemaker noise if ``tick_cv > 0``."""
        if frames is None:
            raise ValueError("the counting clock counts frames: give the frames of each interval")
        return np.array([self.clock.count(len(f), self.rng) for f in frames], dtype=np.float64)


@dataclass(frozen=True)
class CountingTimerConfig:
    """A frame-counting clock: the baseline that reads time off the sensor's frame rate."""

    tick_cv: float = 0.0
    """Coefficient of variation of each tick (0: exact counter; > 0: pacemaker noise)."""

    def __post_init__(self) -> None:
        if not self.tick_cv >= 0.0:
            raise ValueError(f"tick_cv must be >= 0, got {self.tick_cv}")

    @property
    def needs_frames(self) -> bool:
        """Counts frames of the agent's world."""
        return True

    def build(self, world: World | None, rng: np.random.Generator) -> Timer:
        """A :class:`CountingTimer` at the world's scan rate."""
        if world is None:
            raise ValueError("the counting clock needs a world to count frames of")
        return CountingTimer(CountingClock(rate_hz=world.rate_hz, tick_cv=self.tick_cv), rng)


class GPTimer:
    """Elapsed time inferred from how much the frames changed (paper "From Sensing to Time").

    The N real frames nearest an even grid over the interval (never interpolated) go to
    :func:`~chronoception.perception.estimate_elapsed_time`; the MAP (= MLE under the
    paper's uniform prior) is the perceived interval.
    """

    def __init__(self, calibration: Calibration, n_frames: int) -> None:
        self.calibration = calibration
        self.n_frames = n_frames

    def perceive(self, interval_s: FloatArray, frames: Sequence[FloatArray] | None) -> FloatArray:
        """MAP estimates, one per interval; the true ``interval_s`` is not used."""
        if frames is None:
            raise ValueError("GP perception needs the frames recorded between the tones")
        out = np.empty(len(frames))
        for i, recorded in enumerate(frames):
            chosen = recorded[nearest_frames(len(recorded), self.n_frames)]
            out[i] = estimate_elapsed_time(chosen, self.calibration).map
        return out


class BatchedGPTimer:
    """The :class:`GPTimer` of every agent, perceiving together: one call for all the
    agents that heard their second tone at a tick (:class:`~chronoception.perception.
    batch.BatchedMapEstimator`), the same perceived intervals as each agent's own timer.

    Parameters
    ----------
    timers : sequence of GPTimer
        The distinct timers (calibrations).
    sources : array of int [K], optional
        Agent k perceives with ``timers[sources[k]]``'s calibration (several agents may
        share one: agents whose worlds and calibrations are the same); default: agent k
        with timer k.
    n_frames : array of int [K], optional
        Agent k's N (frames per estimate); default: its timer's own ``n_frames``.
    """

    def __init__(
        self,
        timers: Sequence[GPTimer],
        sources: ArrayLike | None = None,
        n_frames: ArrayLike | None = None,
    ) -> None:
        if not timers:
            raise ValueError("batched GP timers need at least one timer")
        src = np.arange(len(timers)) if sources is None else np.asarray(sources, dtype=np.intp)
        if src.ndim != 1 or src.size == 0 or src.min() < 0 or src.max() >= len(timers):
            raise ValueError(f"'sources' must be indices in 0..{len(timers) - 1}, one per agent")
        if n_frames is None:
            frames_per = np.array([timers[int(i)].n_frames for i in src], dtype=np.intp)
        else:
            frames_per = np.asarray(n_frames, dtype=np.intp)
        if frames_per.shape != src.shape or frames_per.min() < 3:
            raise ValueError("'n_frames' must hold one N >= 3 per agent")
        self.sources = src
        self.n_frames = frames_per
        self.estimator = BatchedMapEstimator([t.calibration for t in timers])
        # per N: row c holds nearest_frames(c, N), zero-padded to N (rows added as needed)
        self._tables: dict[int, IntArray] = {}

    def _table(self, n_frames: int, most: int) -> IntArray:
        """Rows 0..``most`` of N = ``n_frames``'s table of
        :func:`~chronoception.perception.nearest_frames` (row 0 unused)."""
        table = self._tables.get(n_frames, np.zeros((1, n_frames), dtype=np.intp))
        if table.shape[0] <= most:
            grown = np.zeros((max(2 * table.shape[0], most + 1), n_frames), dtype=np.intp)
            grown[: table.shape[0]] = table
            for count in range(max(table.shape[0], 1), grown.shape[0]):
                picked = nearest_frames(count, n_frames)
                grown[count, : picked.size] = picked
            table = self._tables[n_frames] = grown
        return table

    def perceive(self, agents: Int64Array, frames: FloatArray, counts: Int64Array) -> FloatArray:
        """Perceived intervals (s) of ``agents`` [A].

        ``frames`` [K, capacity, M] holds each agent's recorded frames, the first
        ``counts[k]`` of row k being those of its interval; all are estimated in one call.
        """
        recorded = counts[agents]
        wanted = self.n_frames[agents]
        lengths = np.minimum(recorded, wanted)
        width = int(lengths.max())
        most = int(recorded.max())
        # each agent's N frames nearest an even grid over its recording (GPTimer.perceive)
        if wanted.min() == wanted.max():
            chosen = self._table(int(wanted[0]), most)[recorded, :width]
        else:
            chosen = np.zeros((agents.size, width), dtype=np.intp)
            for n_frames in np.unique(wanted):
                rows = np.flatnonzero(wanted == n_frames)
                part = self._table(int(n_frames), most)[recorded[rows], :width]
                chosen[rows, : part.shape[1]] = part
        return self.estimator.map_picked(frames, agents, chosen, self.sources[agents], lengths)


def batch_gp_timers(
    timers: Sequence[Timer], sources: ArrayLike | None = None, n_frames: ArrayLike | None = None
) -> BatchedGPTimer | None:
    """A :class:`BatchedGPTimer` (arguments as there) when every timer is a
    :class:`GPTimer`; else None (the trainer then asks each timer in turn)."""
    if timers and all(type(t) is GPTimer for t in timers):
        gp = [t for t in timers if isinstance(t, GPTimer)]
        return BatchedGPTimer(gp, sources, n_frames)
    return None


@dataclass(frozen=True)
class GPTimerConfig:
    """GP perception of elapsed time (paper eqs. (2)-(4))."""

    n_frames: int = 60
    """N: frames per estimate (the paper's code: 60)."""
    calibration: Literal["fit", "known"] | Calibration = "fit"
    """``"fit"``: calibrate (REML, paper eq. (3)) on ``calibration_s`` seconds of the
    agent's own world, with timestamps, before training; ``"known"``: use the world's
    true kernel (synthetic worlds only); a :class:`Calibration`: that one, shared by
    every agent (e.g. fitted once on a long recording of the robot's room)."""
    calibration_s: float = 30.0
    """Length of the calibration recording in seconds (``calibration="fit"``)."""
    calibration_rate_hz: float = 20.0
    """Frames per second kept from the calibration recording (every k-th real frame)."""

    def __post_init__(self) -> None:
        if self.n_frames < 3:
            raise ValueError(
                f"n_frames must be >= 3 (estimation needs 3 frames), got {self.n_frames}"
            )
        if not isinstance(self.calibration, Calibration) and self.calibration not in (
            "fit",
            "known",
        ):
            raise ValueError(
                f"calibration must be 'fit', 'known' or a Calibration, got {self.calibration!r}"
            )
        if not self.calibration_s > 0.0 or not self.calibration_rate_hz > 0.0:
            raise ValueError("calibration_s and calibration_rate_hz must be > 0")

    @property
    def needs_frames(self) -> bool:
        """Reads the agent's world."""
        return True

    def build(self, world: World | None, rng: np.random.Generator) -> Timer:
        """Calibrate on the agent's world (or take its true kernel) and make a :class:`GPTimer`."""
        if world is None:
            raise ValueError("GP perception needs a world")
        if isinstance(self.calibration, Calibration):
            if self.calibration.n_sensors != world.n_sensors:
                raise ValueError(
                    f"the calibration is for {self.calibration.n_sensors} sensors, "
                    f"the world has {world.n_sensors}"
                )
            return GPTimer(self.calibration, self.n_frames)
        if self.calibration == "known":
            kernel = getattr(world, "kernel", None)
            if kernel is None:
                raise ValueError(
                    "calibration='known' needs a synthetic world with a known kernel; "
                    "use calibration='fit'"
                )
            mean = getattr(world, "mean", 0.0)
            cal = Calibration.from_kernel(kernel, mean=mean, n_sensors=world.n_sensors)
        else:
            timestamps, frames = world.advance(self.calibration_s)
            keep = max(1, round(world.rate_hz / self.calibration_rate_hz))
            cal = calibrate(frames[::keep], timestamps[::keep], shared=True, n_terms=1)
        return GPTimer(cal, self.n_frames)

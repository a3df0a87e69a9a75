"""Many agents' worlds stepped together: what a batched trainer advances once per tick.

:func:`batch_worlds` takes the K worlds of K agents (each reset with its own seed and
already advanced to the same time) and returns a :class:`WorldBatch`, whose
``advance(agents, duration_s)`` moves the given agents' worlds forward together and
returns their scans as one array [A, n, M].

* :class:`OUWorldBatch` (every world an :class:`~.synthetic.OUWorld` with OU terms):
  the AR(1) steps of all agents' sensors run in one compiled loop, and each agent's
  normals come from its own generator in blocks. Blocks of a generator's normals are
  the same numbers as the world's own draws in the same order (shocks, then the
  observation noise, tick after tick), so the frames are those of K separate
  ``OUWorld.advance`` calls bit for bit (tested): same seed, same results.
* :class:`~.robot.batch.RobotWorldBatch` (robot worlds): each world's tick in one
  compiled motion call, only the beams and scans that are read cast (exact, tested).
* :class:`PerAgentWorlds` (any other world): each world's own ``advance``, one after
  another.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numba
import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray, IntArray
from .base import World
from .synthetic import OUWorld, _ou_paths

__all__ = ["OUWorldBatch", "PerAgentWorlds", "WorldBatch", "batch_worlds"]

#: ticks of normals drawn per refill of an agent's buffer
_TICKS_PER_BLOCK = 64


class WorldBatch(Protocol):
    """The worlds of K agents, advanced together."""

    @property
    def n_sensors(self) -> int:
        """M, the same for every agent."""
        ...

    def advance(
        self, agents: IntArray, duration_s: float, read: NDArray[np.bool_] | None = None
    ) -> FloatArray:
        """Move the worlds of ``agents`` [A] forward ``duration_s`` seconds together;
        their scans in that time, [A, n, M] (every one of them takes the same n).

        ``read`` [A] (default: all True) may mark worlds whose frames of this tick
        nobody reads but the last: a batch may then skip computing the others (NaN);
        the worlds evolve the same either way."""
        ...


class PerAgentWorlds:
    """Any worlds: each agent's ``advance`` in turn (the general path)."""

    def __init__(self, worlds: Sequence[World]) -> None:
        self.worlds = list(worlds)

    @property
    def n_sensors(self) -> int:
        """M of the first world (all are built from one config)."""
        return self.worlds[0].n_sensors

    def advance(
        self, agents: IntArray, duration_s: float, read: NDArray[np.bool_] | None = None
    ) -> FloatArray:
        """Each agent's world's own scans, stacked [A, n, M] (all computed)."""
        frames = [self.worlds[k].advance(duration_s)[1] for k in agents]
        if not frames:
            return np.zeros((0, 0, self.n_sensors))
        return np.stack(frames)


@numba.njit(cache=True, nogil=True)
def _advance_all(
    state: FloatArray,
    dts: FloatArray,
    rates: FloatArray,
    scales: FloatArray,
    shocks: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`.synthetic._ou_paths` for every agent: state [A, J, M], shocks [A, K, J, M],
    rates/scales [A, J, M] -> out [A, n, M] (the same compiled steps, agent after agent)."""
    for a in range(state.shape[0]):
        _ou_paths(state[a], dts, rates[a], scales[a], shocks[a], out[a])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _advance_shared_rates(
    state: FloatArray,
    dts: FloatArray,
    rates: FloatArray,
    scales: FloatArray,
    shocks: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`_advance_all` when every agent's world has the same rates [J, M]: the
    step factors exp(-lambda d) and sqrt(-expm1(-2 lambda d)) of each gap are computed
    once for all agents (the same libm calls on the same numbers as
    :func:`.synthetic._ou_paths`), then each agent's AR(1) steps are that function's own
    expression, ``phi x + (a sqrt(1 - phi^2)) z``, so the frames are the same bits."""
    n_a, nj, m = state.shape
    n_k = dts.shape[0]
    n_out = out.shape[1]
    phi = np.empty((n_k, nj, m))
    root = np.empty((n_k, nj, m))
    for k in range(n_k):
        for j in range(nj):
            for i in range(m):
                lam_d = rates[j, i] * dts[k]
                phi[k, j, i] = math.exp(-lam_d)
                root[k, j, i] = math.sqrt(-math.expm1(-2.0 * lam_d))
    for a in range(n_a):
        for k in range(n_k):
            if dts[k] > 0.0:
                for j in range(nj):
                    for i in range(m):
                        state[a, j, i] = (
                            phi[k, j, i] * state[a, j, i]
                            + scales[a, j, i] * root[k, j, i] * shocks[a, k, j, i]
                        )
            if k < n_out:
                for i in range(m):
                    acc = 0.0
                    for j in range(nj):
                        acc += state[a, j, i]
                    out[a, k, i] = acc


class OUWorldBatch:
    """K :class:`~.synthetic.OUWorld` of OU terms on one clock, stepped together.

    The batch takes the worlds over (their states and generators move on with it): do
    not advance them on their own afterwards.
    """

    def __init__(self, worlds: Sequence[OUWorld]) -> None:
        first = worlds[0]
        self.worlds = list(worlds)
        self._n_sensors = first.n_sensors
        self._rate_hz = first.rate_hz
        # the worlds' own clocks, states and streams (same module family: the batch is
        # the vectorised form of OUWorld.advance and owns them from here on)
        self._time = first._state_time
        self._next_index = first._next_index
        self._state = np.stack([w._state for w in worlds])  # [K, J, M]
        self._rates = np.stack([w._rates for w in worlds])
        self._scales = np.stack([w._scales for w in worlds])
        self._shared_rates = bool((self._rates == self._rates[0]).all())
        self._noise = np.stack([w._noise for w in worlds])  # [K, M]
        self._mean = np.stack([w.mean for w in worlds])  # [K, M]
        self._generators = [w._rng for w in worlds]
        # per agent: normals drawn ahead [K, size], the next unread one, how many are valid
        self._buffer = np.zeros((len(worlds), 0))
        self._position = np.zeros(len(worlds), dtype=np.intp)
        self._filled = np.zeros(len(worlds), dtype=np.intp)

    @property
    def n_sensors(self) -> int:
        """M."""
        return self._n_sensors

    def _normals(self, agents: IntArray, count: int) -> FloatArray:
        """The next ``count`` standard normals of each of ``agents`` [A] -> [A, count]."""
        if self._buffer.shape[1] < count:
            grown = np.zeros((self._buffer.shape[0], _TICKS_PER_BLOCK * count))
            grown[:, : self._buffer.shape[1]] = self._buffer
            self._buffer = grown
        for k in agents[self._filled[agents] - self._position[agents] < count]:
            # keep the unread normals, then draw on: the stream's order is unchanged
            left = self._filled[k] - self._position[k]
            self._buffer[k, :left] = self._buffer[k, self._position[k] : self._filled[k]]
            self._generators[k].standard_normal(out=self._buffer[k, left:])
            self._position[k], self._filled[k] = 0, self._buffer.shape[1]
        start = self._position[agents]
        rows: FloatArray
        if agents.size and not (start != start[0]).any():
            # in lockstep (every agent has read as many): a slice of the buffer's columns
            at = int(start[0])
            if agents.size == self._buffer.shape[0]:  # then agents = 0..K-1, in order
                rows = self._buffer[:, at : at + count]
            else:
                rows = self._buffer[agents, at : at + count]
        else:
            rows = self._buffer[agents[:, None], start[:, None] + np.arange(count)]
        self._position[agents] += count
        return rows

    def advance(
        self, agents: IntArray, duration_s: float, read: NDArray[np.bool_] | None = None
    ) -> FloatArray:
        """:meth:`.OUWorld.advance` of every agent in ``agents``, frames [A, n, M] (all
        computed, whatever ``read``).

        Every agent must advance at every call (they share one clock).
        """
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"'duration_s' must be a finite number >= 0, got {duration_s!r}")
        agents = np.asarray(agents, dtype=np.intp)
        end = self._time + duration_s
        last = math.floor(end * self._rate_hz + 1e-9)
        idx = np.arange(self._next_index, last + 1)
        times = idx / self._rate_hz
        dts = np.diff(np.concatenate([[self._time], times, [end]]))
        n, m = idx.size, self._n_sensors
        nj = self._state.shape[1]
        draws = self._normals(agents, dts.size * nj * m + n * m)
        shocks = np.ascontiguousarray(draws[:, : dts.size * nj * m]).reshape(-1, dts.size, nj, m)
        noise = draws[:, dts.size * nj * m :].reshape(-1, n, m)
        state = self._state[agents]
        frames = np.empty((agents.size, n, m))
        if self._shared_rates:
            _advance_shared_rates(state, dts, self._rates[0], self._scales[agents], shocks, frames)
        else:
            _advance_all(state, dts, self._rates[agents], self._scales[agents], shocks, frames)
        self._state[agents] = state
        frames += self._mean[agents, None, :] + self._noise[agents, None, :] * noise
        self._time = end
        self._next_index = last + 1
        return frames


def batch_worlds(worlds: Sequence[World]) -> WorldBatch:
    """The fastest :class:`WorldBatch` for ``worlds`` (all built from one config).

    :class:`OUWorldBatch` when every world is an OU-term :class:`~.synthetic.OUWorld` on
    the same clock and sensors; :class:`~.robot.batch.RobotWorldBatch` when every world
    is a robot world it reproduces, on one clock and one beam subset; else
    :class:`PerAgentWorlds`.
    """
    if not worlds:
        raise ValueError("'worlds' must hold at least one world")
    from .robot.batch import RobotWorldBatch, same_robot_clock

    if same_robot_clock(worlds):
        return RobotWorldBatch(worlds)
    ou = [w for w in worlds if type(w) is OUWorld and w._paths is None]
    if len(ou) == len(worlds):
        first = ou[0]
        same = all(
            w.n_sensors == first.n_sensors
            and w.rate_hz == first.rate_hz
            and w._state_time == first._state_time
            and w._next_index == first._next_index
            and w._state.shape == first._state.shape
            for w in ou
        )
        if same:
            return OUWorldBatch(ou)
    return PerAgentWorlds(worlds)

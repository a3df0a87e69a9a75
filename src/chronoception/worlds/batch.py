"""Many agents' worlds stepped together: what a batched trainer advances once per tick.

:func:`batch_worlds` takes the K worlds of K agents (each reset with its own seed and
already advanced to the same time) and returns a :class:`WorldBatch`, whose
``advance(agents, duration_s)`` moves the given agents' worlds forward together and
returns their scans as one array [A, n, M].

* :class:`OUWorldBatch` (every world an :class:`~.synthetic.OUWorld` with OU terms):
  every agent's tick in one compiled loop that draws each world's normals from its own
  PCG64 state where it reads them (:mod:`.normals`: numpy's numbers in numpy's order,
  the shocks, then the observation noise, tick after tick; no buffer, no call per
  agent), so the frames are those of K separate ``OUWorld.advance`` calls bit for bit
  (tested): same seed, same results.
* :class:`~.robot.batch.RobotWorldBatch` (robot worlds, each with its own PCG64
  generators): every world's tick in one compiled call that draws its normals as the
  OU batch does, only the beams and scans that are read cast, in one compiled loop
  (exact, tested).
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
from .normals import compiled_normals_match, pcg64_states, standard_normal
from .synthetic import OUWorld

__all__ = ["OUWorldBatch", "PerAgentWorlds", "WorldBatch", "batch_worlds"]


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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step_factors(rates: FloatArray, dts: FloatArray, phi: FloatArray, root: FloatArray) -> None:
    """exp(-lambda d) and sqrt(-expm1(-2 lambda d)) of rates [J, M] at every gap ``dts``
    -> phi, root [K, J, M]: the libm calls of :func:`.synthetic._ou_paths` on its numbers."""
    for k in range(dts.shape[0]):
        for j in range(rates.shape[0]):
            for i in range(rates.shape[1]):
                lam_d = rates[j, i] * dts[k]
                phi[k, j, i] = math.exp(-lam_d)
                root[k, j, i] = math.sqrt(-math.expm1(-2.0 * lam_d))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _advance_drawing(
    generators: NDArray[np.uint64],
    agents: IntArray,
    state: FloatArray,
    dts: FloatArray,
    rates: FloatArray,
    shared_rates: bool,
    scales: FloatArray,
    noise: FloatArray,
    mean: FloatArray,
    out: FloatArray,
) -> None:
    """:meth:`.synthetic.OUWorld.advance` of every world ``agents[a]`` -> out [A, n, M],
    drawing its normals from its PCG64 state (generators [K, 4], :mod:`.normals`) where
    numpy would: the shocks of every gap [len(dts), J, M], then the observation noise
    [n, M]. Each AR(1) step is :func:`.synthetic._ou_paths`'s expression
    ``phi x + (a sqrt(1 - phi^2)) z`` on its factors (computed once when every world has
    the same rates [J, M], ``rates[0]``; else each world's own, ``rates[k]``), and each
    frame ``sum_j x_j + (mean + sigma z)``: the frames of K separate advances bit for bit."""
    n_k = dts.shape[0]
    _, nj, m = state.shape
    n_out = out.shape[1]
    phi = np.empty((n_k, nj, m))
    root = np.empty((n_k, nj, m))
    if shared_rates:
        _step_factors(rates[0], dts, phi, root)
    for a in range(agents.shape[0]):
        k = agents[a]
        if not shared_rates:
            _step_factors(rates[k], dts, phi, root)
        hi, lo = generators[k, 0], generators[k, 1]
        inc_hi, inc_lo = generators[k, 2], generators[k, 3]
        for g in range(n_k):
            moves = dts[g] > 0.0
            for j in range(nj):
                for i in range(m):
                    z, hi, lo = standard_normal(hi, lo, inc_hi, inc_lo)
                    if moves:
                        state[k, j, i] = (
                            phi[g, j, i] * state[k, j, i] + scales[k, j, i] * root[g, j, i] * z
                        )
            if g < n_out:
                for i in range(m):
                    acc = 0.0
                    for j in range(nj):
                        acc += state[k, j, i]
                    out[a, g, i] = acc
        for g in range(n_out):
            for i in range(m):
                z, hi, lo = standard_normal(hi, lo, inc_hi, inc_lo)
                out[a, g, i] += mean[k, i] + noise[k, i] * z
        generators[k, 0], generators[k, 1] = hi, lo


class OUWorldBatch:
    """K :class:`~.synthetic.OUWorld` of OU terms on one clock, stepped together.

    The batch takes the worlds over: it steps copies of their states and of their
    generators' PCG64 states (:mod:`.normals`), so the worlds themselves stay where they
    were (do not advance them afterwards and expect the batch's path).
    """

    def __init__(self, worlds: Sequence[OUWorld]) -> None:
        first = worlds[0]
        generators = pcg64_states([w._rng for w in worlds])
        if generators is None:
            raise ValueError("an OU world batch needs every world's own PCG64 generator")
        self.worlds = list(worlds)
        self._n_sensors = first.n_sensors
        self._rate_hz = first.rate_hz
        # the worlds' own clocks, states and streams (same module family: the batch is
        # the vectorised form of OUWorld.advance)
        self._time = first._state_time
        self._next_index = first._next_index
        self._state = np.stack([w._state for w in worlds])  # [K, J, M]
        self._rates = np.stack([w._rates for w in worlds])
        self._scales = np.stack([w._scales for w in worlds])
        self._shared_rates = bool((self._rates == self._rates[0]).all())
        self._noise = np.stack([w._noise for w in worlds])  # [K, M]
        self._mean = np.stack([w.mean for w in worlds])  # [K, M]
        self._generators = generators  # [K, 4]

    @property
    def n_sensors(self) -> int:
        """M."""
        return self._n_sensors

    def advance(
        self, agents: IntArray, duration_s: float, read: NDArray[np.bool_] | None = None
    ) -> FloatArray:
        """:meth:`.OUWorld.advance` of every agent in ``agents``, frames [A, n, M] (all
        computed, whatever ``read``).

        Agents that stop advancing (finished) do not advance again: all share one clock.
        """
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"'duration_s' must be a finite number >= 0, got {duration_s!r}")
        agents = np.asarray(agents, dtype=np.intp)
        end = self._time + duration_s
        last = math.floor(end * self._rate_hz + 1e-9)
        idx = np.arange(self._next_index, last + 1)
        times = idx / self._rate_hz
        dts = np.diff(np.concatenate([[self._time], times, [end]]))
        frames = np.empty((agents.size, idx.size, self._n_sensors))
        _advance_drawing(
            self._generators,
            agents,
            self._state,
            dts,
            self._rates,
            self._shared_rates,
            self._scales,
            self._noise,
            self._mean,
            frames,
        )
        self._time = end
        self._next_index = last + 1
        return frames


def batch_worlds(worlds: Sequence[World]) -> WorldBatch:
    """The fastest :class:`WorldBatch` for ``worlds`` (all built from one config).

    :class:`OUWorldBatch` when every world is an OU-term :class:`~.synthetic.OUWorld` on
    the same clock and sensors; :class:`~.robot.batch.RobotWorldBatch` when every world
    is a robot world it reproduces, on one clock and one beam subset, with its own
    PCG64 generators (and the compiled normals match numpy's); else
    :class:`PerAgentWorlds`.
    """
    if not worlds:
        raise ValueError("'worlds' must hold at least one world")
    from .robot.batch import RobotWorldBatch, batchable, same_robot_clock

    if same_robot_clock(worlds) and compiled_normals_match():
        robots = [batchable(w) for w in worlds]
        generators = [g for r in robots if r for g in (r._motion_rng, r._noise_rng)]
        if pcg64_states(generators) is not None:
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
        if same and compiled_normals_match() and pcg64_states([w._rng for w in ou]) is not None:
            return OUWorldBatch(ou)
    return PerAgentWorlds(worlds)

"""How the batched trainer's agents perceive intervals (:mod:`.batched`): the frames each
agent records between its tones (:class:`FrameRecorder`) and the timers and worlds that
turn them into perceived durations (:class:`AgentTiming`: frame-free timers, or worlds
stepped together and GP timers perceiving together, :mod:`chronoception.worlds.batch`
and :class:`~chronoception.learning.timers.BatchedGPTimer`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np
from numpy.typing import NDArray

from chronoception.learning.config import first_match
from chronoception.learning.rng import AgentStreams, agent_streams
from chronoception.learning.timers import (
    BatchedGPTimer,
    GPTimerConfig,
    Timer,
    batch_gp_timers,
)
from chronoception.tasks.interval_timing import Phase
from chronoception.worlds import World
from chronoception.worlds.batch import WorldBatch, batch_worlds

from ..arrays import FloatArray, Int64Array, IntArray

if TYPE_CHECKING:
    from chronoception.learning.batched import _Columns, _Episodes

__all__ = ["AgentTiming", "FrameRecorder", "append_frames"]


@numba.njit(cache=True, nogil=True)
def append_frames(
    buffer: FloatArray, count: Int64Array, agents: Int64Array, frames: FloatArray, rows: IntArray
) -> None:
    """Append ``frames[rows[i]]`` [n, M] to agent ``agents[i]``'s recording in ``buffer``
    (after its first ``count`` frames; counts move on): one compiled copy."""
    n_new, m = frames.shape[1], frames.shape[2]
    for i in range(agents.shape[0]):
        k = agents[i]
        at = count[k]
        for t in range(n_new):
            for s in range(m):
                buffer[k, at + t, s] = frames[rows[i], t, s]
        count[k] = at + n_new


class FrameRecorder:
    """The frames each agent recorded from its first tone on.

    Row k's first ``count[k]`` frames of ``buffer`` are agent k's recording of this
    episode, with the last frame before its first tone in front (as the reference does).
    """

    def __init__(self, n_agents: int, n_sensors: int) -> None:
        self.n_agents, self.n_sensors = n_agents, n_sensors
        self.buffer = np.zeros((n_agents, 64, n_sensors))
        self.count = np.zeros(n_agents, dtype=np.int64)
        self.started = np.zeros(n_agents, dtype=bool)  # recorded at least one tick
        self.last_frame = np.zeros((n_agents, n_sensors))
        self.has_last = np.zeros(n_agents, dtype=bool)

    def restart(self, agents: Int64Array) -> None:
        """Empty the recordings of ``agents`` (a new episode)."""
        self.count[agents] = 0
        self.started[agents] = False

    def record(
        self, acting: Int64Array, frames: FloatArray, rows: IntArray, phase: Int64Array
    ) -> None:
        """Append the new frames of ``acting`` agents between their tones: agent
        ``acting[i]`` saw ``frames[rows[i]]`` ([n, M]; agents may share a world's rows)."""
        n_new = frames.shape[1]
        collecting = (phase[acting] == Phase.TONE1) | (phase[acting] == Phase.INTERVAL)
        recording = acting[collecting]
        if recording.size:
            first = recording[~self.started[recording] & self.has_last[recording]]
            self.buffer[first, 0] = self.last_frame[first]
            self.count[first] = 1
            needed = int(self.count[recording].max()) + n_new
            if needed > self.buffer.shape[1]:
                grown = np.zeros((self.n_agents, 2 * needed, self.n_sensors))
                grown[:, : self.buffer.shape[1]] = self.buffer
                self.buffer = grown
            append_frames(self.buffer, self.count, recording, frames, rows[collecting])
            self.started[recording] = True
        if n_new:
            self.last_frame[acting] = frames[rows, -1]
            self.has_last[acting] = True


@dataclass
class AgentTiming:
    """How the agents perceive intervals: frame-free timers (one per config, shared by its
    agents), or worlds and timers that read frames.

    Agents that read frames get one world each, except GP-timer agents whose worlds and
    calibrations are the same (one seed, agent index, world and calibration recipe, in
    configs that differ in N, the representation or the task's boundary treatment): they
    share one world and one calibration (a *source*), which is exactly what each would
    have built, so perception and results are those of separate runs.
    """

    shared_timers: list[Timer] | None
    source: IntArray
    timers: list[Timer]
    gp_timers: BatchedGPTimer | None
    world_batch: WorldBatch | None

    @classmethod
    def build(cls, columns: _Columns, streams: list[AgentStreams]) -> AgentTiming:
        configs = columns.configs
        if len({cfg.timer.needs_frames for cfg in configs}) != 1:
            raise ValueError("runs trained together must all read frames or none")
        no_source = np.zeros(0, dtype=np.intp)
        if not configs[0].timer.needs_frames:
            # one timer per run, built from its agent 0's timer stream (as for one run)
            shared = [cfg.timer.build(None, agent_streams(cfg.seed, 0).timer) for cfg in configs]
            return cls(shared, no_source, [], None, None)
        share = all(isinstance(cfg.timer, GPTimerConfig) for cfg in configs)
        # the calibration recipe: a GP timer config but for N
        recipes = [
            dataclasses.replace(cfg.timer, n_frames=3)
            if isinstance(cfg.timer, GPTimerConfig)
            else cfg.timer
            for cfg in configs
        ]
        # keys of equal (seed, agent) only can match: each is compared with those alone
        keys: dict[tuple[int, int], list[object]] = {}
        source_of: dict[tuple[int, int], list[int]] = {}
        worlds: list[World] = []
        timers: list[Timer] = []
        source = np.empty(columns.config.size, dtype=np.intp)
        for c, (i, k) in enumerate(zip(columns.config, columns.agent, strict=True)):
            cfg = configs[int(i)]
            bucket = (cfg.seed, int(k)) if share else (-1, c)
            mine = keys.setdefault(bucket, [])
            found = first_match(mine, (cfg.world, recipes[int(i)]))
            if found < len(source_of.setdefault(bucket, [])):
                source[c] = source_of[bucket][found]
                continue
            source[c] = len(worlds)
            source_of[bucket].append(len(worlds))
            world = cfg.world.build()
            world.reset(seed=streams[c].world)
            worlds.append(world)
            timers.append(cfg.timer.build(world, streams[c].timer))
        if len({w.n_sensors for w in worlds}) != 1:
            raise ValueError("runs trained together must sense worlds of one number of sensors")
        # every world stepped in one call, and (GP timers) every agent's interval
        # perceived in one call: the same frames and perceived intervals as one by one
        n_frames = columns.per_config([getattr(cfg.timer, "n_frames", 0) for cfg in configs])
        gp = batch_gp_timers(timers, source, n_frames) if share else None
        return cls(None, source, timers, gp, batch_worlds(worlds))

    def record_tick(self, ep: _Episodes, recorder: FrameRecorder, duration_s: float) -> None:
        """Advance the active agents' worlds by one tick and record their frames."""
        acting = np.flatnonzero(ep.active)
        recording = (ep.phase[acting] == Phase.TONE1) | (ep.phase[acting] == Phase.INTERVAL)
        frames, rows = self.advance(acting, duration_s, recording)
        recorder.record(acting, frames, rows, ep.phase)

    def advance(
        self,
        acting: Int64Array,
        duration_s: float,
        recording: NDArray[np.bool_] | None = None,
    ) -> tuple[FloatArray, IntArray]:
        """Step the worlds that any of ``acting`` reads: their frames [W, n, M] and the
        row of each acting agent's world. Of a world none of whose agents is
        ``recording`` [acting] (default: all are) only the last frame is read."""
        assert self.world_batch is not None
        src = self.source[acting]
        used = np.zeros(len(self.timers), dtype=bool)
        used[src] = True
        needed = np.flatnonzero(used)
        row = np.empty(len(self.timers), dtype=np.intp)
        row[needed] = np.arange(needed.size)
        read = None
        if recording is not None:
            read_by = np.zeros(len(self.timers), dtype=bool)
            read_by[src[recording]] = True
            read = read_by[needed]
        return self.world_batch.advance(needed, duration_s, read), row[src]

    def perceive_arrivals(
        self,
        ep: _Episodes,
        reached_tone2: NDArray[np.bool_],
        recorder: FrameRecorder,
        columns: _Columns,
        step_s: float,
    ) -> None:
        """The perceived interval (in steps) of the active agents that just heard their
        second tone, into ``ep.perceived_steps``."""
        arrived = np.flatnonzero(reached_tone2 & ep.active)
        if arrived.size:
            interval_s = (ep.interval[arrived] * step_s).astype(np.float64)
            perceived_s = self.perceive(arrived, interval_s, recorder, columns)
            ep.perceived_steps[arrived] = perceived_s / step_s

    def perceive(
        self,
        agents: Int64Array,
        interval_s: FloatArray,
        recorder: FrameRecorder,
        columns: _Columns,
    ) -> FloatArray:
        """The perceived intervals [s] of ``agents``, who just heard their second tone."""
        if self.shared_timers is not None:
            if len(self.shared_timers) == 1:
                return self.shared_timers[0].perceive(interval_s, None)
            out = np.empty(agents.size)
            of = columns.config[agents]
            for i in np.unique(of):
                rows = np.flatnonzero(of == i)
                out[rows] = self.shared_timers[int(i)].perceive(interval_s[rows], None)
            return out
        if self.gp_timers is not None:
            return self.gp_timers.perceive(agents, recorder.buffer, recorder.count)
        return np.array(
            [
                self.timers[self.source[k]].perceive(
                    interval_s[i : i + 1], [recorder.buffer[k, : recorder.count[k]].copy()]
                )[0]
                for i, k in enumerate(agents)
            ]
        )

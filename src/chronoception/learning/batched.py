"""K independent agents trained at once: the vectorised twin of :mod:`.agent`.

Every agent takes one step per tick, so the arrays hold K agents in possibly different
phases of their own episodes. The arithmetic is the reference's, element for element and
in the same order, and each agent reads its own random streams (``learning.rng``) in the
reference's order, so the tables equal K runs of
:func:`~chronoception.learning.agent.train_one_agent` bit for bit (tested).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from chronoception.learning.agent import N_ACTIONS
from chronoception.learning.config import TrainingConfig
from chronoception.learning.features import StatePresentation
from chronoception.learning.kernels import linear_q, td_update
from chronoception.learning.result import (
    TrainingResult,
    empty_td_table,
    episode_table,
    td_table,
)
from chronoception.learning.rng import AgentStreams, agent_streams
from chronoception.learning.timers import BatchedGPTimer, Timer, batch_gp_timers
from chronoception.tasks.interval_timing import Phase, sample_interval, transition
from chronoception.worlds import World
from chronoception.worlds.batch import WorldBatch, batch_worlds

from ..arrays import FloatArray, Int64Array

__all__ = ["train_batched"]


_BLOCK = 512  # numbers drawn per refill of an agent's buffer


class _Uniforms:
    """Per-agent buffers of uniforms, drawn in blocks (same numbers as single draws)."""

    def __init__(self, generators: list[np.random.Generator], per_draw: int) -> None:
        self.generators = generators
        self.per_draw = per_draw
        self.buffer = np.empty((len(generators), _BLOCK, per_draw))
        self.position = np.full(len(generators), _BLOCK, dtype=np.int64)

    def take(self, agents: Int64Array) -> FloatArray:
        """The next ``per_draw`` uniforms of each of ``agents`` [n] -> [n, per_draw]."""
        for k in agents[self.position[agents] == _BLOCK]:
            self.buffer[k] = self.generators[k].random((_BLOCK, self.per_draw))
            self.position[k] = 0
        rows = self.buffer[agents, self.position[agents]]
        self.position[agents] += 1
        return rows


class _LockstepUniforms:
    """Uniforms for streams that every agent reads once per tick (the policy stream)."""

    def __init__(self, generators: list[np.random.Generator], per_draw: int) -> None:
        self.generators = generators
        self.buffer = np.empty((_BLOCK, len(generators), per_draw))
        self.position = _BLOCK

    def take(self) -> FloatArray:
        """The next uniforms of every agent, [K, per_draw]."""
        if self.position == _BLOCK:
            for k, generator in enumerate(self.generators):
                self.buffer[:, k] = generator.random(self.buffer[:, k].shape)
            self.position = 0
        rows: FloatArray = self.buffer[self.position]
        self.position += 1
        return rows


@dataclass
class _Episodes:
    """Every agent's current episode, one row per agent (agents may be in different phases)."""

    phase: Int64Array
    counter: Int64Array
    interval: Int64Array
    long_ok: NDArray[np.bool_]
    short_ok: NDArray[np.bool_]
    perceived_steps: FloatArray
    features: FloatArray
    episode: Int64Array
    step: Int64Array
    epsilon_at_start: FloatArray
    choice: Int64Array
    active: NDArray[np.bool_]

    @classmethod
    def empty(cls, n_agents: int, n_features: int) -> _Episodes:
        return cls(
            phase=np.zeros(n_agents, dtype=np.int64),
            counter=np.zeros(n_agents, dtype=np.int64),
            interval=np.zeros(n_agents, dtype=np.int64),
            long_ok=np.zeros(n_agents, dtype=bool),
            short_ok=np.zeros(n_agents, dtype=bool),
            perceived_steps=np.full(n_agents, np.nan),
            features=np.zeros((n_agents, n_features)),
            episode=np.zeros(n_agents, dtype=np.int64),
            step=np.zeros(n_agents, dtype=np.int64),
            epsilon_at_start=np.zeros(n_agents),
            choice=np.full(n_agents, -1, dtype=np.int64),
            active=np.ones(n_agents, dtype=bool),
        )


class _FrameRecorder:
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

    def record(self, acting: Int64Array, frames: FloatArray, phase: Int64Array) -> None:
        """Append the new ``frames`` [A, n, M] of ``acting`` agents between their tones."""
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
            at = self.count[recording][:, None] + np.arange(n_new)
            self.buffer[recording[:, None], at] = frames[collecting]
            self.count[recording] += n_new
            self.started[recording] = True
        if n_new:
            self.last_frame[acting] = frames[:, -1]
            self.has_last[acting] = True


@dataclass
class _Timing:
    """How the agents perceive intervals: one shared frame-free timer, or one per agent."""

    shared_timer: Timer | None
    timers: list[Timer]
    gp_timers: BatchedGPTimer | None
    world_batch: WorldBatch | None

    @classmethod
    def build(cls, config: TrainingConfig, streams: list[AgentStreams]) -> _Timing:
        worlds: list[World] = []
        timers: list[Timer] = []
        if not config.timer.needs_frames:
            return cls(config.timer.build(None, streams[0].timer), timers, None, None)
        for s in streams:
            world = config.world.build()
            world.reset(seed=s.world)
            worlds.append(world)
            timers.append(config.timer.build(world, s.timer))
        # every agent's world stepped in one call, and (GP timers) every agent's interval
        # perceived in one call: the same frames and perceived intervals as one by one
        return cls(None, timers, batch_gp_timers(timers), batch_worlds(worlds))

    def perceive(
        self, agents: Int64Array, interval_s: FloatArray, recorder: _FrameRecorder
    ) -> FloatArray:
        """The perceived intervals [s] of ``agents``, who just heard their second tone."""
        if self.shared_timer is not None:
            return self.shared_timer.perceive(interval_s, None)
        if self.gp_timers is not None:
            return self.gp_timers.perceive(agents, recorder.buffer, recorder.count)
        return np.array(
            [
                self.timers[k].perceive(
                    interval_s[i : i + 1], [recorder.buffer[k, : recorder.count[k]].copy()]
                )[0]
                for i, k in enumerate(agents)
            ]
        )


class _StateFeatures:
    """x(s) of every agent's state (eq. (5)), computed only where it can differ.

    x(s) is the same in every Init, Tone-1 and Interval state (features.py); only Tone-2
    states depend on the perceived interval.
    """

    def __init__(self, presentation: StatePresentation) -> None:
        self.presentation = presentation
        self.constant = presentation.features(
            np.array([Phase.INIT, Phase.TONE1, Phase.INTERVAL, Phase.INTERVAL]),
            np.zeros(4, dtype=np.int64),
            np.full(4, np.nan),
        )

    def __call__(
        self,
        phase: Int64Array,
        counter: Int64Array,
        perceived: FloatArray,
        needed: NDArray[np.bool_],
    ) -> FloatArray:
        # Rows not ``needed`` (after a terminal transition, x(s') is never used) are left
        # at a constant; needed Tone-2 rows are computed exactly as the reference does.
        x = self.constant[np.minimum(phase, Phase.INTERVAL)]
        tone2 = np.flatnonzero((phase == Phase.TONE2) & needed)
        if tone2.size:
            x[tone2] = self.presentation.features(phase[tone2], counter[tone2], perceived[tone2])
        return x


def train_batched(
    config: TrainingConfig, progress: Callable[[int], None] | None = None
) -> TrainingResult:
    """Train ``config.n_agents`` agents side by side.

    Parameters
    ----------
    config
        The run.
    progress
        Called with the number of episodes completed since the last call (all agents).
    """
    task, hp = config.task, config.agent
    n_agents, n_episodes = config.n_agents, config.n_episodes
    presentation = StatePresentation(config.representation.build())
    n_features = presentation.n_features
    all_agents = np.arange(n_agents)
    streams = [agent_streams(config.seed, k) for k in range(n_agents)]
    timing = _Timing.build(config, streams)

    weights = np.stack(
        [
            s.init.uniform(hp.weight_low, hp.weight_high, size=(N_ACTIONS, n_features))
            for s in streams
        ]
    )
    traces = np.zeros_like(weights)
    final_weights = np.empty_like(weights)
    no_cut = np.zeros(n_agents, dtype=bool)
    epsilon = hp.epsilon_start  # the same for every agent: all step once per tick
    trace_decay = hp.gamma * hp.eta
    policy_uniforms = _LockstepUniforms([s.policy for s in streams], 2)
    task_uniforms = _Uniforms([s.task for s in streams], 2)

    features_of = _StateFeatures(presentation)

    ep = _Episodes.empty(n_agents, n_features)
    world_batch = timing.world_batch
    recorder = _FrameRecorder(n_agents, world_batch.n_sensors if world_batch is not None else 0)

    def start_episodes(agents: Int64Array) -> None:
        u = task_uniforms.take(agents)
        iv, lo, so = sample_interval(u[:, 0], u[:, 1], task)
        ep.interval[agents], ep.long_ok[agents], ep.short_ok[agents] = iv, lo, so
        ep.phase[agents], ep.counter[agents], ep.step[agents] = Phase.INIT, 0, 0
        ep.choice[agents] = -1
        ep.perceived_steps[agents] = np.nan
        traces[agents] = 0.0
        ep.features[agents] = features_of.constant[Phase.INIT]
        ep.epsilon_at_start[agents] = epsilon
        recorder.restart(agents)

    episode_parts: list[tuple[NDArray[np.generic], ...]] = []
    td_parts: list[tuple[NDArray[np.generic], ...]] = []
    start_episodes(all_agents)
    while ep.active.any():
        q_values = linear_q(weights, ep.features)  # eq. (5)
        u = policy_uniforms.take()
        greedy = np.argmax(q_values, axis=1)
        action = np.where(u[:, 0] < epsilon, (u[:, 1] * N_ACTIONS).astype(np.int64), greedy)

        if world_batch is not None:
            acting = np.flatnonzero(ep.active)
            recorder.record(acting, world_batch.advance(acting, task.step_s), ep.phase)

        out = transition(ep.phase, ep.counter, ep.interval, ep.long_ok, ep.short_ok, action, task)
        arrived = np.flatnonzero(out.reached_tone2 & ep.active)
        if arrived.size:
            interval_s = (ep.interval[arrived] * task.step_s).astype(np.float64)
            perceived_s = timing.perceive(arrived, interval_s, recorder)
            ep.perceived_steps[arrived] = perceived_s / task.step_s
        ep.step += 1
        truncated = ~out.terminated & (ep.step == task.max_episode_steps)
        next_features = features_of(out.phase, out.counter, ep.perceived_steps, ~out.terminated)

        next_max = np.where(out.terminated, 0.0, np.max(linear_q(weights, next_features), axis=1))
        q_taken = q_values[all_agents, action]
        td_error = out.reward + hp.gamma * next_max - q_taken  # eq. (6)
        # e <- gamma eta e + x, w <- w + alpha delta e (eq. (6)); Watkins: cut after exploring.
        cut = (q_taken != q_values[all_agents, greedy]) if hp.watkins else no_cut
        td_update(weights, traces, ep.features, action, hp.alpha * td_error, trace_decay, cut)
        epsilon *= hp.epsilon_decay

        if config.record_td_errors:
            acting = all_agents if ep.active.all() else np.flatnonzero(ep.active)
            td_parts.append(_td_rows(ep, acting, td_error))
        ep.choice = np.where(out.choice >= 0, out.choice, ep.choice)
        ended = np.flatnonzero((out.terminated | truncated) & ep.active)
        if ended.size:
            episode_parts.append(_ended_rows(ep, ended, out.points, task.step_s))
            if progress is not None:
                progress(int(ended.size))
            ep.episode[ended] += 1
            finished = ended[ep.episode[ended] == n_episodes]
            final_weights[finished] = weights[finished]
            ep.active[finished] = False
        continuing = ~(out.terminated | truncated)
        ep.phase = np.where(continuing, out.phase, ep.phase)
        ep.counter = np.where(continuing, out.counter, ep.counter)
        ep.features = np.where(continuing[:, None], next_features, ep.features)
        restart = np.flatnonzero(~continuing & ep.active)
        if restart.size:
            start_episodes(restart)

    return TrainingResult(
        episodes=_episode_table(episode_parts),
        td_errors=_td_table(td_parts),
        weights=final_weights,
    )


def _td_rows(
    ep: _Episodes, acting: Int64Array, td_error: FloatArray
) -> tuple[NDArray[np.generic], ...]:
    """The TD-error-table rows of this tick's ``acting`` agents (compact dtypes)."""
    return (
        acting.astype(np.int32),
        ep.episode[acting].astype(np.int32),
        (ep.step[acting] - 1).astype(np.int16),
        td_error[acting],
        ep.phase[acting].astype(np.int8),
    )


def _ended_rows(
    ep: _Episodes, ended: Int64Array, points: Int64Array, step_s: float
) -> tuple[NDArray[np.generic], ...]:
    """The episode-table rows of the ``ended`` agents' episodes (columns as in the table)."""
    return (
        ended,
        ep.episode[ended],
        ep.interval[ended] * step_s,
        ep.perceived_steps[ended] * step_s,
        ep.choice[ended],
        points[ended],
        ep.epsilon_at_start[ended],
        ep.step[ended],
    )


def _episode_table(parts: list[tuple[NDArray[np.generic], ...]]) -> dict[str, NDArray[np.generic]]:
    cols = [np.concatenate(c) for c in zip(*parts, strict=True)]
    order = np.lexsort((cols[1], cols[0]))  # agent-major, then episode
    return episode_table(*(c[order] for c in cols))


def _td_table(parts: list[tuple[NDArray[np.generic], ...]]) -> dict[str, NDArray[np.generic]]:
    if not parts:
        return empty_td_table()
    agent, episode, step, td_error, phase = (np.concatenate(c) for c in zip(*parts, strict=True))
    order = np.argsort(agent, kind="stable")  # ticks are in time order within each agent
    return td_table(agent[order], episode[order], step[order], td_error[order], phase[order])

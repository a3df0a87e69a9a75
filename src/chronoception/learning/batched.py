"""K independent agents trained at once: the vectorised twin of :mod:`.agent`.

Every agent takes one step per tick, so the arrays hold K agents in possibly different
phases of their own episodes. The arithmetic is the reference's, element for element and
in the same order, and each agent reads its own random streams (``learning.rng``) in the
reference's order, so the tables equal K runs of
:func:`~chronoception.learning.agent.train_one_agent` bit for bit (tested).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from chronoception.learning.agent import N_ACTIONS
from chronoception.learning.config import TrainingConfig
from chronoception.learning.features import StatePresentation
from chronoception.learning.kernels import linear_q, td_update
from chronoception.learning.result import TrainingResult, choice_names, phase_names
from chronoception.learning.rng import agent_streams
from chronoception.learning.timers import Timer, batch_gp_timers
from chronoception.tasks.interval_timing import Phase, sample_interval, transition
from chronoception.worlds import World
from chronoception.worlds.batch import batch_worlds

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

    worlds: list[World] = []
    timers: list[Timer] = []
    if config.timer.needs_frames:
        for s in streams:
            world = config.world.build()
            world.reset(seed=s.world)
            worlds.append(world)
            timers.append(config.timer.build(world, s.timer))
        shared_timer = None
    else:
        shared_timer = config.timer.build(None, streams[0].timer)
    # every agent's world stepped in one call, and (GP timers) every agent's interval
    # perceived in one call: the same frames and perceived intervals as one by one
    world_batch = batch_worlds(worlds) if worlds else None
    gp_timers = batch_gp_timers(timers)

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

    # x(s) is the same in every Init, Tone-1 and Interval state (features.py); only
    # Tone-2 states depend on the perceived interval.
    constant_features = presentation.features(
        np.array([Phase.INIT, Phase.TONE1, Phase.INTERVAL, Phase.INTERVAL]),
        np.zeros(4, dtype=np.int64),
        np.full(4, np.nan),
    )

    def features_of(
        phase: Int64Array, counter: Int64Array, perceived: FloatArray, needed: NDArray[np.bool_]
    ) -> FloatArray:
        # Rows not ``needed`` (after a terminal transition, x(s') is never used) are left
        # at a constant; needed Tone-2 rows are computed exactly as the reference does.
        x = constant_features[np.minimum(phase, Phase.INTERVAL)]
        tone2 = np.flatnonzero((phase == Phase.TONE2) & needed)
        if tone2.size:
            x[tone2] = presentation.features(phase[tone2], counter[tone2], perceived[tone2])
        return x

    # Per-agent episode state.
    phase = np.zeros(n_agents, dtype=np.int64)
    counter = np.zeros(n_agents, dtype=np.int64)
    interval = np.zeros(n_agents, dtype=np.int64)
    long_ok = np.zeros(n_agents, dtype=bool)
    short_ok = np.zeros(n_agents, dtype=bool)
    perceived_steps = np.full(n_agents, np.nan)
    features = np.zeros((n_agents, n_features))
    episode = np.zeros(n_agents, dtype=np.int64)
    step = np.zeros(n_agents, dtype=np.int64)
    epsilon_at_start = np.zeros(n_agents)
    choice = np.full(n_agents, -1, dtype=np.int64)
    active = np.ones(n_agents, dtype=bool)
    # the frames each agent recorded from its first tone on: row k's first
    # ``frame_count[k]`` frames (with the last frame before the first tone in front)
    n_sensors = world_batch.n_sensors if world_batch is not None else 0
    frame_buffer = np.zeros((n_agents, 64, n_sensors))
    frame_count = np.zeros(n_agents, dtype=np.int64)
    started = np.zeros(n_agents, dtype=bool)  # recorded at least one tick this episode
    last_frame = np.zeros((n_agents, n_sensors))
    has_last = np.zeros(n_agents, dtype=bool)

    def start_episodes(agents: Int64Array) -> None:
        u = task_uniforms.take(agents)
        iv, lo, so = sample_interval(u[:, 0], u[:, 1], task)
        interval[agents], long_ok[agents], short_ok[agents] = iv, lo, so
        phase[agents], counter[agents], step[agents], choice[agents] = Phase.INIT, 0, 0, -1
        perceived_steps[agents] = np.nan
        traces[agents] = 0.0
        features[agents] = constant_features[Phase.INIT]
        epsilon_at_start[agents] = epsilon
        frame_count[agents] = 0
        started[agents] = False

    episode_parts: list[tuple[NDArray[np.generic], ...]] = []
    td_parts: list[tuple[NDArray[np.generic], ...]] = []
    start_episodes(all_agents)
    while active.any():
        q_values = linear_q(weights, features)  # eq. (5)
        u = policy_uniforms.take()
        greedy = np.argmax(q_values, axis=1)
        action = np.where(u[:, 0] < epsilon, (u[:, 1] * N_ACTIONS).astype(np.int64), greedy)

        if world_batch is not None:
            acting = np.flatnonzero(active)
            frames = world_batch.advance(acting, task.step_s)  # [A, n, M]
            n_new = frames.shape[1]
            collecting = (phase[acting] == Phase.TONE1) | (phase[acting] == Phase.INTERVAL)
            recording = acting[collecting]
            if recording.size:
                first = recording[~started[recording] & has_last[recording]]
                frame_buffer[first, 0] = last_frame[first]
                frame_count[first] = 1
                needed = int(frame_count[recording].max()) + n_new
                if needed > frame_buffer.shape[1]:
                    grown = np.zeros((n_agents, 2 * needed, n_sensors))
                    grown[:, : frame_buffer.shape[1]] = frame_buffer
                    frame_buffer = grown
                at = frame_count[recording][:, None] + np.arange(n_new)
                frame_buffer[recording[:, None], at] = frames[collecting]
                frame_count[recording] += n_new
                started[recording] = True
            if n_new:
                last_frame[acting] = frames[:, -1]
                has_last[acting] = True

        out = transition(phase, counter, interval, long_ok, short_ok, action, task)
        arrived = np.flatnonzero(out.reached_tone2 & active)
        if arrived.size:
            interval_s = (interval[arrived] * task.step_s).astype(np.float64)
            if shared_timer is not None:
                perceived_s = shared_timer.perceive(interval_s, None)
            elif gp_timers is not None:
                perceived_s = gp_timers.perceive(arrived, frame_buffer, frame_count)
            else:
                perceived_s = np.array(
                    [
                        timers[k].perceive(
                            interval_s[i : i + 1], [frame_buffer[k, : frame_count[k]].copy()]
                        )[0]
                        for i, k in enumerate(arrived)
                    ]
                )
            perceived_steps[arrived] = perceived_s / task.step_s
        step += 1
        truncated = ~out.terminated & (step == task.max_episode_steps)
        next_features = features_of(out.phase, out.counter, perceived_steps, ~out.terminated)

        next_max = np.where(out.terminated, 0.0, np.max(linear_q(weights, next_features), axis=1))
        q_taken = q_values[all_agents, action]
        td_error = out.reward + hp.gamma * next_max - q_taken  # eq. (6)
        # e <- gamma eta e + x, w <- w + alpha delta e (eq. (6)); Watkins: cut after exploring.
        cut = (q_taken != q_values[all_agents, greedy]) if hp.watkins else no_cut
        td_update(weights, traces, features, action, hp.alpha * td_error, trace_decay, cut)
        epsilon *= hp.epsilon_decay

        if config.record_td_errors:
            acting = all_agents if active.all() else np.flatnonzero(active)
            td_parts.append(
                (
                    acting.astype(np.int32),
                    episode[acting].astype(np.int32),
                    (step[acting] - 1).astype(np.int16),
                    td_error[acting],
                    phase[acting].astype(np.int8),
                )
            )
        choice = np.where(out.choice >= 0, out.choice, choice)
        ended = np.flatnonzero((out.terminated | truncated) & active)
        if ended.size:
            episode_parts.append(
                (
                    ended,
                    episode[ended],
                    interval[ended] * task.step_s,
                    perceived_steps[ended] * task.step_s,
                    choice[ended],
                    out.points[ended],
                    epsilon_at_start[ended],
                    step[ended],
                )
            )
            if progress is not None:
                progress(int(ended.size))
            episode[ended] += 1
            finished = ended[episode[ended] == n_episodes]
            final_weights[finished] = weights[finished]
            active[finished] = False
        continuing = ~(out.terminated | truncated)
        phase = np.where(continuing, out.phase, phase)
        counter = np.where(continuing, out.counter, counter)
        features = np.where(continuing[:, None], next_features, features)
        restart = np.flatnonzero(~continuing & active)
        if restart.size:
            start_episodes(restart)

    return TrainingResult(
        episodes=_episode_table(episode_parts),
        td_errors=_td_table(td_parts),
        weights=final_weights,
    )


def _episode_table(parts: list[tuple[NDArray[np.generic], ...]]) -> dict[str, NDArray[np.generic]]:
    cols = [np.concatenate(c) for c in zip(*parts, strict=True)]
    order = np.lexsort((cols[1], cols[0]))  # agent-major, then episode
    agent, episode, interval_s, perceived_s, choice, points, epsilon, n_steps = (
        c[order] for c in cols
    )
    return {
        "agent": agent.astype(np.int64),
        "episode": episode.astype(np.int64),
        "interval_s": interval_s.astype(np.float64),
        "perceived_interval_s": perceived_s.astype(np.float64),
        "choice": choice_names(choice.astype(np.int64)),
        "points": points.astype(np.int64),
        "epsilon": epsilon.astype(np.float64),
        "n_steps": n_steps.astype(np.int64),
    }


def _td_table(parts: list[tuple[NDArray[np.generic], ...]]) -> dict[str, NDArray[np.generic]]:
    if not parts:
        return {
            "agent": np.zeros(0, dtype=np.int64),
            "episode": np.zeros(0, dtype=np.int64),
            "step": np.zeros(0, dtype=np.int64),
            "td_error": np.zeros(0, dtype=np.float64),
            "state": np.zeros(0, dtype="<U8"),
        }
    agent, episode, step, td_error, phase = (np.concatenate(c) for c in zip(*parts, strict=True))
    order = np.argsort(agent, kind="stable")  # ticks are in time order within each agent
    return {
        "agent": agent[order].astype(np.int64),
        "episode": episode[order].astype(np.int64),
        "step": step[order].astype(np.int64),
        "td_error": td_error[order],
        "state": phase_names(phase[order].astype(np.int64)),
    }

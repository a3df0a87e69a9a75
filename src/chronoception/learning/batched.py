"""K independent agents trained at once: the vectorised twin of :mod:`.agent`.

Every agent takes one step per tick, so the arrays hold K agents in possibly different
phases of their own episodes. The arithmetic is the reference's, element for element and
in the same order, and each agent reads its own random streams (``learning.rng``) in the
reference's order, so the tables equal K runs of
:func:`~chronoception.learning.agent.train_one_agent` bit for bit (tested).

:func:`train_batched_many` trains the agents of several runs in one batch (each run's
tables as if trained alone, bit for bit): runs that differ only in what a grid varies
(N, the representation, the boundary treatment) then share one loop, and GP-timer
agents whose worlds and calibrations are the same share one world and one calibration.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chronoception.learning.agent import N_ACTIONS
from chronoception.learning.config import AgentConfig, TrainingConfig, first_match, same_config
from chronoception.learning.features import StatePresentation
from chronoception.learning.kernels import linear_q, td_update
from chronoception.learning.perceiving import AgentTiming, FrameRecorder
from chronoception.learning.result import (
    TrainingResult,
    empty_td_table,
    episode_table,
    td_table,
)
from chronoception.learning.rng import AgentStreams, agent_streams
from chronoception.tasks.interval_timing import Phase, sample_interval, transition

from ..arrays import FloatArray, Int64Array, IntArray

__all__ = ["train_batched", "train_batched_many"]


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

    def finish(
        self, ended: Int64Array, n_episodes: Int64Array, weights: FloatArray, final: FloatArray
    ) -> None:
        """Count the ``ended`` agents' episodes; an agent that has run all of its
        ``n_episodes`` keeps its weights in ``final`` and stops."""
        self.episode[ended] += 1
        finished = ended[self.episode[ended] == n_episodes[ended]]
        final[finished] = weights[finished]
        self.active[finished] = False

    def carry(
        self,
        continuing: NDArray[np.bool_],
        phase: Int64Array,
        counter: Int64Array,
        features: FloatArray,
    ) -> None:
        """The next state of the agents whose episode goes on."""
        self.phase = np.where(continuing, phase, self.phase)
        self.counter = np.where(continuing, counter, self.counter)
        self.features = np.where(continuing[:, None], features, self.features)


#: which agents of each run a batch trains: all (None), the same for every run, or one
#: sequence per run
RunAgents = Sequence[int] | Sequence[Sequence[int]] | None


def _agents_of_run(agents: RunAgents, run: int, n_agents: int) -> Sequence[int]:
    """The agents of run ``run`` (of ``n_agents``) that ``agents`` selects."""
    if agents is None:
        return range(n_agents)
    if len(agents) and not isinstance(agents[0], (int, np.integer)):
        return typing.cast(Sequence[Sequence[int]], agents)[run]
    return typing.cast(Sequence[int], agents)


@dataclass(frozen=True)
class _Columns:
    """The agents trained side by side: column c is agent ``agent[c]`` of ``configs[config[c]]``
    (config-major, agents in the order given within a config)."""

    configs: list[TrainingConfig]
    config: Int64Array
    agent: Int64Array

    @classmethod
    def of(cls, configs: Sequence[TrainingConfig], agents: RunAgents) -> _Columns:
        config, agent = [], []
        for i, cfg in enumerate(configs):
            ks = _agents_of_run(agents, i, cfg.n_agents)
            for k in ks:
                if not 0 <= k < cfg.n_agents:
                    raise ValueError(f"agent {k} is not one of the {cfg.n_agents} agents of a run")
                config.append(i)
                agent.append(int(k))
        return cls(list(configs), np.array(config, dtype=np.int64), np.array(agent, dtype=np.int64))

    def pairs(self) -> list[tuple[int, int]]:
        """(run, agent index) of every column."""
        return list(zip(self.config.tolist(), self.agent.tolist(), strict=True))

    def per_config(self, values: Sequence[Any]) -> NDArray[Any]:
        """``values[i]`` (one per config) at every column."""
        return np.asarray(values)[self.config]


class _StateFeatures:
    """x(s) of every agent's state (eq. (5)), computed only where it can differ.

    x(s) is the same in every Init, Tone-1 and Interval state (features.py); only Tone-2
    states depend on the perceived interval. Agent k presents states with
    ``presentations[group[k]]``.
    """

    def __init__(self, presentations: Sequence[StatePresentation], group: IntArray) -> None:
        self.presentations = list(presentations)
        self.group = group
        states = (
            np.array([Phase.INIT, Phase.TONE1, Phase.INTERVAL, Phase.INTERVAL]),
            np.zeros(4, dtype=np.int64),
            np.full(4, np.nan),
        )
        self.widths = [int(p.n_features) for p in self.presentations]
        # [G, 4, D]: presentations with fewer features padded with zeros
        self.table = np.zeros((len(self.presentations), 4, max(self.widths)))
        for g, p in enumerate(self.presentations):
            self.table[g, :, : self.widths[g]] = p.features(*states)

    @classmethod
    def of(cls, configs: Sequence[TrainingConfig], columns: _Columns) -> _StateFeatures:
        """The features of every column's run: one presentation per distinct
        representation."""
        distinct: list[object] = []
        representation_of = [first_match(distinct, cfg.representation) for cfg in configs]
        presentations = [
            StatePresentation(configs[representation_of.index(g)].representation.build())
            for g in range(len(distinct))
        ]
        return cls(presentations, np.asarray(representation_of, dtype=np.intp)[columns.config])

    @property
    def n_features(self) -> int:
        """D of the widest representation (the others' rows are padded with zeros)."""
        return int(self.table.shape[2])

    def width(self) -> Int64Array:
        """D of every column's own representation."""
        return np.asarray(self.widths, dtype=np.int64)[self.group]

    def constant(self, agents: Int64Array, phase: int) -> FloatArray:
        """x(s) of ``agents`` in a phase before the second tone, [A, D]."""
        out: FloatArray = self.table[self.group[agents], phase]
        return out

    def __call__(
        self,
        phase: Int64Array,
        counter: Int64Array,
        perceived: FloatArray,
        needed: NDArray[np.bool_],
    ) -> FloatArray:
        # Rows not ``needed`` (after a terminal transition, x(s') is never used) are left
        # at a constant; needed Tone-2 rows are computed exactly as the reference does.
        x: FloatArray = self.table[self.group, np.minimum(phase, Phase.INTERVAL)]
        tone2 = np.flatnonzero((phase == Phase.TONE2) & needed)
        if tone2.size:
            if len(self.presentations) == 1:
                x[tone2] = self.presentations[0].features(
                    phase[tone2], counter[tone2], perceived[tone2]
                )
                return x
            of = self.group[tone2]
            for g in np.unique(of):
                rows = tone2[of == g]
                x[rows, : self.widths[int(g)]] = self.presentations[int(g)].features(
                    phase[rows], counter[rows], perceived[rows]
                )
        return x


class _Learners:
    """The linear Q-learners of every column, by stretches of consecutive columns whose
    representations have one feature count D (columns are config-major): each stretch's
    Q-values and updates are the compiled kernels on its own [n, A, D] weights (views of
    the zero-padded arrays), so every agent's arithmetic is that of its run alone."""

    def __init__(self, width: Int64Array, n_features: int) -> None:
        cut = np.flatnonzero(np.diff(width)) + 1
        starts = [0, *cut.tolist()]
        ends = [*cut.tolist(), int(width.size)]
        self.stretches = [(a, b, int(width[a])) for a, b in zip(starts, ends, strict=True)]
        self.whole = len(self.stretches) == 1 and self.stretches[0][2] == n_features

    def q(self, weights: FloatArray, features: FloatArray) -> FloatArray:
        """Q(s, a) of every column, [K, A] (eq. (5))."""
        if self.whole:
            return linear_q(weights, features)
        out = np.empty(weights.shape[:2])
        for a, b, d in self.stretches:
            out[a:b] = linear_q(weights[a:b, :, :d], features[a:b, :d])
        return out

    def update(
        self,
        weights: FloatArray,
        traces: FloatArray,
        features: FloatArray,
        action: Int64Array,
        step_size: FloatArray,
        trace_decay: float,
        cut: NDArray[np.bool_],
    ) -> None:
        """:func:`~chronoception.learning.kernels.td_update` of every column, in place."""
        if self.whole:
            td_update(weights, traces, features, action, step_size, trace_decay, cut)
            return
        for a, b, d in self.stretches:
            td_update(
                weights[a:b, :, :d],
                traces[a:b, :, :d],
                features[a:b, :d],
                action[a:b],
                step_size[a:b],
                trace_decay,
                cut[a:b],
            )


def _check_together(configs: Sequence[TrainingConfig]) -> None:
    """Runs trained side by side share one clock: one learner, one task but for the
    boundary treatment (which only changes the interval draws)."""
    first = configs[0]
    plain = dataclasses.replace(first.task, boundary_interval="both")
    for cfg in configs[1:]:
        if not same_config(cfg.agent, first.agent):
            raise ValueError("runs trained together must have the same learner (AgentConfig)")
        if not same_config(dataclasses.replace(cfg.task, boundary_interval="both"), plain):
            raise ValueError(
                "runs trained together must have the same task but for boundary_interval"
            )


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
    return train_batched_many([config], progress=progress)[0]


def train_batched_many(
    configs: Sequence[TrainingConfig],
    agents: RunAgents = None,
    progress: Callable[[int], None] | None = None,
) -> list[TrainingResult]:
    """Train the agents of several runs side by side, in one batch.

    Result i equals ``train_batched(configs[i])`` (restricted to ``agents``) bit for
    bit: every agent keeps its own streams and arithmetic. Runs that differ in the
    representation (its feature count too), the number of frames N, the world, the GP
    calibration recipe, the task's ``boundary_interval``, the episode count or the seed
    can train together;
    GP-timer agents of different runs whose worlds and calibrations are the same (same
    seed, agent index, world and calibration recipe) share one world and one
    calibration, which is what makes a grid of such runs cheap (``chronoception fit``).

    Parameters
    ----------
    configs
        The runs: one learner (``AgentConfig``), one task but for ``boundary_interval``,
        all timers reading frames (worlds of one sensor count) or none.
    agents
        Which agents of every run to train: default all of each run's; one sequence of
        agent indices for every run; or one sequence per run (e.g. ``[[0, 1, 2], [0]]``).
    progress
        Called with the number of episodes completed since the last call (all agents).

    Returns
    -------
    list of TrainingResult
        One per run, its agents in the order given by ``agents``.
    """
    if not configs:
        raise ValueError("'configs' must hold at least one TrainingConfig")
    _check_together(configs)
    columns = _Columns.of(configs, agents)
    task, hp = configs[0].task, configs[0].agent
    n_agents = columns.config.size
    tasks, task_of = _tasks_of(configs, columns)
    features_of = _StateFeatures.of(configs, columns)
    n_features = features_of.n_features
    n_episodes = columns.per_config([cfg.n_episodes for cfg in configs])
    record_td = columns.per_config([cfg.record_td_errors for cfg in configs]).astype(bool)
    all_agents = np.arange(n_agents)
    streams = [agent_streams(configs[int(i)].seed, int(k)) for i, k in columns.pairs()]
    timing = AgentTiming.build(columns, streams)

    widths = features_of.width()
    learners = _Learners(widths, n_features)
    weights = _initial_weights(streams, hp, widths, n_features)
    traces = np.zeros_like(weights)
    final_weights = np.empty_like(weights)
    no_cut = np.zeros(n_agents, dtype=bool)
    epsilon = hp.epsilon_start  # the same for every agent: all step once per tick
    trace_decay = hp.gamma * hp.eta
    policy_uniforms = _LockstepUniforms([s.policy for s in streams], 2)
    task_uniforms = _Uniforms([s.task for s in streams], 2)

    ep = _Episodes.empty(n_agents, n_features)
    world_batch = timing.world_batch
    recorder = FrameRecorder(n_agents, world_batch.n_sensors if world_batch is not None else 0)

    def start_episodes(agents: Int64Array) -> None:
        u = task_uniforms.take(agents)
        if len(tasks) == 1:
            drawn = sample_interval(u[:, 0], u[:, 1], task)
        else:
            drawn = _sample_by_task(u, task_of[agents], tasks)
        ep.interval[agents], ep.long_ok[agents], ep.short_ok[agents] = drawn
        ep.phase[agents], ep.counter[agents], ep.step[agents] = Phase.INIT, 0, 0
        ep.choice[agents] = -1
        ep.perceived_steps[agents] = np.nan
        traces[agents] = 0.0
        ep.features[agents] = features_of.constant(agents, Phase.INIT)
        ep.epsilon_at_start[agents] = epsilon
        recorder.restart(agents)

    episode_parts: list[tuple[NDArray[np.generic], ...]] = []
    td_parts: list[tuple[NDArray[np.generic], ...]] = []
    start_episodes(all_agents)
    while ep.active.any():
        q_values = learners.q(weights, ep.features)  # eq. (5)
        action, greedy = _epsilon_greedy(q_values, policy_uniforms.take(), epsilon)

        if world_batch is not None:
            timing.record_tick(ep, recorder, task.step_s)

        out = transition(ep.phase, ep.counter, ep.interval, ep.long_ok, ep.short_ok, action, task)
        timing.perceive_arrivals(ep, out.reached_tone2, recorder, columns, task.step_s)
        ep.step += 1
        truncated = ~out.terminated & (ep.step == task.max_episode_steps)
        next_features = features_of(out.phase, out.counter, ep.perceived_steps, ~out.terminated)

        next_max = np.where(out.terminated, 0.0, np.max(learners.q(weights, next_features), axis=1))
        q_taken = q_values[all_agents, action]
        td_error = out.reward + hp.gamma * next_max - q_taken  # eq. (6)
        # e <- gamma eta e + x, w <- w + alpha delta e (eq. (6)); Watkins: cut after exploring.
        cut = (q_taken != q_values[all_agents, greedy]) if hp.watkins else no_cut
        learners.update(weights, traces, ep.features, action, hp.alpha * td_error, trace_decay, cut)
        epsilon *= hp.epsilon_decay

        if record_td.any():
            td_parts.append(_td_rows(ep, ep.active & record_td, td_error))
        ep.choice = np.where(out.choice >= 0, out.choice, ep.choice)
        ended = np.flatnonzero((out.terminated | truncated) & ep.active)
        if ended.size:
            episode_parts.append(_ended_rows(ep, ended, out.points, task.step_s))
            if progress is not None:
                progress(int(ended.size))
            ep.finish(ended, n_episodes, weights, final_weights)
        continuing = ~(out.terminated | truncated)
        ep.carry(continuing, out.phase, out.counter, next_features)
        restart = np.flatnonzero(~continuing & ep.active)
        if restart.size:
            start_episodes(restart)

    return _split(columns, episode_parts, td_parts, final_weights, widths)


def _epsilon_greedy(
    q_values: FloatArray, u: FloatArray, epsilon: float
) -> tuple[Int64Array, Int64Array]:
    """Each agent's action (random with probability ``epsilon``: ``u[:, 0] < epsilon``,
    then action ``u[:, 1] * N_ACTIONS``) and its greedy action."""
    greedy = np.argmax(q_values, axis=1)
    action = np.where(u[:, 0] < epsilon, (u[:, 1] * N_ACTIONS).astype(np.int64), greedy)
    return action, greedy


def _tasks_of(
    configs: Sequence[TrainingConfig], columns: _Columns
) -> tuple[list[object], IntArray]:
    """The distinct tasks of the runs, and the index of every column's task among them."""
    tasks: list[object] = []
    task_of = np.array([first_match(tasks, cfg.task) for cfg in configs], dtype=np.intp)
    return tasks, task_of[columns.config]


def _initial_weights(
    streams: Sequence[AgentStreams], hp: AgentConfig, widths: Int64Array, n_features: int
) -> FloatArray:
    """Every agent's initial weights [K, actions, D], from its own ``init`` stream (agent
    k's over its own ``widths[k]`` features, the rest zeros)."""
    weights = np.zeros((len(streams), N_ACTIONS, n_features))
    for k, s in enumerate(streams):
        d = int(widths[k])
        weights[k, :, :d] = s.init.uniform(hp.weight_low, hp.weight_high, size=(N_ACTIONS, d))
    return weights


def _sample_by_task(
    u: FloatArray, task_of: IntArray, tasks: Sequence[object]
) -> tuple[Int64Array, NDArray[np.bool_], NDArray[np.bool_]]:
    """:func:`sample_interval` of each agent under its own run's task."""
    interval = np.empty(u.shape[0], dtype=np.int64)
    long_ok = np.empty(u.shape[0], dtype=bool)
    short_ok = np.empty(u.shape[0], dtype=bool)
    for t in np.unique(task_of):
        rows = np.flatnonzero(task_of == t)
        drawn = sample_interval(u[rows, 0], u[rows, 1], tasks[int(t)])  # type: ignore[arg-type]
        interval[rows], long_ok[rows], short_ok[rows] = drawn
    return interval, long_ok, short_ok


def _split(
    columns: _Columns,
    episode_parts: list[tuple[NDArray[np.generic], ...]],
    td_parts: list[tuple[NDArray[np.generic], ...]],
    final_weights: FloatArray,
    widths: Int64Array,
) -> list[TrainingResult]:
    """One :class:`TrainingResult` per run from the rows of every column (the weights
    over each run's own ``widths`` features)."""
    cols = [np.concatenate(c) for c in zip(*episode_parts, strict=True)]
    order = np.lexsort((cols[1], cols[0]))  # column-major (= run, then agent), then episode
    cols = [c[order] for c in cols]
    if td_parts:
        td = [np.concatenate(c) for c in zip(*td_parts, strict=True)]
        td_order = np.argsort(td[0], kind="stable")  # ticks are in time order per column
        td = [c[td_order] for c in td]
    n_runs = len(columns.configs)
    run_start = np.searchsorted(columns.config, np.arange(n_runs + 1))
    results = []
    for i in range(n_runs):
        lo, hi = int(run_start[i]), int(run_start[i + 1])
        a, b = np.searchsorted(cols[0], [lo, hi])
        rows = [c[a:b] for c in cols]
        rows[0] = columns.agent[rows[0]]
        tables = empty_td_table()
        if td_parts:
            ta, tb = np.searchsorted(td[0], [lo, hi])
            if tb > ta:
                part = [c[ta:tb] for c in td]
                part[0] = columns.agent[part[0]].astype(np.int32)
                tables = td_table(*part)
        d = int(widths[lo]) if hi > lo else final_weights.shape[2]
        weights = final_weights[lo:hi]
        if d < weights.shape[2]:
            weights = np.ascontiguousarray(weights[:, :, :d])
        results.append(
            TrainingResult(episodes=episode_table(*rows), td_errors=tables, weights=weights)
        )
    return results


def _td_rows(
    ep: _Episodes, keep: NDArray[np.bool_], td_error: FloatArray
) -> tuple[NDArray[np.generic], ...]:
    """The TD-error-table rows of this tick's agents in ``keep`` (compact dtypes)."""
    acting = np.arange(keep.size) if keep.all() else np.flatnonzero(keep)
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

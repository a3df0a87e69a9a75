"""Probe trials: trained agents, weights frozen and epsilon 0, tested at any interval.

As in the mouse experiment (Soares et al. 2016), where probe intervals off the trained
set are presented, an agent trained on the paper's task (0.3 s steps) is tested on
intervals of any length: the microstimulus time unit stays the task step (a perceived
``tau_hat`` seconds enters as ``tau_hat / step_s`` steps, as in training), and only the
interval between the tones changes. A probe needs only two things:

1. the agent's *perception* of the interval: its own timer (the same calibration as in
   training: the world is rebuilt from the agent's world stream and the timer calibrated
   on it first, exactly as :func:`~chronoception.learning.train` does), fed with the
   frames of a fresh stretch of its world lasting the probe interval;
2. its *greedy choice* at the second tone: ``argmax_a w_a^T x(Tone 2, tau_hat)`` with the
   final weights. Before the second tone the features are constant (``features.py``), so a
   trained agent's greedy policy there is a fixed Start, Wait, ..., Wait whatever the
   interval; :func:`reaches_second_tone` says whether it is (for probes longer than one
   task step, which pass through the Interval state).

Probe trials never change the weights and draw no policy randomness.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chronoception.learning.config import TrainingConfig, same_config
from chronoception.learning.features import StatePresentation
from chronoception.learning.kernels import linear_q
from chronoception.learning.rng import agent_streams
from chronoception.learning.timer_base import Timer
from chronoception.learning.timers import GPTimer, GPTimerConfig
from chronoception.perception import nearest_frames
from chronoception.perception.batch import BatchedMapEstimator
from chronoception.tasks.interval_timing import Action, Phase
from chronoception.worlds.base import World
from chronoception.worlds.batch import batch_worlds

from ..arrays import FloatArray, Int64Array, IntArray

__all__ = [
    "probe_choices",
    "probe_perceived_intervals",
    "probe_perceived_intervals_many",
    "reaches_second_tone",
]


#: World time between two probe trials of one agent (three task steps of Init and Tone 1).
PROBE_GAP_S = 0.9


def probe_perceived_intervals(
    config: TrainingConfig,
    intervals_s: ArrayLike,
    n_trials: int,
    gap_s: float = PROBE_GAP_S,
) -> FloatArray:
    """Perceived durations of probe intervals, by each agent's own timer.

    Parameters
    ----------
    config
        The training run whose agents are probed (seed, world, timing).
    intervals_s : array [I]
        Probe intervals in seconds (any positive values).
    n_trials
        Probe trials per agent and interval.
    gap_s
        World time that passes before each probe (its frames are discarded, except the
        last one, which is the frame at the first tone, as in training).

    Returns
    -------
    numpy.ndarray [K, I, n_trials]
        ``tau_hat`` in seconds. Trials are presented round-robin over the intervals.
        Depends only on the seed, the world and the timing - not on the representation or
        the learner - so one array serves every agent variant trained with them.
    """
    return probe_perceived_intervals_many([config], intervals_s, n_trials, gap_s)[0]


def probe_perceived_intervals_many(
    configs: Sequence[TrainingConfig],
    intervals_s: ArrayLike,
    n_trials: int,
    gap_s: float = PROBE_GAP_S,
) -> list[FloatArray]:
    """:func:`probe_perceived_intervals` of several runs, sharing what is the same.

    GP-timer agents of runs with the same seed, agent index, world and calibration recipe
    (runs that differ only in N, the representation or the task) see the same world
    stretches with the same calibration, so each such world is built, calibrated and
    stepped once, every agent's world in one batch (``worlds.batch``), and every
    recording of one length is perceived in one call for all runs and agents. Result i
    equals ``probe_perceived_intervals(configs[i], ...)`` bit for bit.
    """
    x = np.asarray(intervals_s, dtype=np.float64)
    if x.ndim != 1 or x.size == 0 or not np.all(np.isfinite(x) & (x > 0.0)):
        raise ValueError("'intervals_s' must be a non-empty 1-D array of positive seconds")
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, got {n_trials}")
    if not gap_s >= 0.0:
        raise ValueError(f"gap_s must be >= 0, got {gap_s}")
    outs = [np.empty((cfg.n_agents, x.size, n_trials)) for cfg in configs]
    shared = [
        i
        for i, cfg in enumerate(configs)
        if cfg.timer.needs_frames and isinstance(cfg.timer, GPTimerConfig)
    ]
    for cfg, out in zip(configs, outs, strict=True):
        if not cfg.timer.needs_frames:
            timer = cfg.timer.build(None, agent_streams(cfg.seed, 0).timer)
            flat = np.broadcast_to(x[None, :, None], out.shape).ravel()
            out[...] = timer.perceive(np.array(flat), None).reshape(out.shape)
        elif not isinstance(cfg.timer, GPTimerConfig):
            for k in range(cfg.n_agents):
                streams = agent_streams(cfg.seed, k)
                world = cfg.world.build()
                world.reset(seed=streams.world)
                timer = cfg.timer.build(world, streams.timer)
                recordings = [r[0] for _, r in _probe_recordings([world], x, n_trials, gap_s)]
                perceived = _perceive(timer, np.tile(x, n_trials), recordings)
                out[k] = perceived.reshape(n_trials, x.size).T
    if shared:
        _probe_shared([configs[i] for i in shared], [outs[i] for i in shared], x, n_trials, gap_s)
    return outs


def _probe_recordings(
    worlds: Sequence[World], x: FloatArray, n_trials: int, gap_s: float
) -> list[tuple[int, FloatArray]]:
    """Every probe recording of ``worlds`` stepped together: (interval index, frames
    [W, n, M]) in presentation order (trial-major, round-robin over ``x``); each with
    the last frame of its gap in front."""
    batch = batch_worlds(worlds)
    every = np.arange(len(worlds))
    last_only = np.zeros(len(worlds), dtype=bool)  # of a gap only its last frame is read
    out = []
    for _ in range(n_trials):
        for i, duration in enumerate(x):
            before = batch.advance(every, gap_s, last_only)
            during = batch.advance(every, float(duration))
            out.append((i, np.concatenate([before[:, -1:], during], axis=1)))
    return out


def _probe_shared(
    configs: Sequence[TrainingConfig],
    outs: Sequence[FloatArray],
    x: FloatArray,
    n_trials: int,
    gap_s: float,
) -> None:
    """:func:`probe_perceived_intervals_many` for GP-timer runs, into ``outs``."""
    keys: list[tuple[object, ...]] = []
    worlds: list[World] = []
    timers: list[GPTimer] = []
    sources: list[IntArray] = []
    for cfg in configs:
        assert isinstance(cfg.timer, GPTimerConfig)
        recipe = dataclasses.replace(cfg.timer, n_frames=3)  # the calibration recipe
        mine = []
        for k in range(cfg.n_agents):
            key = (cfg.seed, k, cfg.world, recipe)
            found = next((j for j, other in enumerate(keys) if same_config(other, key)), None)
            if found is None:
                streams = agent_streams(cfg.seed, k)
                world = cfg.world.build()
                world.reset(seed=streams.world)
                timer = cfg.timer.build(world, streams.timer)  # the training calibration
                assert isinstance(timer, GPTimer)
                found = len(keys)
                keys.append(key)
                worlds.append(world)
                timers.append(timer)
            mine.append(found)
        sources.append(np.array(mine, dtype=np.intp))
    estimator = BatchedMapEstimator([t.calibration for t in timers])
    sensors = np.array([w.n_sensors for w in worlds])
    for m in np.unique(sensors):  # worlds of one sensor count step in one batch
        group = np.flatnonzero(sensors == m)
        runs = [i for i, src in enumerate(sources) if sensors[src[0]] == m]
        recordings = _probe_recordings([worlds[int(w)] for w in group], x, n_trials, gap_s)
        row_of = np.full(len(worlds), -1, dtype=np.intp)
        row_of[group] = np.arange(group.size)
        lengths = np.array([r.shape[1] for _, r in recordings])
        for length in np.unique(lengths):
            at = np.flatnonzero(lengths == length)
            stacked = np.stack([recordings[int(j)][1] for j in at])  # [R, W, length, M]
            interval = np.array([recordings[int(j)][0] for j in at])
            trial = at // x.size
            for i in runs:
                n_frames = configs[i].timer.n_frames  # type: ignore[attr-defined]
                picked = nearest_frames(int(length), int(n_frames))
                chosen = stacked[:, row_of[sources[i]]][:, :, picked]  # [R, K, n, M]
                r, k = chosen.shape[:2]
                maps = estimator.map(chosen.reshape(r * k, picked.size, -1), np.tile(sources[i], r))
                outs[i][:, interval, trial] = maps.reshape(r, k).T


def _perceive(timer: Timer, interval_s: FloatArray, recordings: Sequence[FloatArray]) -> FloatArray:
    """``timer``'s perception of each recording: a GP timer's in one batched call per
    recording length (:class:`~chronoception.perception.batch.BatchedMapEstimator`, the
    same MAPs as :meth:`GPTimer.perceive`), any other timer's one recording at a time."""
    if type(timer) is not GPTimer:
        return np.array(
            [timer.perceive(interval_s[j : j + 1], [r])[0] for j, r in enumerate(recordings)]
        )
    estimator = BatchedMapEstimator([timer.calibration])
    lengths = np.array([len(r) for r in recordings])
    out = np.empty(len(recordings))
    for length in np.unique(lengths):
        rows = np.flatnonzero(lengths == length)
        picked = nearest_frames(int(length), timer.n_frames)
        frames = np.stack([recordings[int(j)][picked] for j in rows])
        out[rows] = estimator.map(frames, np.zeros(rows.size, dtype=np.intp))
    return out


def reaches_second_tone(config: TrainingConfig, weights: ArrayLike) -> NDArray[np.bool_]:
    """Whether each agent's greedy policy is Start in Init and Wait in Tone 1 and Interval.

    Parameters
    ----------
    config
        The training run (its representation fixes x(s)).
    weights : array [K, A, D]
        Final weights (``TrainingResult.weights``).
    """
    w = np.asarray(weights, dtype=np.float64)
    presentation = StatePresentation(config.representation.build())
    x = presentation.features(
        np.array([Phase.INIT, Phase.TONE1, Phase.INTERVAL]),
        np.zeros(3, dtype=np.int64),
        np.full(3, np.nan),
    )
    k = w.shape[0]
    q = linear_q(np.repeat(w, 3, axis=0), np.tile(x, (k, 1)))
    greedy = np.argmax(q, axis=-1).reshape(k, 3)
    wanted = np.array([Action.START, Action.WAIT, Action.WAIT])
    ok: NDArray[np.bool_] = np.all(greedy == wanted, axis=1)
    return ok


def probe_choices(config: TrainingConfig, weights: ArrayLike, perceived_s: ArrayLike) -> Int64Array:
    """Greedy actions at the second tone for perceived intervals (frozen weights, epsilon 0).

    Parameters
    ----------
    config
        The training run (representation, task step).
    weights : array [K, A, D]
        Final weights.
    perceived_s : array [K, ...]
        Perceived intervals ``tau_hat`` (s), e.g. from :func:`probe_perceived_intervals`.

    Returns
    -------
    numpy.ndarray of int [K, ...]
        :class:`~chronoception.tasks.interval_timing.Action` codes: ``Action.SHORT`` /
        ``Action.LONG`` are choices; ``Action.START`` / ``Action.WAIT`` fail the trial.
        Agents whose greedy policy never reaches the second tone
        (:func:`reaches_second_tone`) get ``Action.WAIT`` (no choice) everywhere.
    """
    w = np.asarray(weights, dtype=np.float64)
    tau = np.asarray(perceived_s, dtype=np.float64)
    if w.ndim != 3 or tau.ndim < 1 or tau.shape[0] != w.shape[0]:
        raise ValueError("'weights' must be [K, A, D] and 'perceived_s' [K, ...] with equal K")
    presentation = StatePresentation(config.representation.build())
    # The Tone-2 state at arrival: counter 0, tone 1 at tau_hat / step_s steps (batched.py).
    x = presentation.features(
        np.full(tau.shape, Phase.TONE2, dtype=np.int64),
        np.zeros(tau.shape, dtype=np.int64),
        tau / config.task.step_s,
    )
    # linear_q: the trainer's own summation order, so ties break as in training.
    n_per_agent = int(np.prod(tau.shape[1:], dtype=np.int64))
    flat_x = np.ascontiguousarray(x.reshape(w.shape[0] * n_per_agent, x.shape[-1]))
    q = linear_q(np.repeat(w, n_per_agent, axis=0), flat_x)
    choice: Int64Array = np.argmax(q, axis=-1).astype(np.int64).reshape(tau.shape)
    never = ~reaches_second_tone(config, w)
    choice[never] = Action.WAIT
    return choice

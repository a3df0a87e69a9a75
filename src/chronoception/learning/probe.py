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

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chronoception.learning.config import TrainingConfig
from chronoception.learning.features import StatePresentation
from chronoception.learning.kernels import linear_q
from chronoception.learning.rng import agent_streams
from chronoception.learning.timer_base import Timer
from chronoception.learning.timers import GPTimer
from chronoception.perception import nearest_frames
from chronoception.perception.batch import BatchedMapEstimator
from chronoception.tasks.interval_timing import Action, Phase

from ..arrays import FloatArray, Int64Array

__all__ = ["probe_choices", "probe_perceived_intervals", "reaches_second_tone"]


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
    x = np.asarray(intervals_s, dtype=np.float64)
    if x.ndim != 1 or x.size == 0 or not np.all(np.isfinite(x) & (x > 0.0)):
        raise ValueError("'intervals_s' must be a non-empty 1-D array of positive seconds")
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, got {n_trials}")
    if not gap_s >= 0.0:
        raise ValueError(f"gap_s must be >= 0, got {gap_s}")
    n_agents = config.n_agents
    out = np.empty((n_agents, x.size, n_trials))
    if not config.timer.needs_frames:
        timer = config.timer.build(None, agent_streams(config.seed, 0).timer)
        flat = np.broadcast_to(x[None, :, None], out.shape).ravel()
        out[...] = timer.perceive(np.array(flat), None).reshape(out.shape)
        return out
    for k in range(n_agents):
        streams = agent_streams(config.seed, k)
        world = config.world.build()
        world.reset(seed=streams.world)
        timer = config.timer.build(world, streams.timer)  # the training calibration
        recordings: list[FloatArray] = []
        for _ in range(n_trials):
            for duration in x:
                _, before = world.advance(gap_s)
                _, during = world.advance(float(duration))
                recordings.append(np.concatenate([before[-1:], during]))
        perceived = _perceive(timer, np.tile(x, n_trials), recordings)
        out[k] = perceived.reshape(n_trials, x.size).T
    return out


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

"""Summaries of a training run: performance, psychometric curve, reward-time TD errors.

The psychometric curve and the PSE are the analysis stage's (one definition for the
package); :func:`training_psychometric_curve` only selects the episodes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from chronoception.analysis.psychometric import PsychometricCurve, psychometric_curve
from chronoception.learning.result import TrainingResult

__all__ = [
    "fraction_correct_far_from_boundary",
    "reward_time_td_errors",
    "td_error_ratio",
    "training_psychometric_curve",
]


def fraction_correct_far_from_boundary(
    result: TrainingResult,
    first_episode: int = 1000,
    margin_s: float = 0.45,
    boundary_s: float = 1.5,
) -> float:
    """Fraction of episodes from ``first_episode`` on, with ``|interval - boundary| >=
    margin_s``, that scored 4 points (pooled over agents, each agent equally weighted)."""
    ep = result.episodes
    interval = np.asarray(ep["interval_s"], dtype=np.float64)
    mask = (np.asarray(ep["episode"]) >= first_episode) & (
        np.abs(interval - boundary_s) >= margin_s - 1e-9
    )
    if not mask.any():
        raise ValueError(
            f"no episodes from episode {first_episode} on are {margin_s} s from the boundary"
        )
    agents = np.asarray(ep["agent"])[mask]
    correct = (np.asarray(ep["points"])[mask] == 4).astype(np.float64)
    per_agent = [correct[agents == k].mean() for k in np.unique(agents)]
    return float(np.mean(per_agent))


def training_psychometric_curve(
    result: TrainingResult, first_episode: int = 1000
) -> PsychometricCurve:
    """The psychometric curve (:func:`chronoception.analysis.psychometric_curve`) of the
    episodes that ended in a choice, from ``first_episode`` on, pooled over agents (a
    curve of no intervals when none did)."""
    ep = result.episodes
    chosen = (np.asarray(ep["episode"]) >= first_episode) & (np.asarray(ep["choice"]) != "")
    if not chosen.any():
        none = np.zeros(0)
        return PsychometricCurve(none, none, np.zeros(0, dtype=np.int64), none, none)
    return psychometric_curve(
        np.asarray(ep["interval_s"], dtype=np.float64)[chosen],
        np.asarray(ep["choice"])[chosen] == "long",
    )


def reward_time_td_errors(result: TrainingResult) -> dict[str, NDArray[np.generic]]:
    """TD errors at reward time: the step where Short/Long was pressed after the second tone.

    Returns ``agent``, ``episode`` and ``td_error`` arrays, one row per such episode.
    """
    ep, td = result.episodes, result.td_errors
    if td["td_error"].size == 0:
        raise ValueError("TD errors were not recorded (record_td_errors=False)")
    n_episodes = int(np.max(ep["episode"])) + 1
    row = np.asarray(td["agent"]) * n_episodes + np.asarray(td["episode"])
    last_step = np.asarray(ep["n_steps"])[row] - 1
    chose = np.asarray(ep["choice"])[row] != ""
    at_reward = (np.asarray(td["state"]) == "tone2") & (np.asarray(td["step"]) == last_step) & chose
    return {
        "agent": np.asarray(td["agent"])[at_reward],
        "episode": np.asarray(td["episode"])[at_reward],
        "td_error": np.asarray(td["td_error"])[at_reward],
    }


def td_error_ratio(result: TrainingResult, window: int = 500) -> float:
    """Mean |TD error| at reward time in the last ``window`` episodes / in the first ``window``."""
    rt = reward_time_td_errors(result)
    n_episodes = int(np.max(result.episodes["episode"])) + 1
    if n_episodes < 2 * window:
        raise ValueError(f"need at least {2 * window} episodes for windows of {window}")
    episode = np.asarray(rt["episode"])
    magnitude = np.abs(np.asarray(rt["td_error"], dtype=np.float64))
    first = magnitude[episode < window]
    last = magnitude[episode >= n_episodes - window]
    return float(last.mean() / first.mean())

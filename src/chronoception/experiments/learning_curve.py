"""Result 3 -- learning (paper appendix, figure fig:MS_8): points per episode.

Points (paper tab:points, 0-4) of every episode of every agent over the run, with the
episode from which epsilon < 0.01 (the paper's dashed line, about episode 650).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..learning import TrainingResult

__all__ = ["EPSILON_THRESHOLD", "run_learning_curve"]

#: the paper's dashed line: the episode from which epsilon < 0.01
EPSILON_THRESHOLD = 0.01


def run_learning_curve(
    result: TrainingResult, first_episode: int, block: int = 100
) -> dict[str, Any]:
    """Summarise points over episodes.

    Returns
    -------
    dict
        ``n_agents``, ``n_episodes``, ``mean_points`` (per episode, mean over agents),
        ``block_episodes`` (first episode of each block of ``block``),
        ``block_fraction_by_points`` (``"0"``..``"4"`` -> fraction of the block's episodes
        with those points), ``points_agent0`` (agent 0, every episode, as in the paper's
        one-agent figure), ``epsilon_below_001_episode`` (agent 0) and its median over
        agents, ``late_mean_points`` and ``late_fraction_4`` (from ``first_episode`` on),
        ``first_block_mean_ge_3_5`` (first block whose mean points reach 3.5),
        ``mean_steps_per_episode_before_epsilon_001`` (agent 0) and the paper's implied
        ``paper_implied_steps_per_episode`` (6802 steps / 650 episodes).
    """
    ep = result.episodes
    agent = np.asarray(ep["agent"])
    episode = np.asarray(ep["episode"])
    points = np.asarray(ep["points"], dtype=np.int64)
    epsilon = np.asarray(ep["epsilon"], dtype=np.float64)
    n_agents = int(agent.max()) + 1
    n_episodes = int(episode.max()) + 1
    table = points.reshape(n_agents, n_episodes)  # agent-major, episode order
    mean_points = table.mean(axis=0)
    starts = np.arange(0, n_episodes, block)
    fractions = {
        str(p): [float((table[:, s : s + block] == p).mean()) for s in starts] for p in range(5)
    }
    block_means = np.array([table[:, s : s + block].mean() for s in starts])
    reached = np.flatnonzero(block_means >= 3.5)
    eps = epsilon.reshape(n_agents, n_episodes)
    below = [
        int(np.argmax(e < EPSILON_THRESHOLD)) if (e < EPSILON_THRESHOLD).any() else -1 for e in eps
    ]
    late = table[:, first_episode:]
    steps = np.asarray(ep["n_steps"], dtype=np.float64).reshape(n_agents, n_episodes)
    e0 = below[0] if below[0] > 0 else n_episodes
    # epsilon decays per time step: 0.3 x 0.9995^t < 0.01 after t = 6802 steps, so the
    # episode it happens in is set by how long the exploring episodes are
    steps_before = float(steps[0, :e0].mean())
    return {
        "n_agents": n_agents,
        "n_episodes": n_episodes,
        "mean_points": [float(v) for v in mean_points],
        "block": block,
        "block_episodes": [int(s) for s in starts],
        "block_fraction_by_points": fractions,
        "points_agent0": [int(v) for v in table[0]],
        "epsilon_below_001_episode": below[0],
        "epsilon_below_001_episode_median": float(np.median(below)),
        "paper_epsilon_below_001_episode": 650,
        "first_episode": first_episode,
        "late_mean_points": float(late.mean()),
        "late_fraction_4": float((late == 4).mean()),
        "first_block_mean_ge_3_5": int(starts[reached[0]]) if reached.size else -1,
        "mean_steps_per_episode_before_epsilon_001": steps_before,
        "paper_implied_steps_per_episode": 6802 / 650,
    }

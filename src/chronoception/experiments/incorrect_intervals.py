"""Result 4 -- incorrectly classified intervals (paper figure fig:MS_8a).

An interval is incorrectly classified when the agent pressed Short or Long after the
second tone and was wrong (3 points). Counted over all episodes of a run, per agent (the
paper's figure is one agent's 7000 episodes: total 327, mean 1.65 s, median 1.8 s).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..learning import TrainingResult

__all__ = ["PAPER_HISTOGRAM", "run_incorrect_intervals"]

#: The paper's histogram (its source's table; 0.3-0.9 s appear twice there and are summed).
PAPER_HISTOGRAM: dict[float, int] = {
    0.3: 4,
    0.6: 8,
    0.9: 17,
    1.2: 33,
    1.5: 84,
    1.8: 116,
    2.1: 38,
    2.4: 13,
    2.7: 8,
    3.0: 5,
}


def run_incorrect_intervals(result: TrainingResult) -> dict[str, Any]:
    """Histogram of wrongly classified intervals, per agent, with total, mean and median.

    Returns
    -------
    dict
        ``intervals_s``, ``count_per_agent`` (mean over agents of each interval's count),
        ``total_per_agent`` (mean), ``total_per_agent_sd``, ``mean_s`` and ``median_s`` of
        the erroneous intervals (pooled over agents), ``total_all_agents``, ``n_agents``,
        ``n_episodes``, ``late_total_per_agent`` (errors from episode 1000 on), and the
        paper's histogram and statistics.
    """
    ep = result.episodes
    wrong = (np.asarray(ep["choice"]) != "") & (np.asarray(ep["points"]) == 3)
    interval = np.round(np.asarray(ep["interval_s"], dtype=np.float64), 9)
    agent = np.asarray(ep["agent"])
    n_agents = int(agent.max()) + 1
    levels = np.unique(interval)
    counts = np.array([np.count_nonzero(wrong & (interval == v)) for v in levels])
    per_agent = np.array([np.count_nonzero(wrong & (agent == k)) for k in range(n_agents)])
    late = wrong & (np.asarray(ep["episode"]) >= 1000)
    errs = interval[wrong]
    paper_x = np.repeat(list(PAPER_HISTOGRAM), list(PAPER_HISTOGRAM.values()))
    return {
        "intervals_s": [float(v) for v in levels],
        "count_per_agent": [float(c) / n_agents for c in counts],
        "total_per_agent": float(per_agent.mean()),
        "total_per_agent_sd": float(per_agent.std(ddof=1)) if n_agents > 1 else float("nan"),
        "mean_s": float(errs.mean()) if errs.size else float("nan"),
        "median_s": float(np.median(errs)) if errs.size else float("nan"),
        "total_all_agents": int(wrong.sum()),
        "late_total_per_agent": float(late.sum()) / n_agents,
        "n_agents": n_agents,
        "n_episodes": int(np.asarray(ep["episode"]).max()) + 1,
        "paper": {
            "intervals_s": [float(v) for v in PAPER_HISTOGRAM],
            "counts": [int(v) for v in PAPER_HISTOGRAM.values()],
            "total": 327,
            "mean_s": 1.65,
            "median_s": 1.8,
            "histogram_total": int(paper_x.size),
            "histogram_mean_s": float(paper_x.mean()),
            "histogram_median_s": float(np.median(paper_x)),
        },
    }

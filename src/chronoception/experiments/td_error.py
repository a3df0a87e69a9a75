"""Result 6 -- the TD error over learning (paper appendix, figure fig:TDerror).

The reward-prediction error delta_t (paper eq. (6)) within an episode at several stages
of learning, and its decline: the dopamine-like signal of the paper's discussion.

* Within-episode traces: rewarded episodes (4 points) of the longest interval,
  aligned on the choice (reward) step, mean delta at each step (Start in Init, tone 1,
  the interval, the choice at tone 2), per stage (episode window).
* Events per stage: mean delta at the Start step (tone 1 follows), over the interval
  steps, and at the choice step (reward time), and the mean |delta| at reward time.
* Decline: mean |delta| at reward time per block of episodes, and the ratio of the last
  500 episodes to the first 500 (``td_error_ratio``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..learning import TrainingResult, reward_time_td_errors, td_error_ratio

__all__ = ["run_td_error"]


def run_td_error(
    result: TrainingResult,
    stages: Sequence[tuple[int, int]],
    step_s: float = 0.3,
    block: int = 100,
) -> dict[str, Any]:
    """Within-episode TD errors by stage and the decline of the reward-time error.

    Returns
    -------
    dict
        ``trace_interval_s`` (the interval of the traces), ``trace_steps`` (labels of the
        aligned steps), ``stages`` (one per window: ``episodes`` [start, stop),
        ``n_episodes_traced``, ``trace`` mean delta per aligned step, ``start_delta``,
        ``interval_delta``, ``reward_delta``, ``reward_abs_delta``), ``block``,
        ``block_episodes``, ``reward_abs_delta_by_block``, ``ratio_last500_first500``.
    """
    ep, td = result.episodes, result.td_errors
    if td["td_error"].size == 0:
        raise ValueError("TD errors were not recorded (record_td_errors=False)")
    n_episodes = int(np.max(ep["episode"])) + 1
    interval = np.asarray(ep["interval_s"], dtype=np.float64)
    longest = float(interval.max())
    n_interval_steps = round(longest / step_s)
    # steps aligned on the choice: Start, tone 1, (k - 1) interval steps, the choice
    length = n_interval_steps + 2
    labels = ["start", "tone1"] + ["interval"] * (n_interval_steps - 1) + ["choice"]

    row = np.asarray(td["agent"]) * n_episodes + np.asarray(td["episode"])
    n_steps = np.asarray(ep["n_steps"])[row]
    offset = np.asarray(td["step"]) - (n_steps - 1)  # 0 at the last (choice) step
    chose = np.asarray(ep["choice"])[row] != ""
    rewarded = np.asarray(ep["points"])[row] == 4
    at_longest = np.isclose(interval[row], longest)
    delta = np.asarray(td["td_error"], dtype=np.float64)
    state = np.asarray(td["state"])
    episode = np.asarray(td["episode"])
    rt = reward_time_td_errors(result)
    rt_episode = np.asarray(rt["episode"])
    rt_abs = np.abs(np.asarray(rt["td_error"], dtype=np.float64))

    stages_out = []
    for a, b in stages:
        in_stage = (episode >= a) & (episode < b) & chose
        sel = in_stage & rewarded & at_longest & (offset > -length)
        trace = [
            float(delta[sel & (offset == j - length + 1)].mean())
            if np.any(sel & (offset == j - length + 1))
            else float("nan")
            for j in range(length)
        ]
        start = in_stage & (offset == -length + 1) & at_longest
        interval_sel = in_stage & (state == "interval")
        reward_sel = in_stage & (offset == 0)
        rw = (rt_episode >= a) & (rt_episode < b)
        stages_out.append(
            {
                "episodes": [int(a), int(b)],
                "n_episodes_traced": int(np.count_nonzero(sel & (offset == 0))),
                "trace": trace,
                "start_delta": float(delta[start].mean()) if start.any() else float("nan"),
                "interval_delta": float(delta[interval_sel].mean())
                if interval_sel.any()
                else float("nan"),
                "reward_delta": float(delta[reward_sel].mean())
                if reward_sel.any()
                else float("nan"),
                "reward_abs_delta": float(rt_abs[rw].mean()) if rw.any() else float("nan"),
            }
        )
    starts = np.arange(0, n_episodes, block)
    by_block = [
        float(rt_abs[(rt_episode >= s) & (rt_episode < s + block)].mean())
        if np.any((rt_episode >= s) & (rt_episode < s + block))
        else float("nan")
        for s in starts
    ]
    try:
        ratio = td_error_ratio(result)
    except ValueError:
        ratio = float("nan")
    return {
        "trace_interval_s": longest,
        "trace_steps": labels,
        "stages": stages_out,
        "block": block,
        "block_episodes": [int(s) for s in starts],
        "reward_abs_delta_by_block": by_block,
        "ratio_last500_first500": ratio,
    }

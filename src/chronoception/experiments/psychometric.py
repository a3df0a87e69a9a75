"""Result 5 -- psychometric curves (paper figure fig:MS_8b): P(Long) by interval vs the mice.

P(Long) of the agents' choices from ``first_episode`` on, with Wilson 95 % intervals; a
cumulative-Gaussian fit (binomial ML) gives the point of subjective equality (PSE) and
the Weber fraction sigma / PSE, for the agents and for the mice of Soares et al. (2016)
(``load_mouse_reference``, least squares); the RMSE between the curves is
:func:`~chronoception.analysis.rmse_at_reference` (the agents' curve linearly
interpolated at the mice's intervals) -- the paper's own robot points score 0.067 by it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..analysis import (
    fit_cumulative_gaussian,
    load_mouse_reference,
    psychometric_curve,
    rmse_at_reference,
)
from ..learning import TrainingResult

__all__ = ["PAPER_ROBOT", "PSE_TOLERANCE_S", "RMSE_MAX", "choice_summary", "psychometric_summary"]

#: the paper's robot curve (figure fig:MS_8b): interval s -> P(Long)
PAPER_ROBOT: dict[float, float] = {
    0.6: 0.01,
    0.9: 0.04,
    1.2: 0.12,
    1.5: 0.53,
    1.8: 0.82,
    2.1: 0.90,
    2.4: 0.97,
}
#: acceptance criteria of the reproduction (issue "Reproduce the paper")
RMSE_MAX = 0.06
PSE_TOLERANCE_S = 0.1


def _reference_summary(x: list[float], p: list[float]) -> dict[str, Any]:
    fit = fit_cumulative_gaussian(x, p)
    return {
        "intervals_s": x,
        "p_long": p,
        "pse_s": fit.pse_s,
        "sigma_s": fit.sigma_s,
        "weber_fraction": fit.weber_fraction,
    }


def psychometric_summary(result: TrainingResult, first_episode: int) -> dict[str, Any]:
    """The agents' curve, its fit, the mice's, and the criteria.

    Returns
    -------
    dict
        ``intervals_s``, ``p_long``, ``n_trials``, ``ci95``, ``pse_s``, ``sigma_s``,
        ``weber_fraction``, ``rmse_vs_mouse``, ``pse_minus_mouse_s``, per-agent PSEs
        (``pse_per_agent_s``), ``mouse`` and ``paper_robot`` (points and fits; the
        paper robot's ``rmse_vs_mouse``), ``criteria`` (``rmse_max``, ``pse_tolerance_s``,
        ``rmse_ok``, ``pse_ok``), ``first_episode``.
    """
    ep = result.episodes
    late = (np.asarray(ep["episode"]) >= first_episode) & (np.asarray(ep["choice"]) != "")
    return choice_summary(
        np.asarray(ep["interval_s"], dtype=np.float64)[late],
        np.asarray(ep["choice"])[late] == "long",
        np.asarray(ep["agent"])[late],
        first_episode=first_episode,
    )


def choice_summary(
    intervals_s: NDArray[np.float64],
    chose_long: NDArray[np.bool_],
    agents: NDArray[np.int64],
    first_episode: int | None = None,
) -> dict[str, Any]:
    """:func:`psychometric_summary` of trial-level choices (one entry per trial that ended
    in a choice; ``agents`` says whose); ``first_episode`` is recorded if given."""
    x = np.asarray(intervals_s, dtype=np.float64)
    chose_long = np.asarray(chose_long, dtype=bool)
    agents = np.asarray(agents)
    curve = psychometric_curve(x, chose_long)
    assert curve.n_trials is not None
    fit = fit_cumulative_gaussian(curve.intervals_s, curve.p_long, curve.n_trials)
    mice = load_mouse_reference()
    mouse = _reference_summary(
        [float(v) for v in mice.intervals_s], [float(v) for v in mice.p_long]
    )
    paper = _reference_summary(list(PAPER_ROBOT), list(PAPER_ROBOT.values()))
    paper["rmse_vs_mouse"] = rmse_at_reference(paper["intervals_s"], paper["p_long"], mice)
    rmse = rmse_at_reference(curve.intervals_s, curve.p_long, mice)
    per_agent = []
    for k in np.unique(agents):
        c = psychometric_curve(x[agents == k], chose_long[agents == k])
        assert c.n_trials is not None
        per_agent.append(fit_cumulative_gaussian(c.intervals_s, c.p_long, c.n_trials).pse_s)
    out = curve.to_dict()
    out.update(
        {
            "pse_s": fit.pse_s,
            "sigma_s": fit.sigma_s,
            "weber_fraction": fit.weber_fraction,
            "fit_method": fit.method,
            "rmse_vs_mouse": rmse,
            "pse_minus_mouse_s": fit.pse_s - mouse["pse_s"],
            "pse_per_agent_s": [float(v) for v in per_agent],
            **({} if first_episode is None else {"first_episode": first_episode}),
            "mouse": mouse,
            "paper_robot": paper,
            "criteria": {
                "rmse_max": RMSE_MAX,
                "pse_tolerance_s": PSE_TOLERANCE_S,
                "rmse_ok": bool(rmse <= RMSE_MAX),
                "pse_ok": bool(abs(fit.pse_s - mouse["pse_s"]) <= PSE_TOLERANCE_S),
            },
        }
    )
    return out

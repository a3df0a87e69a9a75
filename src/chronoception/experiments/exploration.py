"""The small exploration behind the perception parameters of ``reproduce`` (not a fit).

Grid: M in {1, 2, 3, 5, 15} independent OU sensors x the three treatments of the 1.5 s
interval; 6 agents x 7000 episodes, seed 0, the paper's learning parameters, GP
perception (per-agent 30 s calibration, N = 60). It is a sweep,
``chronoception sweep docs/boundary_exploration.toml`` (about 10 minutes on 2 cores): the
rows' ``pse_s`` and ``weber_fraction``, and the RMSE of their psychometric points against
the mice (``analysis.rmse_at_reference``), are :data:`MEASURED` (shown in the report, not
recomputed there). The sweep trains and summarises each cell exactly as the script that
first measured the table did (checked equal to the last bit on two cells at 1500 episodes).

Finding: the Weber fraction of the agents' curve follows the perceptual CV at the
boundary (set by M); the PSE follows the boundary treatment.
"""

from __future__ import annotations

from typing import Any

__all__ = ["MEASURED", "measured_results"]

#: (M, boundary) -> (PSE s, Weber fraction, RMSE vs mice), measured 2026-12-13, seed 0
MEASURED: dict[tuple[int, str], tuple[float, float, float]] = {
    (1, "both"): (1.396, 0.488, 0.130),
    (2, "both"): (1.421, 0.350, 0.095),
    (3, "both"): (1.430, 0.292, 0.086),
    (5, "both"): (1.427, 0.237, 0.097),
    (15, "both"): (1.451, 0.148, 0.132),
    (1, "short"): (1.466, 0.472, 0.109),
    (2, "short"): (1.499, 0.338, 0.055),
    (3, "short"): (1.520, 0.286, 0.040),
    (5, "short"): (1.541, 0.221, 0.054),
    (15, "short"): (1.589, 0.135, 0.111),
    (1, "long"): (1.311, 0.500, 0.165),
    (2, "long"): (1.332, 0.354, 0.148),
    (3, "long"): (1.338, 0.298, 0.147),
    (5, "long"): (1.352, 0.236, 0.145),
    (15, "long"): (1.354, 0.146, 0.170),
}


#: how :data:`MEASURED` was measured (docs/boundary_exploration.toml)
_MEASURED_WITH = {"n_agents": 6, "n_episodes": 7000, "seed": 0}


def measured_results() -> dict[str, Any]:
    """:data:`MEASURED` as results.json data (``reproduce`` copies it; not recomputed):
    how it was measured and one row per (M, boundary treatment)."""
    return {
        **_MEASURED_WITH,
        "command": "chronoception sweep docs/boundary_exploration.toml",
        "rows": [
            {
                "n_sensors": m,
                "boundary_interval": boundary,
                "pse_s": pse,
                "weber_fraction": weber,
                "rmse_vs_mouse": rmse,
            }
            for (m, boundary), (pse, weber, rmse) in MEASURED.items()
        ],
    }

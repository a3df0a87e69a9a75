"""Benchmark section ``fit`` (opt-in: ``bench --section fit``, minutes): ``fit`` on the
mice with the default grid.

The wall time of :func:`~chronoception.engines.fit.fit_behaviour` on the mice
(:func:`~chronoception.analysis.load_mouse_reference`, 100 trials per interval assumed)
with :class:`~chronoception.engines.fit.FitSettings` (8 agents per cell) on 2 local
workers, its RMSE against the mice and its identifiable combinations. Targets: under
60 s on 2 cores, RMSE under 0.03.
"""

from __future__ import annotations

from typing import Any

__all__ = ["KEYS", "format_lines", "run"]

#: the section's keys in ``bench.json``
KEYS: tuple[str, ...] = ("fit_mice",)

#: wall time the fit must stay under (s) and the RMSE it must stay below
TARGET_WALL_S = 60.0
TARGET_RMSE = 0.03


def run(quick: bool) -> dict[str, Any]:
    """The section's results (``quick``: the same case; there is no smaller one)."""
    import numpy as np

    from ..analysis import load_mouse_reference
    from ..engines.fit import Behaviour, FitSettings, fit_behaviour

    ref = load_mouse_reference()
    animal = Behaviour(ref.intervals_s, ref.p_long, np.full(ref.intervals_s.size, 100), False)
    settings = FitSettings()
    result = fit_behaviour(animal, settings, workers=2)
    summary = result.to_dict()
    return {
        "fit_mice": {
            "workers": 2,
            "cells": len(settings.cells),
            "agents_per_cell": settings.agents,
            "run_time_s": result.run_time_s,
            "rmse": result.rmse,
            "parameters": summary["parameters"],
            "identifiable": {
                name: {"estimate": c["estimate"], "interval95": c["interval95"]}
                for name, c in summary["identifiable"].items()
            },
            "target_wall_s": TARGET_WALL_S,
            "target_rmse": TARGET_RMSE,
        }
    }


def format_lines(results: dict[str, Any]) -> list[str]:
    """The section's lines of the bench table."""
    f = results["fit_mice"]
    e = f["identifiable"]["effective_evidence"]
    return [
        f"fit on the mice ({f['cells']} cells x {f['agents_per_cell']} agents, "
        f"{f['workers']} workers): {f['run_time_s']:.0f} s wall (target {f['target_wall_s']:g} s), "
        f"RMSE {f['rmse']:.3f} (target < {f['target_rmse']:g}); (N-1)M {e['estimate']:g} "
        f"[{e['interval95'][0]:g}, {e['interval95'][1]:g}]"
    ]

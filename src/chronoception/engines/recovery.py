"""Parameter recovery for ``chronoception fit``: fit back behaviour of known parameters.

Synthetic animals with known parameters (:data:`TRUTHS`, points of the default grid) are
simulated with :func:`~chronoception.engines.fit.simulate_behaviour` at the mice's
intervals, ``n_trials`` trials per interval like a real experiment, with agents of
seeds the fit never uses (``seed``, ``seed + 1``, ...; the fit's agents are seed 0). Each
animal is then fitted with the fit's settings (default: :class:`FitSettings`), and the
check is whether every true value lies inside the reported 95 % interval (for the
boundary: inside the 95 % set). The simulation of the grid - the expensive part - depends
only on the intervals, so it runs once and serves every animal, and the mice too (their
fit is the one ``chronoception fit`` gives with the same settings).

M and N are confounded (:data:`~chronoception.engines.fit.CONFOUNDING`), so the test
that matters is the one of the identifiable combinations
(:data:`~chronoception.engines.fit.IDENTIFIABLE`): for each, every row gives the truth
(the combination at the true grid point), the estimate, the 95 % interval, whether it
covers the truth, the interval's width as a share of the grid's range and ``recovered``:
covered, and at most :data:`MAX_WIDTH_FRACTION` of the range wide.

Each row also carries the fit's ``noise`` (the data's binomial SE and the fitted cell's
simulated-curve SE per interval); the animal's own agents add about as much as a cell's.

Run ``chronoception fit-recovery [--n-trials 500] [--agents 8] [--workers 2] [--json]``
(``--agents``: agents per grid cell and per synthetic animal).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from chronoception.engines.fit import (
    Behaviour,
    FitResult,
    FitSettings,
    combination_values,
    fit_counts,
    simulate_behaviour,
    simulate_grid,
)
from chronoception.engines.fit_grid import PARAMETERS, Point
from chronoception.executor import map_unordered

__all__ = ["MAX_WIDTH_FRACTION", "TRUTHS", "format_recovery", "recover"]

#: A combination is recovered when its 95 % interval covers the truth and is at most
#: this share of the grid's range wide.
MAX_WIDTH_FRACTION = 1.0 / 3.0

#: Known parameters (M, N, beta, boundary, lapse) of the synthetic animals: points of the
#: default grid - near the mice's fit, and two elsewhere (other boundary, M and lapse).
TRUTHS: tuple[Point, ...] = (
    (8, 60, 0.8, "both", 0.1),
    (3, 20, 0.2, "short", 0.05),
    (15, 40, 0.2, "long", 0.0),
)


@dataclass(frozen=True)
class _Animal:
    truth: Point
    seed: int
    intervals_s: tuple[float, ...]
    n_trials: int
    agents: int
    episodes: int
    base: tuple[tuple[str, Any], ...]


def _simulate(animal: _Animal) -> Behaviour:
    m, n, beta, boundary, lapse = animal.truth
    return simulate_behaviour(
        m,
        n,
        beta,
        animal.intervals_s,
        animal.n_trials,
        seed=animal.seed,
        boundary=boundary,
        lapse=lapse,
        agents=animal.agents,
        episodes=animal.episodes,
        base=dict(animal.base),
    )


def _mice() -> Behaviour:
    from chronoception.analysis import load_mouse_reference

    ref = load_mouse_reference()
    return Behaviour(ref.intervals_s, ref.p_long, np.full(ref.intervals_s.size, 100), False)


def recover(
    truths: Sequence[Point] = TRUTHS,
    settings: FitSettings | None = None,
    *,
    n_trials: int = 500,
    seed: int = 1001,
    engine: str = "local",
    workers: int = 2,
    scheduler: str | None = None,
) -> dict[str, Any]:
    """Simulate each truth, fit it back on ``settings``; also fit the mice (100 trials assumed).

    ``engine``, ``workers`` and ``scheduler`` choose where the simulations run, as for
    :func:`~chronoception.engines.fit.fit_behaviour` (the results do not depend on them).

    Returns ``{"rows": [...], "mice": {...}, "run_time_s": ...}``; each row has the truth,
    the fitted parameters, the 95 % intervals, ``covered`` per parameter and ``all_covered``.
    """
    start = time.perf_counter()
    s = settings or FitSettings()
    grid = set(s.grid)
    for truth in truths:
        if truth not in grid:
            raise ValueError(f"truth {truth} is not a point of the grid")
    if seed == s.seed:
        raise ValueError(f"the animals' seed must differ from the fit's ({s.seed})")
    mice = _mice()
    x = tuple(float(v) for v in mice.interval_s)
    animals = [
        _Animal(t, seed + i, x, n_trials, s.agents, s.episodes, tuple(sorted(s.base.items())))
        for i, t in enumerate(truths)
    ]
    behaviours: dict[int, Behaviour] = dict(
        map_unordered(_simulate, animals, engine=engine, workers=workers, scheduler=scheduler)
    )
    simulated = simulate_grid(s, list(x), engine=engine, workers=workers, scheduler=scheduler)
    values = combination_values(s, simulated.perceptual_weber)
    points = s.grid
    rows = []
    for i, truth in enumerate(truths):
        fit = fit_counts(
            behaviours[i], s, simulated.n_long, simulated.n_choice, simulated.perceptual_weber
        )
        covered = {name: fit.covers(name, truth[j]) for j, name in enumerate(PARAMETERS)}
        combinations = _combinations(
            fit, {k: float(v[points.index(truth)]) for k, v in values.items()}
        )
        rows.append(
            {
                "truth": dict(zip(PARAMETERS, truth, strict=True)),
                "seed": seed + i,
                "fitted": fit.to_dict()["parameters"],
                "interval95": fit.to_dict()["interval95"],
                "covered": covered,
                "all_covered": all(covered.values()),
                "identifiable": combinations,
                "all_recovered": all(c["recovered"] for c in combinations.values()),
                "rmse": fit.rmse,
                "noise": fit.noise,
            }
        )
    mice_fit: FitResult = fit_counts(
        mice, s, simulated.n_long, simulated.n_choice, simulated.perceptual_weber
    )
    mice_dict = mice_fit.to_dict()
    return {
        "n_trials": n_trials,
        "intervals_s": list(x),
        "criterion": "an identifiable combination is recovered when its 95 % interval covers "
        f"the truth and is at most {MAX_WIDTH_FRACTION:.3g} of the grid's range wide",
        "confounding": mice_dict["confounding"],
        "rows": rows,
        "mice": {
            "parameters": mice_dict["parameters"],
            "interval95": mice_dict["interval95"],
            "identifiable": mice_dict["identifiable"],
            "rmse": mice_fit.rmse,
        },
        "run_time_s": time.perf_counter() - start,
    }


def _combinations(fit: FitResult, truth: dict[str, float]) -> dict[str, dict[str, Any]]:
    """Per identifiable combination: truth, estimate, interval, covered, width share,
    recovered (covered and at most ``MAX_WIDTH_FRACTION`` of the grid's range wide)."""
    out: dict[str, dict[str, Any]] = {}
    for name, c in fit.identifiable.items():
        covered = fit.covers(name, truth[name])
        share = c["width_fraction"]
        out[name] = {
            "truth": truth[name],
            "estimate": c["estimate"],
            "interval95": c["interval95"],
            "covered": covered,
            "width_fraction": share,
            "recovered": bool(covered and share is not None and share <= MAX_WIDTH_FRACTION),
        }
    return out


def _cell(values: dict[str, Any]) -> str:
    return (
        f"M={values['sensors']:g} N={values['frames']:g} beta={values['beta']:g} "
        f"{values['boundary']} lapse={values['lapse']:g}"
    )


def format_recovery(result: dict[str, Any]) -> str:
    """A plain-text table: truth, fit, 95 % intervals and whether they cover the truth."""
    lines = [
        f"parameter recovery, {result['n_trials']} trials per interval at {result['intervals_s']}"
    ]
    for row in result["rows"]:
        ci = row["interval95"]
        spans = ", ".join(
            f"{name} {{{'/'.join(ci[name])}}}"
            if name == "boundary"
            else f"{name} [{ci[name][0]:g}, {ci[name][1]:g}]"
            for name in PARAMETERS
        )
        missed = [name for name, ok in row["covered"].items() if not ok]
        verdict = "all covered" if row["all_covered"] else f"NOT covered: {', '.join(missed)}"
        lines.append(
            f"truth {_cell(row['truth'])} -> fit {_cell(row['fitted'])} "
            f"(RMSE {row['rmse']:.3f}); 95 %: {spans}; {verdict}"
        )
        for name, c in row["identifiable"].items():
            share = c["width_fraction"]
            lines.append(
                f"  {name:18s} truth {c['truth']:.4g} fit {c['estimate']:.4g} 95 % "
                f"[{c['interval95'][0]:.4g}, {c['interval95'][1]:.4g}] "
                f"{'covers' if c['covered'] else 'MISSES'}, width "
                f"{'n/a' if share is None else f'{share:.2f}'} of the grid's range: "
                f"{'recovered' if c['recovered'] else 'NOT recovered'}"
            )
        noise = row["noise"]
        lines.append(
            f"  noise: data's binomial SE median {float(np.median(noise['data_binomial_se'])):.3f}, "
            f"fitted cell's simulated curve SE median {float(np.median(noise['simulation_se'])):.3f} "
            f"({noise['agents_per_cell']} agents; the animal's own agents add about as much)"
        )
    mice = result["mice"]
    lines.append(f"mice -> fit {_cell(mice['parameters'])} (RMSE {mice['rmse']:.4f})")
    for name, c in mice["identifiable"].items():
        lines.append(
            f"  {name:18s} {c['estimate']:.4g} 95 % [{c['interval95'][0]:.4g}, "
            f"{c['interval95'][1]:.4g}]"
        )
    lines.append(f"criterion: {result['criterion']}")
    lines.append(f"note: {result['confounding']}")
    lines.append(f"run time {result['run_time_s']:.0f} s")
    return "\n".join(lines)

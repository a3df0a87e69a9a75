"""Fit the model to an animal's psychometric data: which perception, representation and
training parameters explain its P(Long) by interval?

Parameters fitted: ``sensors`` (M, the number of beams GP perception uses: the synthetic
OU world's ``n_sensors``), ``frames`` (N, frames per elapsed-time estimate), ``beta``
(the microstimulus width), ``boundary`` (how the 1.5 s interval at the category boundary
is rewarded in training: ``"both"``, ``"short"`` or ``"long"``, the task option
``boundary_interval``; it moves the PSE) and ``lapse`` (the share of probe choices made
at random). Every other option is held at ``base`` (default: the paper's).

Method
------
1. *Simulate on a grid.* For every trained cell (M, N, beta, boundary), K agents are
   trained on the paper's task (0.3 s steps, 1-8 steps) - the same seeds in every cell
   (common random numbers, so differences between cells are the parameters', not the
   noise's). The trained agents are then tested, weights frozen and epsilon 0, on **probe
   trials at the animal's own intervals** (``learning.probe``), as the mice were:
   perception of an interval of any length is the agent's own GP timer on a fresh stretch
   of its world, and the choice is the greedy action at the second tone. The
   microstimulus time unit stays the task step (0.3 s). Perceived durations depend on
   (M, N) only, so each (M, N) is probed once and its probes serve every beta and
   boundary. Every cell gets ``K x probe_trials`` (default 8 x 250 = 2000) probe trials
   per interval. The work is one task per M: its cells train in one batch
   (:func:`~chronoception.learning.batched.train_batched_many`), where agent k of every
   cell senses the same world with the same calibration (one seed, world and
   calibration recipe: what each cell would build for itself), so each is built,
   calibrated and stepped once; its probes of every N share one stepping of those
   worlds. The counts are those of training and probing every cell on its own, bit for
   bit.
2. *Lapses.* A lapse rate l makes a share l of the choices a fair coin flip: the cell's
   expected long choices become ``(1 - l) L + l C / 2`` (L long choices of C). This needs
   no simulation, so every cell is scored at every lapse rate of the grid. (Trained agents
   seldom err far from the boundary - in the exploration below, the median cell with
   M >= 3 chose Long on 1.3 % of the 0.6 s probes and Short on 0.9 % at 2.4 s - while the
   mice err on 5 % at both; without lapses the best cell missed the mice by RMSE 0.061.)
3. *Binomial likelihood.* Grid point g predicts q_gi = (L'_gi + 1/2) / (C_gi + 1) (pooled
   over agents; the 1/2 keeps q off 0 and 1), and the animal's data (k_i long of n_i
   trials) score ``sum_i k_i log q_gi + (n_i - k_i) log(1 - q_gi)``. The fit is the grid
   point with the highest likelihood. Without ``n_trials`` the counts are
   ``assumed_trials`` per interval: that sets the widths of the intervals, not the fit.
4. *Uncertainty: bootstrap.* Each replicate resamples the animal (k_i* ~ Binomial(n_i,
   k_i / n_i)) **and** the simulated agents (K agents drawn with replacement, the same
   draw in every cell), and refits. The 95 % intervals of the numbers are the 2.5 and
   97.5 percentiles of the refitted grid values; the 95 % *set* of the boundary (a
   category has no percentiles) is the fewest values, most often refitted first, that
   together hold at least 95 % of the replicates. ``bootstrap_support`` gives the share of
   replicates per grid value. The replicate fits also show how M and N trade off (their
   product sets the precision of perception, CV ~ sqrt(2 / ((N - 1) M))). Agents of one
   cell differ a lot (at 1500 episodes the agents' own PSEs have a median SD of 0.2 s
   within a cell, 90 % of them in 0.87-1.79 s), so a cell's 8-agent curve is noisy and
   neighbouring cells' likelihoods are jagged; resampling the agents puts that noise into
   the intervals.

What the data identify
----------------------
A psychometric curve constrains the *precision* of perception, not M and N apart: for
independent sensors the perceived duration's CV is about ``sqrt(2 / ((N - 1) M))``
(:mod:`chronoception.analysis.identifiable`), so cells with similar effective evidence
``(N - 1) M`` predict the same curve and the refits trade M against N. ``fit`` therefore
reports, beside the grid values, the identifiable combinations (:data:`IDENTIFIABLE`)
with 95 % intervals: the effective evidence ``(N - 1) M`` (and the CV it implies), the
Weber fraction of perception *measured* on the simulated agents (SD / mean of their
probe perceptions at the cell's (M, N), which also carries sensors that are not
independent and calibration error) and the lapse rate. M and N alone are reported with
a statement of their confounding (``confounding`` in the JSON).

The intervals of the combinations are the bootstrap's (step 4): each replicate's refit
gives the combination's value at the refitted point, and the interval is the 2.5-97.5
percentiles of those values, widened to the estimate when the refits left the best
point's value out (``widened_to_estimate``), so that an estimate is never outside its
own interval. A profile-likelihood set (the values whose best grid point
is within chi2_1(0.95) / 2 = 1.92 of the best, Wilks) is reported beside it
(``profile95``) but is not the interval: it treats each cell's simulated curve as
exact, while with 8 agents per cell whose own PSEs differ by about 0.2 s the simulated
curve's error is comparable to the animal's binomial error (the likelihoods of
neighbouring cells are jagged), so the set ignores half of the uncertainty and is too
narrow; the bootstrap resamples both the animal and the agents. (A likelihood-weighted
spread over the cells would share that flaw and would also depend on how densely the
grid samples each combination.) Each interval's width is given as a share of the range
the grid spans (``width_fraction``): on a log scale for the effective evidence and the
Weber fraction (so the share is the same for ``(N - 1) M`` and for the CV it implies, a
power of it), on a linear one for the lapse rate.

What sets the widths (measured; docs/sweeps.md, "What sets the intervals' widths"):
agents of one cell differ far more than an animal's binomial noise (a cell's 8-agent
curve has an SE of about 0.1 at the middle intervals, 500 trials of an animal 0.022;
``noise`` in the JSON gives both at the fit), yet 8x the agents per cell does not
narrow the bootstrap's intervals: with every point of the default grid as the truth of
a 500-trial animal, their median width stays 0.60-0.66 of the grid's range for the
two perception combinations (coverage 0.93-0.94 with 8 agents, 0.99 with 64). Even with
the cells' curves known exactly, beta, the boundary treatment and the lapse rate trade
against the precision of perception within 500 trials' binomial noise. Profile-likelihood
sets are narrower but cover the truth too rarely while the curves are simulated (35-81 %
over the variants tried), so the interval stays the bootstrap's.

The default grid
----------------
Chosen from a measured exploration on the mice (seed 0, the default budget): M 2, 3, 5,
8 x N 10, 20, 40, 60 x beta 0.1, 0.2, 0.4, 0.8 x all three boundaries, plus M 15 and
beta 1.6 with "both" and "short" at N 20, 40, 60. "long" was refitted by at most 0.7 % of
the bootstrap replicates (best log-likelihood -400.8 against -366.5 for "both", without
lapses) but stays in the grid, so that an animal whose PSE is below 1.5 s can be fitted. The numbers were
narrowed to keep the mice fit well inside 10 minutes on 2 cores (72 trained cells, 12
probe sets): M = 2 and beta = 0.1 were refitted by under 3 % of the replicates and N = 10
by 11 %; N = 60 uses every frame of the longest interval (more cannot change anything);
beta is weakly identified (support 18, 20, 30, 32 % for 0.2, 0.4, 0.8, 1.6), so two
values span it. Pass wider grids for other animals.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chronoception.engines.options import training_config
from chronoception.tasks.interval_timing import Action

from ..arrays import FloatArray, Int64Array
from .fit_grid import (
    NUMERIC,
    PARAMETERS,
    FitSettings,
    Point,
    SimulatedGrid,
    _fit_options,
    simulate_grid,
)

# The trainer and the probes (numba, the perception stack) and the statistics (SciPy) are
# imported by the functions that run them, so that ``FitSettings`` - the defaults of
# ``chronoception fit`` - is light.

__all__ = [
    "CONFOUNDING",
    "IDENTIFIABLE",
    "Behaviour",
    "FitResult",
    "FitSettings",
    "SimulatedGrid",
    "combination_values",
    "fit_behaviour",
    "read_behaviour",
    "simulate_behaviour",
    "simulate_grid",
]


IDENTIFIABLE: dict[str, str] = {
    "effective_evidence": "(N - 1) M: what the curve constrains of perception's M and N "
    "(for independent sensors the perceptual CV is sqrt(2 / ((N - 1) M)))",
    "perceptual_weber": "Weber fraction of perception: SD / mean of the simulated agents' "
    "perceived durations at the cell's (M, N), averaged over the intervals",
    "lapse": "share of choices made at random",
}
"""The identifiable combinations ``fit`` reports, and what each is."""
LOG_SCALE: frozenset[str] = frozenset({"effective_evidence", "perceptual_weber"})
"""Combinations whose interval width is measured on a log scale (see the module docstring)."""
CONFOUNDING = (
    "sensors (M) and frames (N) are not identified separately: the curve constrains the "
    "precision of perception, which depends on (N - 1) M (perceptual CV ~ sqrt(2 / "
    "((N - 1) M)) for independent sensors), so the refits trade M against N; read "
    "effective_evidence and perceptual_weber, not M or N alone"
)
"""The statement that goes with every report of M and N."""


@dataclass(frozen=True)
class Behaviour:
    """An animal's psychometric data: P(Long) at each interval, with trial counts."""

    interval_s: FloatArray
    p_long: FloatArray
    n_trials: Int64Array
    counts_given: bool = True

    @property
    def n_long(self) -> FloatArray:
        """Long choices k_i = p_i n_i (may be fractional when p was rounded)."""
        out: FloatArray = self.p_long * self.n_trials
        return out


def read_behaviour(path: str | Path, assumed_trials: int = 100) -> Behaviour:
    """Read ``interval_s, p_long[, n_trials]`` from a CSV file (one row per interval).

    Without ``n_trials`` every interval counts ``assumed_trials`` trials. Raises
    ``ValueError`` with one line for any bad content.
    """
    p = Path(path)
    if assumed_trials < 1:
        raise ValueError(f"assumed trials must be >= 1, got {assumed_trials}")
    with p.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = [h.strip() for h in (reader.fieldnames or [])]
        for needed in ("interval_s", "p_long"):
            if needed not in header:
                raise ValueError(f"{p}: missing column {needed!r} (columns: {', '.join(header)})")
        rows = [{k.strip(): (v or "").strip() for k, v in r.items() if k} for r in reader]
    has_n = "n_trials" in header
    if len(rows) < 2:
        raise ValueError(f"{p}: need at least 2 intervals, got {len(rows)}")
    x, q, n = [], [], []
    for line, r in enumerate(rows, start=2):
        try:
            xv, qv = float(r["interval_s"]), float(r["p_long"])
            nv = float(r["n_trials"]) if has_n else float(assumed_trials)
        except ValueError:
            raise ValueError(f"{p}, line {line}: not a number in {r}") from None
        if not (math.isfinite(xv) and xv > 0):
            raise ValueError(f"{p}, line {line}: interval_s must be > 0, got {xv}")
        if not 0.0 <= qv <= 1.0:
            raise ValueError(f"{p}, line {line}: p_long must be in [0, 1], got {qv}")
        if not (nv >= 1 and nv == int(nv)):
            raise ValueError(f"{p}, line {line}: n_trials must be a positive integer, got {nv}")
        x.append(xv)
        q.append(qv)
        n.append(int(nv))
    xs = np.array(x)
    if len(np.unique(np.round(xs, 9))) != xs.size:
        raise ValueError(f"{p}: repeated interval_s values")
    order = np.argsort(xs)
    return Behaviour(xs[order], np.array(q)[order], np.array(n, dtype=np.int64)[order], has_n)


def _with_lapses(n_long: FloatArray, n_choice: FloatArray, lapse: Sequence[float]) -> FloatArray:
    """Expected long choices when a share ``lapse`` of the choices is a coin flip:
    ``(1 - lapse) L + lapse C / 2``, [cells, lapses, I] from [cells, I]."""
    rate = np.asarray(lapse, dtype=np.float64)[None, :, None]
    out: FloatArray = (1.0 - rate) * n_long[:, None, :] + rate * n_choice[:, None, :] / 2.0
    return out


def _log_likelihoods(
    k: FloatArray, n: FloatArray, n_long: FloatArray, n_choice: FloatArray, lapse: Sequence[float]
) -> FloatArray:
    """Binomial log-likelihood of data (k of n) under every grid point's pooled model:
    [cells x lapses] (grid order) from pooled counts [cells, I]."""
    q = (_with_lapses(n_long, n_choice, lapse) + 0.5) / (n_choice[:, None, :] + 1.0)
    out: FloatArray = (k * np.log(q) + (n - k) * np.log1p(-q)).sum(axis=-1).ravel()
    return out


def _support_set(picks: Sequence[str], candidates: Sequence[str], best: str) -> tuple[str, ...]:
    """The fewest candidates, most often picked first (ties: grid order), picked by at least
    95 % of the bootstrap replicates: the 95 % set of a categorical parameter."""
    if not picks:
        return (best,)
    share = {v: picks.count(v) / len(picks) for v in candidates}
    chosen: list[str] = []
    total = 0.0
    for v in sorted(candidates, key=lambda c: -share[c]):
        if total >= 0.95 - 1e-12 or share[v] == 0.0:
            break
        chosen.append(v)
        total += share[v]
    return tuple(chosen)


@dataclass
class FitResult:
    """Outcome of :func:`fit_behaviour` (``to_dict`` is the JSON of ``chronoception fit``)."""

    behaviour: Behaviour
    settings: FitSettings
    parameters: dict[str, float | str]
    interval95: dict[str, tuple[float, float]]
    """Bootstrap 2.5-97.5 percentiles of the numeric parameters (all but boundary)."""
    set95: dict[str, tuple[str, ...]]
    """95 % sets of the categorical parameters (boundary): see :func:`_support_set`."""
    fitted_p_long: FloatArray
    fitted_n_choices: Int64Array
    n_simulated_trials: int
    log_likelihood: float
    rmse: float
    bootstrap_fits: list[Point]
    grid_log_likelihood: FloatArray
    """Log-likelihood of every point of ``settings.grid``."""
    run_time_s: float
    identifiable: dict[str, dict[str, Any]] = field(default_factory=dict)
    """The identifiable combinations (:data:`IDENTIFIABLE`; ``perceptual_weber`` only
    when the fit was given the simulated perceptions): each ``estimate``,
    ``interval95`` (bootstrap), ``profile95`` (profile-likelihood set's hull),
    ``grid_range``, ``scale`` and ``width_fraction`` (interval width / grid range)."""
    noise: dict[str, Any] = field(default_factory=dict)
    """What the intervals' widths are made of, at the fitted point (:func:`_noise`):
    per interval the data's binomial SE and the SE of the cell's simulated curve from its
    K agents' spread, and the simulation's share of their summed variance."""

    def covers(self, name: str, value: float | str) -> bool:
        """Whether ``value`` of parameter ``name`` is inside its 95 % interval (or set);
        ``name`` may also be an identifiable combination."""
        if name in self.set95:
            return value in self.set95[name]
        if name in self.identifiable:
            lo, hi = self.identifiable[name]["interval95"]
            return bool(lo <= float(value) <= hi)
        lo, hi = self.interval95[name]
        return lo <= float(value) <= hi

    def support(self) -> dict[str, dict[str, float]]:
        """Share of the bootstrap replicates that picked each grid value, per parameter."""
        out: dict[str, dict[str, float]] = {}
        for j, name in enumerate(PARAMETERS):
            values = [fit[j] for fit in self.bootstrap_fits]
            out[name] = {
                str(v): values.count(v) / len(values)
                for v in getattr(self.settings, name)
                if values
            }
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        b, s = self.behaviour, self.settings
        interval95: dict[str, list[float] | list[str]] = {
            k: [float(v[0]), float(v[1])] for k, v in self.interval95.items()
        }
        interval95.update({k: list(v) for k, v in self.set95.items()})
        return {
            "format": "chronoception.fit/2",
            "parameters": {
                "sensors": int(self.parameters["sensors"]),
                "frames": int(self.parameters["frames"]),
                "beta": float(self.parameters["beta"]),
                "boundary": str(self.parameters["boundary"]),
                "lapse": float(self.parameters["lapse"]),
            },
            "interval95": interval95,
            "uncertainty": "bootstrap (animal and simulated agents resampled), "
            f"{len(self.bootstrap_fits)} replicates: percentiles 2.5-97.5 of each number; "
            "for boundary the fewest values picked by >= 95 % of the replicates",
            "identifiable": {
                name: {"meaning": IDENTIFIABLE[name], **values}
                for name, values in self.identifiable.items()
            },
            "confounding": CONFOUNDING,
            "noise": self.noise,
            "bootstrap_support": self.support(),
            "interval_s": [float(v) for v in b.interval_s],
            "p_long": [float(v) for v in b.p_long],
            "n_trials": [int(v) for v in b.n_trials],
            "n_trials_given": b.counts_given,
            "fitted_p_long": [float(v) for v in self.fitted_p_long],
            "fitted_n_choices": [int(v) for v in self.fitted_n_choices],
            "simulated_trials_per_interval": self.n_simulated_trials,
            "log_likelihood": self.log_likelihood,
            "rmse": self.rmse,
            "grid": {
                "sensors": list(s.sensors),
                "frames": list(s.frames),
                "beta": list(s.beta),
                "boundary": list(s.boundary),
                "lapse": list(s.lapse),
                "episodes": s.episodes,
                "agents": s.agents,
                "probe_trials": s.probe_trials,
                "seed": s.seed,
                "base": s.base,
            },
            "run_time_s": self.run_time_s,
        }


def combination_values(
    settings: FitSettings, perceptual_weber: dict[tuple[int, int], float] | None = None
) -> dict[str, FloatArray]:
    """Each identifiable combination's value at every point of ``settings.grid``
    (``perceptual_weber`` only when the measured Weber fractions are given)."""
    from chronoception.analysis.identifiable import effective_evidence

    grid = settings.grid
    m = np.array([p[0] for p in grid], dtype=np.float64)
    n = np.array([p[1] for p in grid], dtype=np.float64)
    out = {"effective_evidence": effective_evidence(m, n)}
    if perceptual_weber is not None:
        out["perceptual_weber"] = np.array([perceptual_weber[(p[0], p[1])] for p in grid])
    out["lapse"] = np.array([p[4] for p in grid], dtype=np.float64)
    return out


def _identifiable(
    values: dict[str, FloatArray], best: int, picks: Sequence[int], ll: FloatArray
) -> dict[str, dict[str, Any]]:
    """Estimate, bootstrap interval, profile set and width share of each combination."""
    from chronoception.analysis.identifiable import (
        percentile_interval,
        perceptual_cv,
        profile_set,
        width_fraction,
    )

    out: dict[str, dict[str, Any]] = {}
    for name, v in values.items():
        estimate = float(v[best])
        lo, hi = percentile_interval(v[list(picks)]) if picks else (estimate, estimate)
        # the estimate stays inside its interval (a refit percentile may leave it out)
        interval = (min(lo, estimate), max(hi, estimate))
        log = name in LOG_SCALE
        share = width_fraction(interval, v, log=log)
        entry: dict[str, Any] = {
            "estimate": estimate,
            "interval95": [interval[0], interval[1]],
            "profile95": list(profile_set(v, ll)),
            "grid_range": [float(v.min()), float(v.max())],
            "scale": "log" if log else "linear",
            "width_fraction": None if math.isnan(share) else share,
            "widened_to_estimate": bool(interval != (lo, hi)),
        }
        if name == "effective_evidence":
            cv = perceptual_cv(np.array([estimate, *interval]))
            entry["perceptual_cv_theory"] = {
                "estimate": float(cv[0]),
                "interval95": [float(cv[2]), float(cv[1])],
            }
        out[name] = entry
    return out


def _noise(
    behaviour: Behaviour, fitted: FloatArray, n_long: Int64Array, n_choice: Int64Array, lapse: float
) -> dict[str, Any]:
    """The two noises the bootstrap resamples, at the fitted cell (``n_long``, ``n_choice``
    [K, I]) and lapse rate: the data's binomial SE ``sqrt(q (1 - q) / n)`` at the fitted
    curve q, and the SE of the cell's simulated curve from its agents' spread
    (:func:`~chronoception.analysis.identifiable.pooled_curve_se`, scaled by 1 - lapse).
    ``simulation_share`` is the simulation's share of their summed variance: near 1, the
    comparison of data and model is mostly the simulated agents' noise (on the default
    grid, 8x the agents raised the coverage but did not narrow the intervals: the
    combinations' confounding sets their width, module docstring)."""
    from chronoception.analysis.identifiable import pooled_curve_se

    data = np.sqrt(fitted * (1.0 - fitted) / behaviour.n_trials)
    simulated = np.nan_to_num((1.0 - lapse) * pooled_curve_se(n_long, n_choice))
    total = float(np.sum(data**2) + np.sum(simulated**2))
    return {
        "data_binomial_se": [float(v) for v in data],
        "simulation_se": [float(v) for v in simulated],
        "simulation_share": float(np.sum(simulated**2)) / total if total > 0 else None,
        "agents_per_cell": int(n_long.shape[0]),
    }


def fit_counts(
    behaviour: Behaviour,
    settings: FitSettings,
    n_long: Int64Array,
    n_choice: Int64Array,
    perceptual_weber: dict[tuple[int, int], float] | None = None,
) -> FitResult:
    """The fit from simulated counts ``[cells, K, I]`` (:func:`simulate_grid`), with the
    identifiable combinations (the measured Weber fraction of perception when
    ``perceptual_weber`` is given)."""
    start = time.perf_counter()
    s = settings
    k = behaviour.n_long.astype(np.float64)
    n = behaviour.n_trials.astype(np.float64)
    pooled_long = n_long.sum(axis=1).astype(np.float64)
    pooled_choice = n_choice.sum(axis=1).astype(np.float64)
    ll = _log_likelihoods(k, n, pooled_long, pooled_choice, s.lapse)
    best = int(np.argmax(ll))
    grid = s.grid
    rng = np.random.default_rng(np.random.SeedSequence([s.seed, 20160101]))
    boot: list[Point] = []
    picks: list[int] = []
    p_data = np.clip(k / n, 0.0, 1.0)
    for _ in range(s.bootstrap):
        k_star = rng.binomial(behaviour.n_trials, p_data).astype(np.float64)
        agents = rng.integers(0, s.agents, s.agents)
        ll_star = _log_likelihoods(
            k_star,
            n,
            n_long[:, agents].sum(axis=1).astype(np.float64),
            n_choice[:, agents].sum(axis=1).astype(np.float64),
            s.lapse,
        )
        picks.append(int(np.argmax(ll_star)))
        boot.append(grid[picks[-1]])
    interval95: dict[str, tuple[float, float]] = {}
    for name in NUMERIC:
        j = PARAMETERS.index(name)
        values = np.array([fit[j] for fit in boot] or [grid[best][j]], dtype=np.float64)
        lo, hi = np.quantile(values, [0.025, 0.975], method="inverted_cdf")
        interval95[name] = (float(lo), float(hi))
    set95 = {"boundary": _support_set([fit[3] for fit in boot], s.boundary, grid[best][3])}
    cell, rate = divmod(best, len(s.lapse))
    choices = np.maximum(pooled_choice[cell], 1.0)
    fitted = _with_lapses(pooled_long[cell : cell + 1], choices[None, :], [s.lapse[rate]])
    fitted = fitted[0, 0] / choices
    rmse = float(np.sqrt(np.mean((fitted - behaviour.p_long) ** 2)))
    return FitResult(
        behaviour=behaviour,
        settings=s,
        parameters=dict(zip(PARAMETERS, grid[best], strict=True)),
        interval95=interval95,
        set95=set95,
        fitted_p_long=fitted,
        fitted_n_choices=pooled_choice[cell].astype(np.int64),
        n_simulated_trials=s.agents * s.probe_trials,
        log_likelihood=float(ll[best]),
        rmse=rmse,
        bootstrap_fits=boot,
        grid_log_likelihood=ll,
        run_time_s=time.perf_counter() - start,
        identifiable=_identifiable(combination_values(s, perceptual_weber), best, picks, ll),
        noise=_noise(behaviour, fitted, n_long[cell], n_choice[cell], s.lapse[rate]),
    )


def fit_behaviour(
    behaviour: Behaviour,
    settings: FitSettings | None = None,
    *,
    engine: str = "local",
    workers: int = 2,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> FitResult:
    """Fit (sensors, frames, beta, boundary, lapse) to ``behaviour`` (module docstring)."""
    start = time.perf_counter()
    s = settings or FitSettings()
    simulated = simulate_grid(
        s,
        behaviour.interval_s.tolist(),
        engine=engine,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
    )
    result = fit_counts(
        behaviour, s, simulated.n_long, simulated.n_choice, simulated.perceptual_weber
    )
    result.run_time_s = time.perf_counter() - start
    return result


def simulate_behaviour(
    sensors: int,
    frames: int,
    beta: float,
    intervals_s: Sequence[float],
    n_trials: int,
    *,
    seed: int,
    boundary: str | None = None,
    lapse: float = 0.0,
    agents: int = 8,
    episodes: int = 1500,
    base: dict[str, Any] | None = None,
) -> Behaviour:
    """Behaviour of a synthetic animal with known parameters, for parameter recovery.

    ``agents`` agents trained with ``seed`` (use a seed the fit does not use) answer
    ``ceil(n_trials / agents)`` probe trials each per interval; the first ``n_trials``
    trials (agent-major) are the animal's, and its P(Long) is over those with a choice.
    With ``lapse`` > 0 each choice is, with that probability, replaced by a fair coin flip
    between Short and Long (random numbers from ``seed``).
    """
    from chronoception.learning.probe import probe_choices, probe_perceived_intervals
    from chronoception.learning.training import train

    if not 0.0 <= lapse < 1.0:
        raise ValueError(f"lapse must be in [0, 1), got {lapse}")
    options = _fit_options(
        base or {}, sensors, frames, beta, boundary, episodes=episodes, agents=agents
    )
    config = training_config(options, seed)
    weights = train(config).weights
    per_agent = math.ceil(n_trials / agents)
    x = np.asarray(intervals_s, dtype=np.float64)
    choice = probe_choices(config, weights, probe_perceived_intervals(config, x, per_agent))
    flat = np.moveaxis(choice, 1, 0).reshape(x.size, -1)[:, :n_trials]  # [I, n_trials]
    made = (flat == Action.LONG) | (flat == Action.SHORT)
    if lapse > 0.0:
        rng = np.random.default_rng(np.random.SeedSequence([seed, 1759]))
        lapsed = made & (rng.random(flat.shape) < lapse)
        coin = np.where(rng.random(flat.shape) < 0.5, Action.LONG, Action.SHORT)
        flat = np.where(lapsed, coin, flat)
    n = made.sum(axis=1)
    if np.any(n == 0):
        raise ValueError("the synthetic animal made no choice at some interval")
    p = (flat == Action.LONG).sum(axis=1) / n
    return Behaviour(x, p.astype(np.float64), n.astype(np.int64), True)


def plot_fit(result: FitResult, path: str | Path) -> Path:
    """Data (with Wilson 95 % intervals) vs the fitted model's P(Long); written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from chronoception.analysis import wilson_interval
    from chronoception.io import atomic_path

    b = result.behaviour
    lo, hi = wilson_interval(b.n_long, b.n_trials.astype(np.float64))
    fig, ax = plt.subplots(figsize=(5.0, 3.6), dpi=120)
    ax.errorbar(
        b.interval_s,
        b.p_long,
        yerr=[b.p_long - lo, hi - b.p_long],
        fmt="o",
        color="C3",
        label="data" + ("" if b.counts_given else " (assumed n)"),
        capsize=2,
    )
    prm = result.parameters
    ax.plot(
        b.interval_s,
        result.fitted_p_long,
        "-s",
        color="C0",
        ms=4,
        label=f"model M={int(prm['sensors'])}, N={int(prm['frames'])}, "
        f"beta={float(prm['beta']):g}, boundary {prm['boundary']}, lapse {float(prm['lapse']):g}",
    )
    ax.axvline(1.5, color="0.7", lw=0.8, ls="--")
    ax.set_xlabel("interval [s]")
    ax.set_ylabel("P(Long)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"fit: RMSE {result.rmse:.3f}")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    target = Path(path)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return target

"""Psychometric fits users can trust: guess and lapse rates, intervals, goodness of fit, flags.

:func:`fit_psychometric` fits P(Long | x) = gamma + (1 - gamma - lambda) F((x - PSE) / sigma)
(the parameterisation of :mod:`chronoception.analysis.sigmoids`: PSE = the function's
midpoint, psignifit's threshold at ``thresh_PC = 0.5``; sigma = the SD of F; Weber
fraction = sigma / PSE) by binomial maximum likelihood (Wichmann & Hill 2001a), with

* a cumulative-Gaussian or a logistic F;
* a guess rate gamma and a lapse rate lambda each fixed (default 0), free (in
  [0, cap], cap 0.5 unless given, as psignifit's bounds) or, for the guess rate, equal to
  the lapse rate (psignifit's "equal asymptote": lapses that are coin flips);
* 95 % intervals for the PSE, sigma and the Weber fraction by profile likelihood (the
  default) or a seeded parametric bootstrap (Wichmann & Hill 2001b);
* the deviance against the saturated model and its chi-square p-value (plus the bootstrap
  p-value when bootstrapping), and
* **flags** when the data do not constrain the fit (all answers equal, a step, the PSE
  outside the tested intervals, sigma larger than the tested range, an interval reaching
  the edge of the search region, too few trials or levels, a rate at its cap), raised as
  a :class:`PsychometricFitWarning` (or an error, or nothing: ``on_unconstrained``).

The package's PSE is the PSE of this fit with its defaults (cumulative Gaussian, no
guess or lapse rate): :func:`point_of_subjective_equality` returns it, or NaN when it
falls outside the tested intervals (no PSE: the curve does not cross its midpoint there).

Optimiser: for two free parameters, Nelder-Mead in (PSE, log sigma) from (median
interval, range / 4) -- the package's historic fit, kept so that earlier results
reproduce bit for bit -- and Levenberg-Marquardt from the best point of a grid
(:mod:`.binomial_fit`); with free asymptotes Levenberg-Marquardt from the grid and from
a start with small asymptotes. The higher likelihood wins (the first candidate unless
another beats it by more than 1e-6 in log-likelihood); a candidate outside the search
region of :func:`.binomial_fit.search_box` (PSE within the tested range +- 2 ranges,
sigma up to 10 ranges) is discarded, so a flat curve ends at the region's edge, flagged.

How this maps onto psignifit 4 (Schütt et al. 2016), which the tests compare against:
a plain ML no-lapse cumulative Gaussian is ``psignifit(data, sigmoid="norm",
experiment_type="yes/no", fixed_parameters={"lambda": 0, "gamma": 0, "eta": 0},
priors={"threshold": flat, "width": flat})`` (its MAP under flat priors is the ML
estimate); its ``threshold`` is the PSE and its ``width`` is ``width_factor * sigma``.

References
----------
Wichmann, F. A. & Hill, N. J. (2001a). The psychometric function: I. Fitting, sampling,
and goodness of fit. *Perception & Psychophysics* 63(8), 1293-1313.
Wichmann, F. A. & Hill, N. J. (2001b). The psychometric function: II. Bootstrap-based
confidence intervals and sampling. *Perception & Psychophysics* 63(8), 1314-1329.
Schütt, H. H., Harmeling, S., Macke, J. H. & Wichmann, F. A. (2016). Painfree and
accurate Bayesian estimation of psychometric functions for (potentially) overdispersed
data. *Vision Research* 122, 105-123.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize
from scipy.stats import chi2

from ..arrays import FloatArray
from . import binomial_fit as bf
from .sigmoids import Sigmoid, check_sigmoid, psychometric_function, sigmoid_cdf, width_factor

__all__ = [
    "FLAGS",
    "Interval",
    "PsychometricFit",
    "PsychometricFitWarning",
    "fit_cumulative_gaussian",
    "fit_psychometric",
    "point_of_subjective_equality",
]

#: every flag a fit can carry, and what it means
FLAGS: dict[str, str] = {
    "all_equal_responses": "every trial got the same answer, so the curve has no slope to fit",
    "complete_separation": (
        "only 'short' below some interval and only 'long' above it: a step, so sigma is "
        "not bounded below and the PSE only known to lie between two intervals"
    ),
    "too_few_levels": "fewer tested intervals than free parameters + 1 (no goodness of fit)",
    "too_few_trials": "fewer than 10 trials per free parameter",
    "pse_outside_range": "the PSE lies outside the tested intervals",
    "sigma_exceeds_range": "sigma exceeds the tested range: the curve is nearly flat over it",
    "guess_at_bound": "the guess rate sits at its cap",
    "lapse_at_bound": "the lapse rate sits at its cap",
    "pse_interval_open": "the PSE's interval reaches the edge of the search region",
    "sigma_interval_open": "sigma's interval reaches the edge of the search region",
    "weber_interval_open": "the Weber fraction's interval reaches the edge of the search region",
    "estimate_outside_interval": "an interval does not contain its estimate",
    "not_converged": "the optimiser did not converge",
}

#: trials per free parameter below which ``too_few_trials`` is flagged (a rule of thumb)
MIN_TRIALS_PER_PARAMETER = 10


class PsychometricFitWarning(UserWarning):
    """The data do not constrain a psychometric fit (see :data:`FLAGS`)."""


@dataclass(frozen=True)
class Interval:
    """A confidence interval [low, high]; an open side is at the edge of the search region."""

    low: float
    high: float

    @property
    def width(self) -> float:
        return self.high - self.low

    def contains(self, value: float) -> bool:
        return bool(self.low <= value <= self.high)

    def to_list(self) -> list[float]:
        return [float(self.low), float(self.high)]


@dataclass(frozen=True)
class PsychometricFit:
    """A fitted psychometric function (parameterisation: :mod:`.sigmoids`).

    Attributes
    ----------
    pse_s, sigma_s : float
        The function's midpoint and the SD of its sigmoid (s).
    method : str
        "binomial maximum likelihood" (with trial counts) or "least squares" (without).
    sigmoid : str
        "cumulative_gaussian" or "logistic".
    guess_rate, lapse_rate : float
        gamma (lower asymptote) and lambda (1 - upper asymptote), fitted or fixed.
    free_parameters : tuple of str
        The fitted ones among "pse_s", "sigma_s", "guess_rate", "lapse_rate".
    tested_range_s : (float, float)
        The shortest and longest tested interval.
    n_trials_total : float
        Trials fitted (NaN for least squares).
    log_likelihood : float
        The binomial log-likelihood at the fit, binomial coefficients included.
    deviance, deviance_dof, deviance_p_value : float, int, float
        2 (l_saturated - l), its degrees of freedom (levels - free parameters) and its
        asymptotic chi-square p-value (small: the function does not describe the data,
        or the trials are overdispersed; the intervals are then too narrow).
    bootstrap_deviance_p_value : float
        Share of bootstrap deviances at least as large (Wichmann & Hill 2001a); NaN
        unless the intervals were bootstrapped.
    ci_method, ci_level : str, float
        "profile likelihood", "parametric bootstrap" or "" (none), and the level.
    pse_ci_s, sigma_ci_s, weber_ci : Interval or None
        The intervals of the PSE, sigma and the Weber fraction (None without intervals;
        ``weber_ci`` also None unless the intervals and the PSE are positive).
    flags : tuple of str
        Keys of :data:`FLAGS`: why the data may not constrain the fit. Empty when fine.
    """

    pse_s: float
    sigma_s: float
    method: str
    sigmoid: Sigmoid = "cumulative_gaussian"
    guess_rate: float = 0.0
    lapse_rate: float = 0.0
    free_parameters: tuple[str, ...] = ("pse_s", "sigma_s")
    tested_range_s: tuple[float, float] = (math.nan, math.nan)
    n_trials_total: float = math.nan
    log_likelihood: float = math.nan
    deviance: float = math.nan
    deviance_dof: int = 0
    deviance_p_value: float = math.nan
    bootstrap_deviance_p_value: float = math.nan
    ci_method: str = ""
    ci_level: float = math.nan
    pse_ci_s: Interval | None = None
    sigma_ci_s: Interval | None = None
    weber_ci: Interval | None = None
    flags: tuple[str, ...] = ()

    @property
    def weber_fraction(self) -> float:
        """sigma / PSE."""
        return self.sigma_s / self.pse_s

    @property
    def constrained(self) -> bool:
        """True when no flag was raised."""
        return not self.flags

    @property
    def pse_in_range(self) -> bool:
        """True when the PSE lies within the tested intervals."""
        return bool(self.tested_range_s[0] <= self.pse_s <= self.tested_range_s[1])

    def width_s(self, alpha: float = 0.05) -> float:
        """psignifit's width: the span from F = alpha to F = 1 - alpha (s)."""
        return width_factor(self.sigmoid, alpha) * self.sigma_s

    def p_long(self, intervals_s: ArrayLike) -> FloatArray:
        """The fitted P(Long) at ``intervals_s``."""
        return psychometric_function(
            intervals_s, self.pse_s, self.sigma_s, self.guess_rate, self.lapse_rate, self.sigmoid
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (intervals as [low, high])."""
        ci = {
            name: (None if value is None else value.to_list())
            for name, value in (
                ("pse_s", self.pse_ci_s),
                ("sigma_s", self.sigma_ci_s),
                ("weber_fraction", self.weber_ci),
            )
        }
        return {
            "pse_s": self.pse_s,
            "sigma_s": self.sigma_s,
            "weber_fraction": self.weber_fraction,
            "guess_rate": self.guess_rate,
            "lapse_rate": self.lapse_rate,
            "sigmoid": self.sigmoid,
            "method": self.method,
            "free_parameters": list(self.free_parameters),
            "log_likelihood": self.log_likelihood,
            "deviance": self.deviance,
            "deviance_dof": self.deviance_dof,
            "deviance_p_value": self.deviance_p_value,
            "ci": {"method": self.ci_method, "level": self.ci_level, **ci},
            "flags": list(self.flags),
        }


def _rate(value: float | str, name: str, allowed: tuple[str, ...]) -> float | str:
    if isinstance(value, str):
        if value not in allowed:
            raise ValueError(
                f"{name} must be a number or one of {', '.join(allowed)}, got {value!r}"
            )
        return value
    rate = float(value)
    if not 0.0 <= rate < 0.5:
        raise ValueError(f"a fixed {name} must be in [0, 0.5), got {value}")
    return rate


def _spec(
    sigmoid: str,
    guess_rate: float | str,
    lapse_rate: float | str,
    guess_max: float,
    lapse_max: float,
) -> bf.ModelSpec:
    check_sigmoid(sigmoid)
    guess = _rate(guess_rate, "guess_rate", ("free", "equal"))
    lapse = _rate(lapse_rate, "lapse_rate", ("free",))
    for name, cap in (("guess_max", guess_max), ("lapse_max", lapse_max)):
        if not 0.0 < cap <= 0.5:
            raise ValueError(f"{name} must be in (0, 0.5], got {cap}")
    tied = guess == "equal"
    if tied and lapse != "free":
        raise ValueError(
            "guess_rate='equal' ties the guess rate to a free lapse rate: pass "
            "lapse_rate='free' (or give both rates as numbers)"
        )
    return bf.ModelSpec(
        sigmoid=sigmoid,  # type: ignore[arg-type]
        guess=None if isinstance(guess, str) else guess,
        lapse=None if isinstance(lapse, str) else lapse,
        tied=tied,
        guess_max=lapse_max if tied else guess_max,
        lapse_max=lapse_max,
    )


def _validate(
    intervals_s: ArrayLike, p_long: ArrayLike, n_trials: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    x = np.asarray(intervals_s, dtype=np.float64)
    p = np.asarray(p_long, dtype=np.float64)
    if x.ndim != 1 or x.shape != p.shape or x.size < 2:
        raise ValueError("need 1-D 'intervals_s' and 'p_long' of equal length >= 2")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(p))) or np.any((p < 0) | (p > 1)):
        raise ValueError("'p_long' must be probabilities in [0, 1] at finite intervals")
    if np.unique(x).size < 2:
        raise ValueError("a psychometric fit needs at least 2 distinct intervals")
    if n_trials is None:
        return x, p, None
    n = np.asarray(n_trials, dtype=np.float64)
    if n.shape != x.shape or not np.all(np.isfinite(n)) or np.any(n <= 0):
        raise ValueError("'n_trials' must be positive, one per interval")
    return x, p, n


def _nelder_mead(
    x: FloatArray, p: FloatArray, n: FloatArray | None, spec: bf.ModelSpec
) -> tuple[FloatArray, float, bool]:
    """The historic two-parameter fit: Nelder-Mead in (PSE, log sigma) from (median
    interval, range / 4). Returns theta (4), its log-likelihood kernel (NaN for least
    squares) and whether it converged."""
    g, lam = spec.guess or 0.0, spec.lapse or 0.0
    affine = g != 0.0 or lam != 0.0

    def curve(theta: FloatArray) -> FloatArray:
        f = sigmoid_cdf((x - theta[0]) / math.exp(theta[1]), spec.sigmoid)
        return g + (1.0 - g - lam) * f if affine else f

    span = float(np.ptp(x)) or 1.0
    start = np.array([float(np.median(x)), math.log(span / 4)])
    objective: Callable[[FloatArray], float]
    if n is not None:
        k = p * n

        def nll(theta: FloatArray) -> float:
            q = np.clip(curve(theta), bf.EPS, 1 - bf.EPS)
            return float(-(k * np.log(q) + (n - k) * np.log1p(-q)).sum())

        objective = nll
    else:

        def sse(theta: FloatArray) -> float:
            return float(((curve(theta) - p) ** 2).sum())

        objective = sse
    res = minimize(objective, start, method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-12})
    theta = np.array([float(res.x[0]), float(res.x[1]), g, lam])
    return theta, (-float(res.fun) if n is not None else math.nan), bool(res.success)


def _maximum_likelihood(
    x: FloatArray, k: FloatArray, n: FloatArray, spec: bf.ModelSpec
) -> tuple[FloatArray, float, bool]:
    """theta (4), its log-likelihood kernel and convergence: the best of the candidates
    (module docstring)."""
    box = bf.search_box(x, spec)
    starts = [bf.grid_start(x, k[None], n[None], spec, box)[0]]
    candidates: list[tuple[FloatArray, float, bool]] = []
    if spec.n_free == 2:
        candidates.append(_nelder_mead(x, k / n, n, spec))
    else:
        span = float(np.ptp(x))
        small = np.array([float(np.median(x)), math.log(span / 4), 0.01, 0.01])
        starts.append(np.where(spec.free, small, box.lower))
    theta, ll, ok = bf.fit_batch(
        x,
        k[None].repeat(len(starts), 0),
        n[None].repeat(len(starts), 0),
        np.array(starts),
        spec,
        box,
    )
    candidates += [(theta[i], float(ll[i]), bool(ok[i])) for i in range(len(starts))]
    # a candidate that left the search region (Nelder-Mead is unbounded) is discarded
    inside = [c for c in candidates if np.all((c[0] >= box.lower) & (c[0] <= box.upper))]
    best = inside[0]
    for cand in inside[1:]:
        if cand[1] > best[1] + 1e-6:
            best = cand
    return best


def _data_flags(x: FloatArray, p: FloatArray, n: FloatArray | None, n_free: int) -> list[str]:
    flags = []
    if np.all(p == 0.0) or np.all(p == 1.0):
        flags.append("all_equal_responses")
    else:
        order = np.argsort(x, kind="stable")
        ps = p[order]
        if np.all((ps == 0.0) | (ps == 1.0)) and np.all(np.diff(ps) >= 0):
            flags.append("complete_separation")
    if np.unique(x).size < n_free + 1:
        flags.append("too_few_levels")
    if n is not None and n.sum() < MIN_TRIALS_PER_PARAMETER * n_free:
        flags.append("too_few_trials")
    return flags


def _profile_intervals(
    x: FloatArray,
    k: FloatArray,
    n: FloatArray,
    theta: FloatArray,
    spec: bf.ModelSpec,
    level: float,
) -> tuple[dict[str, Interval | None], list[str]]:
    out: dict[str, Interval | None] = {"pse": None, "sigma": None, "weber": None}
    flags: list[str] = []
    jobs: list[tuple[str, bool, int]] = [("pse", False, 0), ("sigma", False, 1)]
    if x.min() > 0.0 and theta[0] > 0.0:
        jobs.append(("weber", True, 1))
    for name, weber, coordinate in jobs:
        box = bf.search_box(x, spec, weber)
        th = np.clip(bf.to_parametrisation(theta[None], weber), box.lower, box.upper)
        ll = bf.log_likelihood_kernel(bf.model_probabilities(th, x, spec, weber), k[None], n[None])
        lo, hi, lo_open, hi_open = bf.profile_interval(
            x, k[None], n[None], th, ll, spec, box, coordinate, level
        )
        low, high = float(lo[0]), float(hi[0])
        if coordinate == 1:
            low, high = math.exp(low), math.exp(high)
        out[name] = Interval(low, high)
        if lo_open[0] or hi_open[0]:
            flags.append(f"{name}_interval_open")
    return out, flags


def _bootstrap_intervals(
    x: FloatArray,
    n: FloatArray,
    theta: FloatArray,
    spec: bf.ModelSpec,
    level: float,
    n_samples: int,
    seed: int,
    observed_deviance: float,
) -> tuple[dict[str, Interval | None], list[str], float]:
    box = bf.search_box(x, spec)
    th = np.clip(theta, box.lower, box.upper)
    psi = bf.model_probabilities(th[None], x, spec, False)[0]
    reps, dev, _ = bf.parametric_bootstrap(
        x, np.round(n), psi, th, spec, box, n_samples, np.random.default_rng(seed)
    )
    tail = (1.0 - level) / 2.0
    pse, sigma = reps[:, 0], np.exp(reps[:, 1])
    values = {"pse": pse, "sigma": sigma, "weber": sigma / pse if x.min() > 0 else None}
    out: dict[str, Interval | None] = {}
    for name, v in values.items():
        out[name] = (
            None if v is None else Interval(*(float(q) for q in np.quantile(v, [tail, 1 - tail])))
        )
    flags = []
    for name, j in (("pse", 0), ("sigma", 1)):
        at_edge = (reps[:, j] <= box.lower[j] + 1e-9) | (reps[:, j] >= box.upper[j] - 1e-9)
        if at_edge.mean() > tail:  # the Weber fraction is their ratio
            flags += [f"{name}_interval_open", "weber_interval_open"]
    return out, sorted(set(flags)), float(np.mean(dev >= observed_deviance))


def _fit(
    intervals_s: ArrayLike,
    p_long: ArrayLike,
    n_trials: ArrayLike | None,
    sigmoid: str,
    guess_rate: float | str,
    lapse_rate: float | str,
    guess_max: float,
    lapse_max: float,
    ci: str | None,
    level: float,
    n_bootstrap: int,
    seed: int,
    on_unconstrained: str,
) -> PsychometricFit:
    """:func:`fit_psychometric` without the warning."""
    x, p, n = _validate(intervals_s, p_long, n_trials)
    spec = _spec(sigmoid, guess_rate, lapse_rate, guess_max, lapse_max)
    if ci not in ("profile", "bootstrap", None):
        raise ValueError(f"ci must be 'profile', 'bootstrap' or None, got {ci!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if ci == "bootstrap" and n_bootstrap < 10:
        raise ValueError(f"n_bootstrap must be >= 10, got {n_bootstrap}")
    if on_unconstrained not in ("warn", "raise", "ignore"):
        raise ValueError(
            f"on_unconstrained must be 'warn', 'raise' or 'ignore', got {on_unconstrained!r}"
        )
    names = ("pse_s", "sigma_s", "guess_rate", "lapse_rate")
    free = tuple(name for name, f in zip(names, spec.free, strict=True) if f)
    if spec.tied:
        free = (*free[:2], "guess_rate", "lapse_rate")
    flags = _data_flags(x, p, n, spec.n_free)
    tested = (float(x.min()), float(x.max()))
    fields: dict[str, Any] = {}
    if n is None:
        if spec.n_free != 2:
            raise ValueError("fitting a guess or lapse rate needs trial counts ('n_trials')")
        theta, _, ok = _nelder_mead(x, p, None, spec)
        method = "least squares"
    else:
        k = p * n
        theta, ll_kernel, ok = _maximum_likelihood(x, k, n, spec)
        psi = bf.model_probabilities(theta[None], x, spec, False)
        dev = float(bf.deviance(psi, k[None], n[None])[0])
        dof = x.size - spec.n_free
        fields.update(
            n_trials_total=float(n.sum()),
            log_likelihood=ll_kernel + float(bf.log_binomial_coefficients(k, n)),
            deviance=dev,
            deviance_dof=dof,
            deviance_p_value=float(chi2.sf(dev, dof)) if dof > 0 else math.nan,
        )
        method = "binomial maximum likelihood"
        if ci == "profile":
            intervals, ci_flags = _profile_intervals(x, k, n, theta, spec, level)
            fields.update(ci_method="profile likelihood")
        elif ci == "bootstrap":
            intervals, ci_flags, p_boot = _bootstrap_intervals(
                x, n, theta, spec, level, n_bootstrap, seed, dev
            )
            fields.update(ci_method="parametric bootstrap", bootstrap_deviance_p_value=p_boot)
        if ci is not None:
            fields.update(
                ci_level=level,
                pse_ci_s=intervals["pse"],
                sigma_ci_s=intervals["sigma"],
                weber_ci=intervals["weber"],
            )
            flags += ci_flags
    pse, sigma = float(theta[0]), math.exp(float(theta[1]))
    fit = PsychometricFit(
        pse_s=pse,
        sigma_s=sigma,
        method=method,
        sigmoid=spec.sigmoid,
        guess_rate=float(theta[2]),
        lapse_rate=float(theta[3]),
        free_parameters=free,
        tested_range_s=tested,
        **fields,
    )
    if not fit.pse_in_range:
        flags.append("pse_outside_range")
    if sigma > tested[1] - tested[0]:
        flags.append("sigma_exceeds_range")
    if spec.guess is None and not spec.tied and fit.guess_rate >= spec.guess_max - 1e-6:
        flags.append("guess_at_bound")
    if spec.lapse is None and fit.lapse_rate >= spec.lapse_max - 1e-6:
        flags.append("lapse_at_bound")
    pairs = ((fit.pse_ci_s, pse), (fit.sigma_ci_s, sigma), (fit.weber_ci, fit.weber_fraction))
    if any(ci is not None and not ci.contains(value) for ci, value in pairs):
        flags.append("estimate_outside_interval")
    if not ok:
        flags.append("not_converged")
    ordered = tuple(f for f in FLAGS if f in flags)
    return PsychometricFit(**{**fit.__dict__, "flags": ordered})


def fit_psychometric(
    intervals_s: ArrayLike,
    p_long: ArrayLike,
    n_trials: ArrayLike | None = None,
    *,
    sigmoid: Sigmoid = "cumulative_gaussian",
    guess_rate: float | Literal["free", "equal"] = 0.0,
    lapse_rate: float | Literal["free"] = 0.0,
    guess_max: float = 0.5,
    lapse_max: float = 0.5,
    ci: Literal["profile", "bootstrap"] | None = "profile",
    level: float = 0.95,
    n_bootstrap: int = 1000,
    seed: int = 0,
    on_unconstrained: Literal["warn", "raise", "ignore"] = "warn",
) -> PsychometricFit:
    """Fit a psychometric function to P(Long) by interval (module docstring).

    Parameters
    ----------
    intervals_s : array [L]
        Tested intervals (s), at least 2 distinct.
    p_long : array [L]
        Share of "long" choices at each interval.
    n_trials : array [L], optional
        Trials at each interval: binomial maximum likelihood. Without counts (points read
        off a figure) least squares, with no likelihood, deviance or intervals; assume a
        count (e.g. 100 per interval) to get them.
    sigmoid : {"cumulative_gaussian", "logistic"}
    guess_rate : float, "free" or "equal"
        gamma fixed (default 0), fitted in [0, guess_max], or equal to the lapse rate.
    lapse_rate : float or "free"
        lambda fixed (default 0) or fitted in [0, lapse_max].
    guess_max, lapse_max : float
        Caps of the fitted rates, in (0, 0.5] (psignifit's bounds are 0.5).
    ci : {"profile", "bootstrap"} or None
        Likelihood-ratio intervals (default), percentile intervals of a parametric
        bootstrap with ``n_bootstrap`` samples drawn with ``seed``, or none.
    level : float
        Confidence level of the intervals.
    on_unconstrained : {"warn", "raise", "ignore"}
        What to do when the fit carries flags: a :class:`PsychometricFitWarning`, a
        ValueError, or nothing (the flags stay on the result).

    Returns
    -------
    PsychometricFit

    Raises
    ------
    ValueError
        On malformed input, a free rate without trial counts, or (``on_unconstrained=
        "raise"``) an unconstrained fit.
    """
    return _checked(
        _fit(
            intervals_s,
            p_long,
            n_trials,
            sigmoid,
            guess_rate,
            lapse_rate,
            guess_max,
            lapse_max,
            ci,
            level,
            n_bootstrap,
            seed,
            on_unconstrained,
        ),
        on_unconstrained,
    )


def _checked(fit: PsychometricFit, on_unconstrained: str, stacklevel: int = 3) -> PsychometricFit:
    """Warn about (or raise on) a flagged fit, pointing at the caller's caller."""
    if fit.flags and on_unconstrained != "ignore":
        message = _unconstrained_message(fit)
        if on_unconstrained == "raise":
            raise ValueError(message)
        warnings.warn(message, PsychometricFitWarning, stacklevel=stacklevel)
    return fit


def _unconstrained_message(fit: PsychometricFit) -> str:
    lo, hi = fit.tested_range_s
    return (
        f"the data do not constrain the psychometric fit (PSE {fit.pse_s:.4g} s, sigma "
        f"{fit.sigma_s:.4g} s, tested {lo:g}-{hi:g} s): "
        + "; ".join(FLAGS[f] for f in fit.flags)
        + ". Treat the PSE and Weber fraction as undetermined, or collect more trials."
    )


def fit_cumulative_gaussian(
    intervals_s: ArrayLike,
    p_long: ArrayLike,
    n_trials: ArrayLike | None = None,
    *,
    ci: Literal["profile", "bootstrap"] | None = "profile",
    level: float = 0.95,
    n_bootstrap: int = 1000,
    seed: int = 0,
    on_unconstrained: Literal["warn", "raise", "ignore"] = "warn",
) -> PsychometricFit:
    """Fit P(Long) = Phi((x - PSE) / sigma), no guess or lapse rate: :func:`fit_psychometric`
    with its defaults, the fit behind every PSE and Weber fraction the package reports
    (the other arguments as there)."""
    fit = _fit(
        intervals_s,
        p_long,
        n_trials,
        "cumulative_gaussian",
        0.0,
        0.0,
        0.5,
        0.5,
        ci,
        level,
        n_bootstrap,
        seed,
        on_unconstrained,
    )
    return _checked(fit, on_unconstrained)


def point_of_subjective_equality(
    intervals_s: ArrayLike, p_long: ArrayLike, n_trials: ArrayLike | None = None
) -> float:
    """The package's PSE: the midpoint of :func:`fit_cumulative_gaussian`, or NaN when it
    lies outside the tested intervals (the curve does not cross its midpoint there) or
    fewer than 2 distinct intervals were tested."""
    x, p = np.asarray(intervals_s, dtype=np.float64), np.asarray(p_long, dtype=np.float64)
    if x.shape == p.shape and x.ndim == 1 and np.unique(x).size < 2:
        return math.nan
    fit = fit_cumulative_gaussian(intervals_s, p_long, n_trials, ci=None, on_unconstrained="ignore")
    return fit.pse_s if fit.pse_in_range else math.nan

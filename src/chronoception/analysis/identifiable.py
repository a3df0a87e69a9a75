"""What a psychometric curve can pin down about perception: identifiable combinations.

A timer that reads N frames of M sensors perceives an interval with a spread that, for
independent sensors, is about ``CV = sqrt(2 / ((N - 1) M))`` (each of the N - 1 frame
increments of each sensor carries about half a unit of Fisher information about the log
duration; the project's estimator tests hold the estimates to it). A psychometric curve
sees perception only through that spread, so the number of sensors M and the number of
frames N enter it only through the *effective evidence* ``(N - 1) M``: cells of a grid
with equal products predict the same curve, and a fit that reports M and N separately
reports one of many equally good pairs. This module holds the pure functions the fits
use to report what *is* identified instead:

* :func:`effective_evidence` and :func:`perceptual_cv` - the combination and the
  perceptual CV (Weber fraction of perception) it implies in theory;
* :func:`weber_fraction` - the Weber fraction of perception measured from perceived
  durations (spread over mean), which also carries what the theory leaves out (sensors
  that are not independent, calibration error);
* :func:`percentile_interval` - bootstrap percentile intervals of a combination's values
  at the replicates' refits;
* :func:`profile_set` - the profile-likelihood set of a combination over a grid;
* :func:`width_fraction` - an interval's width as a share of the range the grid spans;
* :func:`pooled_curve_se` - the standard error of a simulated cell's pooled P(Long) from
  its agents' spread (what more agents per cell would shrink).

This module imports nothing from the rest of the package.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import chi2

from ..arrays import FloatArray

__all__ = [
    "effective_evidence",
    "percentile_interval",
    "perceptual_cv",
    "pooled_curve_se",
    "profile_set",
    "weber_fraction",
    "width_fraction",
]


def effective_evidence(sensors: ArrayLike, frames: ArrayLike) -> FloatArray:
    """The effective evidence ``(N - 1) M`` of ``frames`` N per estimate of ``sensors`` M.

    Raises ``ValueError`` unless M >= 1 and N >= 2.
    """
    m = np.asarray(sensors, dtype=np.float64)
    n = np.asarray(frames, dtype=np.float64)
    if np.any(~np.isfinite(m) | (m < 1)) or np.any(~np.isfinite(n) | (n < 2)):
        raise ValueError("effective evidence needs sensors >= 1 and frames >= 2")
    out: FloatArray = (n - 1.0) * m
    return out


def perceptual_cv(evidence: ArrayLike) -> FloatArray:
    """The CV of the perceived duration that effective evidence ``(N - 1) M`` implies for
    independent sensors: ``sqrt(2 / ((N - 1) M))``."""
    e = np.asarray(evidence, dtype=np.float64)
    if np.any(~np.isfinite(e) | (e <= 0)):
        raise ValueError("effective evidence must be > 0")
    out: FloatArray = np.sqrt(2.0 / e)
    return out


def weber_fraction(perceived_s: ArrayLike, intervals_s: ArrayLike) -> float:
    """The Weber fraction of perception: the perceived durations' SD over their mean at
    each interval, averaged over the intervals.

    Parameters
    ----------
    perceived_s : array [K, I, T]
        Perceived durations of K agents at I intervals, T trials each (pooled over agents
        and trials per interval).
    intervals_s : array [I]
        The true intervals (they only check the shape).
    """
    tau = np.asarray(perceived_s, dtype=np.float64)
    x = np.asarray(intervals_s, dtype=np.float64)
    if tau.ndim != 3 or x.ndim != 1 or tau.shape[1] != x.size or tau[:, 0].size < 2:
        raise ValueError("'perceived_s' must be [K, I, T] with K T >= 2 and I = len(intervals_s)")
    if not np.all(np.isfinite(tau)) or np.any(tau <= 0):
        raise ValueError("'perceived_s' must be finite and > 0")
    pooled = np.moveaxis(tau, 1, 0).reshape(x.size, -1)
    return float(np.mean(pooled.std(axis=1, ddof=1) / pooled.mean(axis=1)))


def percentile_interval(values: ArrayLike, level: float = 0.95) -> tuple[float, float]:
    """The central ``level`` percentile interval of bootstrap ``values`` (replicates'
    refitted values of one quantity; ``inverted_cdf``: endpoints are values taken)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError("need at least one finite bootstrap value")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(v, [tail, 1.0 - tail], method="inverted_cdf")
    return float(lo), float(hi)


def profile_set(
    values: ArrayLike, log_likelihood: ArrayLike, level: float = 0.95
) -> tuple[float, float]:
    """Hull of the profile-likelihood ``level`` set of a quantity over a grid.

    ``values[g]`` is the quantity at grid point g and ``log_likelihood[g]`` the point's
    log-likelihood. The profile log-likelihood of a value v is the best log-likelihood
    among the points where the quantity is v; the set holds the values whose profile is
    within ``chi2_1(level) / 2`` (1.92 at 95 %) of the best (Wilks). Returns the smallest
    and the largest value of the set.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    ll = np.asarray(log_likelihood, dtype=np.float64).ravel()
    if v.size == 0 or v.shape != ll.shape:
        raise ValueError("'values' and 'log_likelihood' must be non-empty and of one shape")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    unique, inverse = np.unique(v, return_inverse=True)
    profile = np.full(unique.size, -np.inf)
    np.maximum.at(profile, inverse, ll)
    inside = unique[profile >= profile.max() - chi2.ppf(level, 1) / 2.0]
    return float(inside.min()), float(inside.max())


def width_fraction(
    interval: tuple[float, float], grid_values: ArrayLike, *, log: bool = False
) -> float:
    """Width of ``interval`` as a share of the range of ``grid_values`` (on a log scale
    with ``log``); NaN when the grid holds one value (no range to share)."""
    g = np.asarray(grid_values, dtype=np.float64).ravel()
    lo, hi = float(interval[0]), float(interval[1])
    if g.size == 0 or not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise ValueError(f"need grid values and an interval lo <= hi, got {interval}")
    if log:
        if g.min() <= 0 or lo <= 0:
            raise ValueError("a log-scale width needs positive values")
        span = math.log(g.max() / g.min())
        width = math.log(hi / lo)
    else:
        span = float(g.max() - g.min())
        width = hi - lo
    return width / span if span > 0 else math.nan


def pooled_curve_se(n_long: ArrayLike, n_choice: ArrayLike) -> FloatArray:
    """Standard error of a cell's pooled P(Long) at each interval, from its agents' spread.

    The pooled estimate is the ratio ``P = sum_k L_k / sum_k C_k`` over the K agents
    (L long choices of C choices each); with the agents as independent clusters its
    variance is ``K / (K - 1) sum_k (L_k - P C_k)^2 / (sum_k C_k)^2`` (the ratio
    estimator's linearised variance, Cochran 1977, eq. 6.13). It holds both the
    agents' own binomial noise and how much agents of one cell differ, which for
    trained agents is most of it; it shrinks as 1 / sqrt(K).

    Parameters
    ----------
    n_long, n_choice : array [..., K, I]
        Long choices and choices per agent and interval.

    Returns
    -------
    array [..., I]
        The SE per interval (NaN where no agent chose; 0 with one agent, or where every
        agent chose alike, e.g. none long: no spread seen, not no noise).
    """
    long = np.asarray(n_long, dtype=np.float64)
    made = np.asarray(n_choice, dtype=np.float64)
    if long.shape != made.shape or long.ndim < 2:
        raise ValueError("'n_long' and 'n_choice' must be [..., K, I] of one shape")
    if np.any(long < 0) or np.any(long > made):
        raise ValueError("need 0 <= n_long <= n_choice")
    k = long.shape[-2]
    total = made.sum(axis=-2)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = long.sum(axis=-2) / total
        spread = ((long - p[..., None, :] * made) ** 2).sum(axis=-2)
        out: FloatArray = np.sqrt(spread * (k / (k - 1) if k > 1 else 0.0)) / total
    return out

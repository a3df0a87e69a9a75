"""Psychometric curves: P(Long) by interval with binomial intervals, and the mice's curve.

The one psychometric curve of the package: :func:`psychometric_curve` groups trial-level
choices by interval; fits of a psychometric function to it (and the package's PSE) are in
:mod:`chronoception.analysis.psychometric_fit`. This module imports nothing from the
rest of the package, so every stage may use it.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import norm

from ..arrays import FloatArray

__all__ = [
    "PsychometricCurve",
    "load_mouse_reference",
    "psychometric_curve",
    "rmse_at_reference",
    "wilson_interval",
]


@dataclass(frozen=True)
class PsychometricCurve:
    """P(Long) per interval with Wilson 95 % binomial intervals.

    ``n_trials`` is None for reference points without counts (then no intervals).
    """

    intervals_s: FloatArray
    p_long: FloatArray
    n_trials: NDArray[np.int64] | None = None
    ci_low: FloatArray | None = None
    ci_high: FloatArray | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "intervals_s": [float(v) for v in self.intervals_s],
            "p_long": [float(v) for v in self.p_long],
        }
        if self.n_trials is not None:
            out["n_trials"] = [int(v) for v in self.n_trials]
        if self.ci_low is not None and self.ci_high is not None:
            out["ci95"] = [
                [float(a), float(b)] for a, b in zip(self.ci_low, self.ci_high, strict=True)
            ]
        return out


def wilson_interval(
    k: FloatArray, n: FloatArray, level: float = 0.95
) -> tuple[FloatArray, FloatArray]:
    """Wilson score interval for k successes in n trials (Wilson 1927)."""
    z = float(norm.isf((1 - level) / 2))
    p = k / n
    denom = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)


def psychometric_curve(intervals_s: ArrayLike, chose_long: ArrayLike) -> PsychometricCurve:
    """P(Long) by distinct interval from trial-level data.

    Parameters
    ----------
    intervals_s : array [K]
        The interval of each trial (s).
    chose_long : array of bool [K]
        True where the choice was "long"; only trials that ended in a choice belong here.
    """
    x = np.asarray(intervals_s, dtype=np.float64)
    c = np.asarray(chose_long, dtype=bool)
    if x.ndim != 1 or x.shape != c.shape:
        raise ValueError("'intervals_s' and 'chose_long' must be 1-D arrays of equal length")
    if x.size == 0:
        raise ValueError("a psychometric curve needs at least one trial with a choice")
    if not np.all(np.isfinite(x)):
        raise ValueError("'intervals_s' must be finite")
    # group intervals equal up to rounding (they come from step counts x step length)
    keys = np.round(x, 9)
    levels = np.unique(keys)
    n = np.array([np.count_nonzero(keys == v) for v in levels], dtype=np.int64)
    k = np.array([np.count_nonzero(c[keys == v]) for v in levels], dtype=np.float64)
    lo, hi = wilson_interval(k, n.astype(np.float64))
    return PsychometricCurve(levels, k / n, n, lo, hi)


def rmse_at_reference(
    curve_intervals_s: ArrayLike, curve_p_long: ArrayLike, reference: PsychometricCurve
) -> float:
    """RMSE between a reference curve and another curve linearly interpolated at its intervals.

    The measure of the paper's comparison with the mice: the paper's robot points give
    0.067 by it (the paper quotes about 0.063).
    """
    xs = np.asarray(curve_intervals_s, dtype=np.float64)
    ps = np.asarray(curve_p_long, dtype=np.float64)
    order = np.argsort(xs)
    at = np.interp(reference.intervals_s, xs[order], ps[order])
    return float(np.sqrt(np.mean((at - reference.p_long) ** 2)))


def load_mouse_reference() -> PsychometricCurve:
    """The mice of Soares, Atallah & Paton (2016), as plotted in the paper (see data/README.md)."""
    text = (
        resources.files("chronoception")
        .joinpath("data/soares2016_mouse_psychometric.csv")
        .read_text()
    )
    rows = list(csv.DictReader(text.splitlines()))
    return PsychometricCurve(
        np.array([float(r["interval_s"]) for r in rows]),
        np.array([float(r["p_long"]) for r in rows]),
    )

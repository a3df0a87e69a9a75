"""Psychometric functions: a sigmoid between a guess rate and a lapse rate.

P(Long | x) = gamma + (1 - gamma - lambda) F((x - PSE) / sigma)

(Wichmann & Hill 2001a, eq. 1; Schütt et al. 2016, eq. 1). ``F`` is a cumulative
distribution function of zero mean and unit standard deviation, so for every sigmoid:

* the **PSE** (point of subjective equality) is the function's midpoint, where F = 1/2
  and P(Long) = gamma + (1 - gamma - lambda) / 2, halfway between the asymptotes; it is
  psignifit's ``threshold`` with its default ``thresh_PC = 0.5``. With gamma = lambda
  (lapses that are coin flips) P(Long | PSE) = 1/2;
* **sigma** is the standard deviation of F in seconds: the SD of the Gaussian for the
  cumulative Gaussian, and ``sigma = s pi / sqrt(3)`` for the logistic 1 / (1 + e^(-(x -
  PSE) / s)); psignifit's ``width`` (the 5 %-95 % span of F, ``width_alpha = 0.05``) is
  ``width_factor(sigmoid) * sigma`` (3.29 sigma for the Gaussian, 3.25 sigma for the
  logistic);
* the **Weber fraction** is sigma / PSE (scalar timing: constant across durations);
* gamma, the *guess rate*, is the lower asymptote (P(Long) at very short intervals) and
  lambda, the *lapse rate*, the distance of the upper asymptote from 1. A coin-flip
  lapse rate l (a share l of the choices made at random, as in ``engines.fit``) is
  gamma = lambda = l / 2.

References
----------
Wichmann, F. A. & Hill, N. J. (2001a). The psychometric function: I. Fitting, sampling,
and goodness of fit. *Perception & Psychophysics* 63(8), 1293-1313.
Schütt, H. H., Harmeling, S., Macke, J. H. & Wichmann, F. A. (2016). Painfree and
accurate Bayesian estimation of psychometric functions for (potentially) overdispersed
data. *Vision Research* 122, 105-123 (psignifit 4).
"""

from __future__ import annotations

import math
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import expit, logit, ndtr, ndtri

from ..arrays import FloatArray

Sigmoid = Literal["cumulative_gaussian", "logistic"]
SIGMOIDS: tuple[str, ...] = get_args(Sigmoid)

#: the logistic distribution of unit SD has scale sqrt(3) / pi
_LOGISTIC_SCALE = math.sqrt(3.0) / math.pi
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)

__all__ = [
    "SIGMOIDS",
    "Sigmoid",
    "check_sigmoid",
    "psychometric_function",
    "sigmoid_cdf",
    "sigmoid_pdf",
    "sigmoid_ppf",
    "width_factor",
]


def check_sigmoid(sigmoid: str) -> Sigmoid:
    """Return ``sigmoid`` if it names a sigmoid, else raise an actionable ValueError."""
    if sigmoid not in SIGMOIDS:
        raise ValueError(f"unknown sigmoid {sigmoid!r}; choose one of {', '.join(SIGMOIDS)}")
    return sigmoid  # type: ignore[return-value]


def sigmoid_cdf(z: FloatArray, sigmoid: Sigmoid) -> FloatArray:
    """F(z): the unit-SD sigmoid at standardised intervals z = (x - PSE) / sigma."""
    if sigmoid == "cumulative_gaussian":
        out: FloatArray = ndtr(z)
        return out
    out = expit(z / _LOGISTIC_SCALE)
    return out


def sigmoid_pdf(z: FloatArray, sigmoid: Sigmoid) -> FloatArray:
    """dF/dz, the density of the unit-SD sigmoid."""
    if sigmoid == "cumulative_gaussian":
        out: FloatArray = _INV_SQRT_2PI * np.exp(-0.5 * z * z)
        return out
    f = expit(z / _LOGISTIC_SCALE)
    out = f * (1.0 - f) / _LOGISTIC_SCALE
    return out


def sigmoid_ppf(p: FloatArray, sigmoid: Sigmoid) -> FloatArray:
    """F^-1(p), the standardised interval at which the unit-SD sigmoid reaches p."""
    if sigmoid == "cumulative_gaussian":
        out: FloatArray = ndtri(p)
        return out
    out = _LOGISTIC_SCALE * logit(p)
    return out


def width_factor(sigmoid: Sigmoid, alpha: float = 0.05) -> float:
    """psignifit's width / sigma: F^-1(1 - alpha) - F^-1(alpha) for the unit-SD sigmoid."""
    if not 0.0 < alpha < 0.5:
        raise ValueError(f"alpha must be in (0, 0.5), got {alpha}")
    q = sigmoid_ppf(np.array([alpha, 1.0 - alpha]), sigmoid)
    return float(q[1] - q[0])


def psychometric_function(
    intervals_s: ArrayLike,
    pse_s: float,
    sigma_s: float,
    guess_rate: float = 0.0,
    lapse_rate: float = 0.0,
    sigmoid: Sigmoid = "cumulative_gaussian",
) -> FloatArray:
    """P(Long) = gamma + (1 - gamma - lambda) F((x - PSE) / sigma) (module docstring).

    Parameters
    ----------
    intervals_s : array
        Intervals x (s).
    pse_s, sigma_s : float
        The midpoint (s) and the SD of the sigmoid (s, > 0).
    guess_rate, lapse_rate : float
        gamma and lambda, each in [0, 1) with gamma + lambda < 1.
    sigmoid : {"cumulative_gaussian", "logistic"}
    """
    check_sigmoid(sigmoid)
    if not sigma_s > 0.0:
        raise ValueError(f"sigma_s must be > 0, got {sigma_s}")
    if not (0.0 <= guess_rate < 1.0 and 0.0 <= lapse_rate < 1.0 and guess_rate + lapse_rate < 1.0):
        raise ValueError(
            f"guess and lapse rates must be in [0, 1) with a sum below 1, got {guess_rate}, "
            f"{lapse_rate}"
        )
    x = np.asarray(intervals_s, dtype=np.float64)
    f = sigmoid_cdf((x - pse_s) / sigma_s, sigmoid)
    out: FloatArray = guess_rate + (1.0 - guess_rate - lapse_rate) * f
    return out

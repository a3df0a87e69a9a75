"""The screens of a calibration: why a sensor is excluded, each a reason or None.

A sensor is excluded when the mean shifts between the two halves of the record, when
its slowest correlation time is not identified as shorter than half the record, or
(shared mode) when it is unlike the shared kernel.
"""

from __future__ import annotations

import math

import numpy as np

from ..arrays import FloatArray
from .calibration_log import MIN_OBSERVED, Record
from .reml import gls_mean, maximise_reml, maximise_reml_segments

__all__ = ["identifiability", "mean_shift", "unlike_shared"]

#: |z| of the GLS mean shift between the two halves of the record above which a
#: sensor is flagged as non-stationary
NONSTATIONARY_Z = 5.0
#: the same under a kernel refitted to the two halves (heavier tails: half the data per mean)
NONSTATIONARY_Z_SPLIT = 5.5
#: a sensor whose correlation time 1/lambda exceeds this fraction of the record is
#: flagged as non-stationary on this time scale (its mean and lambda are not identified)
MAX_CORRELATION_FRACTION = 0.5
#: largest standard error of log lambda for which the Wald bound of the identifiability
#: check is trusted (3: the 95 % interval of lambda spans a factor of ~360)
WALD_MAX_LOG_SE = 3.0


def _zshift(rec: Record, i: int, theta: FloatArray) -> float:
    """|difference of the GLS means of the two halves| / its sd, under kernel ``theta``."""
    half = rec.z.shape[0] // 2
    (mu1, v1), (mu2, v2) = (
        gls_mean(rec.template, *rec.series(i, lo, hi), theta)
        for lo, hi in ((0, half), (half, rec.z.shape[0]))
    )
    return abs(mu1 - mu2) / math.sqrt(v1 + v2)


def mean_shift(rec: Record, i: int, theta: FloatArray) -> str | None:
    """A step or drift in the mean of sensor i, or None.

    Two z statistics for the difference of the GLS means of the two halves:
    under ``theta`` (fitted to the whole record: sensitive to drifts), and under
    a kernel refitted to the two halves with a mean each (the alternative's
    kernel: a step makes the whole-record kernel slow, which inflates the
    variance of the half means and hides the step).  The second kernel comes
    from half the data per mean, so its z has heavier tails: a higher threshold.
    """
    n = rec.z.shape[0]
    segments = [rec.series(i, lo, hi) for lo, hi in ((0, n // 2), (n // 2, n))]
    if any(np.count_nonzero(~np.isnan(z)) < MIN_OBSERVED for z, _ in segments):
        return None
    z_whole = _zshift(rec, i, theta)
    if z_whole > NONSTATIONARY_Z:
        return (
            f"non-stationary: the mean shifts between the two halves of the record "
            f"(z = {z_whole:.1f} > {NONSTATIONARY_Z:g})"
        )
    split = maximise_reml_segments(rec.template, segments, theta, rec.bounds)
    z_split = _zshift(rec, i, split)
    if z_split <= NONSTATIONARY_Z_SPLIT:
        return None
    return (
        f"non-stationary: the mean shifts between the two halves of the record "
        f"(z = {z_split:.1f} > {NONSTATIONARY_Z_SPLIT:g} under a kernel for the halves)"
    )


def identifiability(rec: Record, i: int, theta: FloatArray, c: FloatArray, ll: float) -> str | None:
    """None if sensor i's slowest correlation time is shorter than half the record.

    First the Wald upper bound of lambda; where it fails (or lambda sits at its
    lower bound), the profile likelihood decides: the sensor is kept if forcing
    1/lambda = half the record costs less than 1.92 (the 95 % chi-square/2).
    """
    rate_idx = list(rec.template.rate_indices)
    slow = rate_idx[int(np.argmin(theta[rate_idx]))]
    threshold = 1.0 / (MAX_CORRELATION_FRACTION * rec.duration)
    var = c[slow, slow]
    se = float(np.sqrt(var)) if np.isfinite(var) and var >= 0 else math.inf
    # log scale (a huge se would overflow exp); an se over WALD_MAX_LOG_SE makes
    # the Wald bound meaningless, and the profile likelihood decides instead
    if se <= WALD_MAX_LOG_SE and float(theta[slow]) + 1.96 * se > math.log(threshold):
        return None
    if float(theta[slow]) >= math.log(threshold):
        # the fitted correlation time is already shorter than half the record, so it
        # cannot be longer at 95 %: a large se here means two terms with alike rates
        # (unidentified apart), and forcing one to the threshold is rejected because
        # the sensor is fast, not because it is slow
        return None
    fixed = list(rec.bounds)
    fixed[slow] = (math.log(threshold), math.log(threshold))
    start = theta.copy()
    start[slow] = math.log(threshold)
    objective = rec.objective(np.array([i], dtype=np.intp))
    _, ll_fixed = maximise_reml(objective, [start], fixed)
    if ll - ll_fixed < 1.92:
        return None
    return (
        f"non-stationary or too slow for this record: correlation time 1/lambda = "
        f"{math.exp(-float(theta[slow])):.3g} s, longer than "
        f"{MAX_CORRELATION_FRACTION:g} x the record ({rec.duration:.3g} s) at 95 %; record longer"
    )


def unlike_shared(
    rec: Record, i: int, theta: FloatArray, own_ll: float, lr_limit: float
) -> str | None:
    """Why sensor i cannot share kernel ``theta`` (a mean shift, or its own kernel fits
    far better by the likelihood ratio), or None."""
    z = _zshift(rec, i, theta)
    if z > NONSTATIONARY_Z:
        return (
            f"non-stationary: the mean shifts between the two halves of the record "
            f"(z = {z:.1f} > {NONSTATIONARY_Z:g} under the shared kernel)"
        )
    values, _ = rec.objective(np.array([i], dtype=np.intp))(theta)
    lr = 2.0 * (own_ll - float(values[0]))
    if lr > lr_limit:
        return (
            f"non-stationary or unlike the other sensors: its own kernel fits far "
            f"better than the shared one (likelihood ratio {lr:.1f} > {lr_limit:.1f})"
        )
    return None

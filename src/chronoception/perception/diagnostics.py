"""Diagnostics of a calibration: does the fitted kernel follow the data's autocorrelation?

A plain OU kernel can miss robot ranges, which are rough at short lags with a
slow tail.  The check compares the empirical autocorrelation, averaged over the
included sensors (one sensor's autocorrelation from a few minutes of data is
too noisy to judge), with the fitted kernel's at lags of 0.2-2 s.  While
planning, calibrations that missed it by 0.03 or more came with biases of the
elapsed-time estimate of 10 % or more.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .kernels import StateSpaceKernel

__all__ = ["ACF_TOLERANCE", "autocorrelation_check"]

#: largest acceptable |empirical - model| autocorrelation over the checked lags
ACF_TOLERANCE = 0.03


def autocorrelation_check(
    frames: ArrayLike,
    timestamps: ArrayLike,
    kernel: StateSpaceKernel,
    mean: ArrayLike,
    sensors: ArrayLike,
    mean_variance: ArrayLike = 0.0,
    lags_s: ArrayLike = (0.2, 0.5, 1.0, 1.5, 2.0),
) -> dict[str, Any]:
    """Empirical vs model autocorrelation, averaged over ``sensors``.

    Lags are taken in whole frames of the median spacing (logs are recorded at a
    fixed rate; jitter is ignored here); requested lags that round to the same
    whole number of frames are checked once (frames 2 s apart turn 1.5 and 2 s
    into one lag of 2 s), and lags shorter than half a frame, or at which no two frames
    lie that far apart (a log that drops a frame every few), are not checked.  Each sensor is centred with its
    calibrated mean and normalised by its model variance K(0).  Centring with an
    estimated mean lowers the empirical autocovariance by about var(mean_hat)
    (the classic bias of sample autocorrelations), so the model side is
    compared as (K(d) - var(mean_hat)) / K(0), with ``mean_variance`` [M] the
    GLS variance of each calibrated mean.  ``standard_error`` is the
    across-sensor standard error of the empirical average (largest over lags):
    with few sensors or a short record the check is only as sharp as that.

    Returns
    -------
    dict
        ``lags_s``, ``empirical``, ``model`` (lists), ``max_abs_diff`` and ``ok``
        (``max_abs_diff < ACF_TOLERANCE``).  Lags beyond a third of the record are dropped.
    """
    y = np.asarray(frames, dtype=np.float64)
    t = np.asarray(timestamps, dtype=np.float64)
    idx = np.asarray(sensors, dtype=np.intp)
    dt = float(np.median(np.diff(t)))
    n = y.shape[0]
    m = y.shape[1]
    mu = np.broadcast_to(np.asarray(mean, dtype=np.float64), (m,))
    z = y[:, idx] - mu[idx]
    var_mu = np.broadcast_to(np.asarray(mean_variance, dtype=np.float64), (m,))[idx]
    var_model = (
        np.broadcast_to(np.asarray(kernel.value(0.0)), (m,))[idx]
        if kernel.n_sensors
        else (np.full(idx.size, float(kernel.value(0.0))))
    )
    lags = []
    emp = []
    mod = []
    ses = []
    seen: set[int] = set()
    for lag_s in np.asarray(lags_s, dtype=np.float64):
        k = round(lag_s / dt)
        if k < 1 or k > n // 3 or k in seen:
            continue
        seen.add(k)
        a, b = z[:-k], z[k:]
        # pairs really k spacings apart (not across a gap or a break between recordings)
        same_lag = np.abs((t[k:] - t[:-k]) - k * dt) <= 0.5 * dt
        ok = ~(np.isnan(a) | np.isnan(b)) & same_lag[:, None]
        cnt = ok.sum(axis=0)
        prod = np.where(ok, a * b, 0.0).sum(axis=0)
        valid = cnt > 0
        if not valid.any():
            continue  # no pair of frames this far apart (a frame dropped every few): not checked
        r_emp = prod[valid] / cnt[valid] / var_model[valid]
        model_val = np.asarray(kernel.value(k * dt))
        r_mod = (
            np.broadcast_to(model_val, (m,))[idx]
            if np.ndim(model_val)
            else np.full(idx.size, model_val)
        )[valid]
        r_mod = (r_mod - var_mu[valid]) / var_model[valid]
        lags.append(k * dt)
        ses.append(
            float(np.std(r_emp, ddof=1) / np.sqrt(r_emp.size)) if r_emp.size > 1 else float("nan")
        )
        emp.append(float(np.mean(r_emp)))
        mod.append(float(np.mean(r_mod)))
    diff = float(np.max(np.abs(np.subtract(emp, mod)))) if lags else float("nan")
    # a lag seen by one sensor only has no across-sensor standard error
    finite_ses = [v for v in ses if math.isfinite(v)]
    return {
        "lags_s": lags,
        "empirical": emp,
        "model": mod,
        "max_abs_diff": diff,
        "standard_error": max(finite_ses) if finite_ses else float("nan"),
        "tolerance": ACF_TOLERANCE,
        "ok": bool(lags) and diff < ACF_TOLERANCE,
    }

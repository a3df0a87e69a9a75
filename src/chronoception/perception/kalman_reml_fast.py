"""The REML fast path for one OU term (the steady-state recursion with frozen gains,
scalar and compiled), the batch entry :func:`reml_batch` that takes each sensor's
kernel by its fastest path (one term here, more the recursion of :mod:`.kalman_reml`,
unrolled for two terms), and the GLS mean.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..arrays import FloatArray
from .kalman_reml import (
    _STEADY_MAX_FRACTION,
    _STEADY_MIN_FRAMES,
    _STEADY_TOL,
    _steady_frame,
    _steady_gap,
    ou_transition,
    reml_value,
    reml_value_grad,
)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_gains(
    p: float, dp: tuple[float, float, float], r: float
) -> tuple[float, float, tuple[float, float, float], float, tuple[float, float, float]]:
    """The update step's quantities from P and dP (by log lambda, log a, log sigma):
    S = P + r, 1 / S, dS / S, the gain K = P / S and dK = (dP - K dS) / S."""
    s = p + r
    inv_s = 1.0 / s
    ds = (dp[0] * inv_s, dp[1] * inv_s, (dp[2] + 2.0 * r) * inv_s)
    gain = p * inv_s
    # dK = (dP - K dS) / S; here ds are dS / S, so dK = dP / S - K ds
    dk = (dp[0] * inv_s - gain * ds[0], dp[1] * inv_s - gain * ds[1], dp[2] * inv_s - gain * ds[2])
    return s, inv_s, ds, gain, dk


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_cov_update(
    p: float,
    dp: tuple[float, float, float],
    r: float,
    s: float,
    inv_s: float,
    ds: tuple[float, float, float],
    gain: float,
) -> tuple[float, float, float, float]:
    """P and dP after an observed frame (with :func:`_ou_gains`' quantities):
    P+ = P r / S ; dP+ = dP (1 - 2K) + K^2 dS."""
    g2 = gain * gain * s
    return (
        p * r * inv_s,
        dp[0] * (1.0 - 2.0 * gain) + g2 * ds[0],
        dp[1] * (1.0 - 2.0 * gain) + g2 * ds[1],
        dp[2] * (1.0 - 2.0 * gain) + g2 * ds[2],
    )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_cov_predict(
    p: float,
    dp: tuple[float, float, float],
    trans: tuple[float, float, float, float, float],
) -> tuple[float, float, float, float]:
    """P and dP predicted over a gap of transition ``trans`` (:func:`.kalman_reml.ou_transition`):
    P- = phi^2 P + Q, dP- = phi^2 dP + 2 phi dphi P + dQ."""
    phi, dphi, q, dq0, dq1 = trans
    phi2 = phi * phi
    return (
        phi2 * p + q,
        phi2 * dp[0] + 2.0 * phi * dphi * p + dq0,
        phi2 * dp[1] + dq1,
        phi2 * dp[2],
    )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_fixed_point(
    rate: float, a2: float, r: float, gap_ss: float, max_iter: int
) -> tuple[bool, float, float, float, float, float, float]:
    """The steady state of :func:`reml_ou_value_grad`: P and dP (by log lambda, log a,
    log sigma) iterated without data at the log's gap ``gap_ss`` (<= 0: none) until they
    stop changing (to rounding) -> (converged, P, dP0, dP1, dP2, phi, d phi / d log lambda)."""
    steady = False
    p_ss, e0, e1, e2 = a2, 0.0, 2.0 * a2, 0.0
    phi_ss = dphi_ss = 0.0
    if gap_ss > 0.0:
        trans = ou_transition(rate, a2, gap_ss)
        phi_ss, dphi_ss = trans[0], trans[1]
        for _ in range(max_iter):
            dp = (e0, e1, e2)
            s, inv_s, ds, gain, _ = _ou_gains(p_ss, dp, r)
            pq, f0, f1, f2 = _ou_cov_update(p_ss, dp, r, s, inv_s, ds, gain)
            pq, f0, f1, f2 = _ou_cov_predict(pq, (f0, f1, f2), trans)
            change = max(
                abs(pq - p_ss) / (pq + s),
                abs(f0 - e0) / (abs(f0) + s),
                abs(f1 - e1) / (abs(f1) + s),
                abs(f2 - e2) / (abs(f2) + s),
            )
            p_ss, e0, e1, e2 = pq, f0, f1, f2
            if change <= 2.5e-16:
                steady = True
                break
    return steady, p_ss, e0, e1, e2, phi_ss, dphi_ss


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_filter_update(
    m: float,
    dm: tuple[float, float, float],
    v: float,
    gain: float,
    dk: tuple[float, float, float],
    omk: float,
) -> tuple[float, float, float, float]:
    """One filter's mean (the data's or the regressor's) after an observed frame with
    innovation ``v``: m + K v and its sensitivities dm (1 - K) + dK v (``omk`` = 1 - K)."""
    return (
        m + gain * v,
        omk * dm[0] + dk[0] * v,
        omk * dm[1] + dk[1] * v,
        omk * dm[2] + dk[2] * v,
    )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_filter_predict(
    m: float, dm: tuple[float, float, float], phi: float, dphi: float
) -> tuple[float, float, float, float]:
    """One filter's mean predicted over a gap: phi m and its sensitivities, phi dm plus
    (d phi / d log lambda) m for log lambda; the sensitivities use the pre-prediction m."""
    return phi * m, phi * dm[0] + dphi * m, phi * dm[1], phi * dm[2]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_accumulate(
    vy: float,
    v1: float,
    log_s: float,
    inv_s: float,
    ds: tuple[float, float, float],
    acc: tuple[float, ...],
    means: tuple[float, float, float, float, float, float, float, float],
) -> tuple[float, ...]:
    """One observed frame's terms of :func:`reml_ou_value_grad`'s sums ``acc`` (log S,
    A, B, C and their derivatives, as in :func:`_ou_steady_run`): innovations ``vy``
    (data) and ``v1`` (regressor), log S, 1/S, dS/S [3], the means' sensitivities."""
    sum_logs, aa, bb, cc, dl0, dl1, dl2, da0, da1, da2, db0, db1, db2, dc0, dc1, dc2 = acc
    _, _, dmy0, dmy1, dmy2, dm10, dm11, dm12 = means
    ds0, ds1, ds2 = ds
    sum_logs += log_s
    aa += vy * vy * inv_s
    bb += v1 * vy * inv_s
    cc += v1 * v1 * inv_s
    dl0 += ds0
    dl1 += ds1
    dl2 += ds2
    # d(v^2/S) = (2 v dv - v^2 dS/S) / S with dv = -dm
    da0 += (-2.0 * vy * dmy0 - vy * vy * ds0) * inv_s
    da1 += (-2.0 * vy * dmy1 - vy * vy * ds1) * inv_s
    da2 += (-2.0 * vy * dmy2 - vy * vy * ds2) * inv_s
    db0 += (-dm10 * vy - v1 * dmy0 - v1 * vy * ds0) * inv_s
    db1 += (-dm11 * vy - v1 * dmy1 - v1 * vy * ds1) * inv_s
    db2 += (-dm12 * vy - v1 * dmy2 - v1 * vy * ds2) * inv_s
    dc0 += (-2.0 * v1 * dm10 - v1 * v1 * ds0) * inv_s
    dc1 += (-2.0 * v1 * dm11 - v1 * v1 * ds1) * inv_s
    dc2 += (-2.0 * v1 * dm12 - v1 * v1 * ds2) * inv_s
    return (sum_logs, aa, bb, cc, dl0, dl1, dl2, da0, da1, da2, db0, db1, db2, dc0, dc1, dc2)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_steady_run(
    y: FloatArray,
    dts: FloatArray,
    k: int,
    gap_ss: float,
    rate: float,
    phi_ss: float,
    dphi_ss: float,
    terms: tuple[
        float, float, tuple[float, float, float], float, tuple[float, float, float], float
    ],
    acc: tuple[float, ...],
    means: tuple[float, float, float, float, float, float, float, float],
) -> tuple[
    int, int, bool, tuple[float, ...], tuple[float, float, float, float, float, float, float, float]
]:
    """The frozen-gain frames of :func:`reml_ou_value_grad` from frame ``k`` on (as in
    :func:`_sum_reml_steady_run`): ``terms`` the update's quantities at the fixed point
    (log S, 1/S, dS/S [3], K, dK [3], 1 - K; :func:`_ou_gains`), ``acc`` the sums (log S, A, B, C and their
    derivatives [3] each), ``means`` (m_y, m_1, dm_y [3], dm_1 [3]).  Returns (the frame
    that ends the run, frames used, True if the run reached the last frame, acc, means)."""
    n = y.shape[0]
    log_ss, inv_ss, ds_ss, k_ss, dk_ss, omk_ss = terms
    my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12 = means
    yk = y[k]
    nobs = 0
    done = False
    fixed_1 = False
    since = 0
    m1_prev = dm10_prev = dm11_prev = dm12_prev = 0.0
    while True:
        vy = yk - my
        v1 = 1.0 - m1
        acc = _ou_accumulate(
            vy, v1, log_ss, inv_ss, ds_ss, acc, (my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12)
        )
        nobs += 1
        my, dmy0, dmy1, dmy2 = _ou_filter_update(my, (dmy0, dmy1, dmy2), vy, k_ss, dk_ss, omk_ss)
        if not fixed_1:
            m1, dm10, dm11, dm12 = _ou_filter_update(
                m1, (dm10, dm11, dm12), v1, k_ss, dk_ss, omk_ss
            )
        if k == n - 1:
            done = True
            break
        my, dmy0, dmy1, dmy2 = _ou_filter_predict(my, (dmy0, dmy1, dmy2), phi_ss, dphi_ss)
        if not fixed_1:
            m1, dm10, dm11, dm12 = _ou_filter_predict(m1, (dm10, dm11, dm12), phi_ss, dphi_ss)
            since += 1
            if since == 16:
                m1_prev, dm10_prev, dm11_prev, dm12_prev = m1, dm10, dm11, dm12
            elif since == 17:
                since = 0
                fixed_1 = (
                    m1 == m1_prev and dm10 == dm10_prev and dm11 == dm11_prev and dm12 == dm12_prev
                )
        k += 1
        yk = y[k]
        if not _steady_frame(y, dts, k, gap_ss, rate):
            break
    return k, nobs, done, acc, (my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_update(
    yk: float,
    r: float,
    acc: tuple[float, ...],
    means: tuple[float, float, float, float, float, float, float, float],
    cov: tuple[float, float, float, float],
) -> tuple[
    tuple[float, ...],
    tuple[float, float, float, float, float, float, float, float],
    tuple[float, float, float, float],
]:
    """The update step of :func:`reml_ou_value_grad` at an observed frame ``yk``: the sums
    ``acc`` and ``means`` as in :func:`_ou_steady_run`, ``cov`` (P, dP [3]) -> all three
    updated."""
    my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12 = means
    p, dp0, dp1, dp2 = cov
    dp = (dp0, dp1, dp2)
    s, inv_s, ds, gain, dk = _ou_gains(p, dp, r)
    vy = yk - my
    v1 = 1.0 - m1
    acc = _ou_accumulate(vy, v1, math.log(s), inv_s, ds, acc, means)
    omk = 1.0 - gain
    my, dmy0, dmy1, dmy2 = _ou_filter_update(my, (dmy0, dmy1, dmy2), vy, gain, dk, omk)
    m1, dm10, dm11, dm12 = _ou_filter_update(m1, (dm10, dm11, dm12), v1, gain, dk, omk)
    cov = _ou_cov_update(p, dp, r, s, inv_s, ds, gain)
    return acc, (my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12), cov


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reml_ou_value_grad(
    y: FloatArray,
    dts: FloatArray,
    rate: float,
    scale: float,
    noise: float,
    grad: FloatArray,
    steady_ok: bool = True,
) -> tuple[float, float, float, int]:
    """:func:`reml_value_grad` for one OU term, with scalar state (the hot path of calibration).

    Same recursion and outputs, with the same steady state (``_STEADY_TOL``);
    ``grad`` [3] = d l_R / d(log lambda, log a, log sigma).
    """
    n = y.shape[0]
    r = noise * noise
    a2 = scale * scale
    p = a2
    dp0 = 0.0
    dp1 = 2.0 * a2
    dp2 = 0.0
    # the sums (log S, A, B, C, their derivatives) and means as in _ou_steady_run
    acc: tuple[float, ...] = (0.0,) * 16
    means = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    nobs = 0
    last_dt = -1.0
    trans = (0.0, 0.0, 0.0, 0.0, 0.0)  # ou_transition at the last gap
    # steady state (see _STEADY_TOL): iterate P, dP without data at the log's gap
    gap_ss = _steady_gap(dts, rate) if steady_ok and n >= _STEADY_MIN_FRAMES else -1.0
    steady, p_ss, e0, e1, e2, phi_ss, dphi_ss = _ou_fixed_point(
        rate, a2, r, gap_ss, int(n * _STEADY_MAX_FRACTION)
    )
    # the update step's quantities at the fixed point
    s_ss, inv_ss, ds_ss, k_ss, dk_ss = _ou_gains(p_ss, (e0, e1, e2), r)
    tol = _STEADY_TOL * s_ss
    steady_terms = (math.log(s_ss), inv_ss, ds_ss, k_ss, dk_ss, 1.0 - k_ss)
    k = 0
    while k < n:
        yk = y[k]
        if (
            steady
            and _steady_frame(y, dts, k, gap_ss, rate)
            and abs(p - p_ss) <= tol
            and abs(dp0 - e0) <= tol
            and abs(dp1 - e1) <= tol
            and abs(dp2 - e2) <= tol
        ):
            # frozen gains: only the means move, until a missing frame or another gap;
            # the regressor's filter is skipped once it stops changing (as in _reml_sum)
            p, dp0, dp1, dp2 = p_ss, e0, e1, e2
            k, used, done, acc, means = _ou_steady_run(
                y, dts, k, gap_ss, rate, phi_ss, dphi_ss, steady_terms, acc, means
            )
            nobs += used
            if done:
                break
            continue
        if yk == yk:
            acc, means, cov = _ou_update(yk, r, acc, means, (p, dp0, dp1, dp2))
            p, dp0, dp1, dp2 = cov
            nobs += 1
        if k == n - 1:
            break
        d = dts[k]
        if d != last_dt:
            trans = ou_transition(rate, a2, d)
            last_dt = d
        phi, dphi = trans[0], trans[1]
        my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12 = means
        my, dmy0, dmy1, dmy2 = _ou_filter_predict(my, (dmy0, dmy1, dmy2), phi, dphi)
        m1, dm10, dm11, dm12 = _ou_filter_predict(m1, (dm10, dm11, dm12), phi, dphi)
        means = (my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12)
        p, dp0, dp1, dp2 = _ou_cov_predict(p, (dp0, dp1, dp2), trans)
        k += 1
    sum_logs, aa, bb, cc, dl0, dl1, dl2, da0, da1, da2, db0, db1, db2, dc0, dc1, dc2 = acc
    value = reml_value(sum_logs, aa, bb, cc, nobs)
    b_c = bb / cc
    grad[0] = -0.5 * (dl0 + da0 - 2.0 * b_c * db0 + b_c * b_c * dc0 + dc0 / cc)
    grad[1] = -0.5 * (dl1 + da1 - 2.0 * b_c * db1 + b_c * b_c * dc1 + dc1 / cc)
    grad[2] = -0.5 * (dl2 + da2 - 2.0 * b_c * db2 + b_c * b_c * dc2 + dc2 / cc)
    return value, b_c, cc, nobs


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reml_batch(
    yT: FloatArray,
    dts: FloatArray,
    log_params: FloatArray,
    values: FloatArray,
    grads: FloatArray,
    means: FloatArray,
    steady: bool = True,
) -> None:
    """:func:`reml_value_grad` for M series at once.

    yT [M, N]; dts [N-1]; log_params [M, 2J+1] laid out as
    (log lambda_1, log a_1, ..., log lambda_J, log a_J, log sigma) -> values [M],
    grads [M, 2J+1], means [M] (GLS means).  ``steady``: as in :func:`reml_value_grad`.
    """
    m_sensors = yT.shape[0]
    npar = log_params.shape[1]
    nj = (npar - 1) // 2
    rates = np.empty(nj)
    scales = np.empty(nj)
    g = np.empty(npar)
    for i in range(m_sensors):
        for a in range(nj):
            rates[a] = math.exp(log_params[i, 2 * a])
            scales[a] = math.exp(log_params[i, 2 * a + 1])
        noise = math.exp(log_params[i, npar - 1])
        if nj == 1:
            val, mu, _, _ = reml_ou_value_grad(yT[i], dts, rates[0], scales[0], noise, g, steady)
        else:  # two terms: unrolled (see reml_value_grad)
            val, mu, _, _ = reml_value_grad(yT[i], dts, rates, scales, noise, g, steady)
        values[i] = val
        means[i] = mu
        for p in range(npar):
            grads[i, p] = g[p]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def gls_mean(
    y: FloatArray,
    dts: FloatArray,
    rates: FloatArray,
    scales: FloatArray,
    noise: float,
    steady: bool = True,
) -> tuple[float, float]:
    """GLS estimate of a constant mean and its variance 1 / (1' K^-1 1) under the kernel."""
    g = np.empty(2 * rates.shape[0] + 1)
    _, mu, cc, _ = reml_value_grad(y, dts, rates, scales, noise, g, steady)
    return mu, 1.0 / cc

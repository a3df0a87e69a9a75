"""The REML fast path for one OU term (the steady-state recursion with frozen gains,
scalar and compiled), the batch entry :func:`reml_batch` that takes each sensor's
kernel by its fastest path (one term here, two terms the unrolled twin of
:mod:`.kalman_reml`, more the general recursion), and the GLS mean.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..arrays import FloatArray
from .kalman import LOG_2PI
from .kalman_reml import (
    _STEADY_MAX_FRACTION,
    _STEADY_MIN_FRAMES,
    _STEADY_TOL,
    _reml_ou2,
    _steady_frame,
    _steady_gap,
    reml_value_grad,
)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_fixed_point(
    rate: float, a2: float, r: float, gap_ss: float, max_iter: int
) -> tuple[bool, float, float, float, float, float, float]:
    """The steady state of :func:`reml_ou_value_grad`: P and dP (by log lambda, log a,
    log sigma) iterated without data at the log's gap ``gap_ss`` (<= 0: none) until they
    stop changing (to rounding) -> (converged, P, dP0, dP1, dP2, phi, d phi / d log lambda)."""
    p = a2
    dp0 = 0.0
    dp1 = 2.0 * a2
    dp2 = 0.0
    steady = False
    p_ss, e0, e1, e2 = p, dp0, dp1, dp2
    phi_ss = dphi_ss = 0.0
    if gap_ss > 0.0:
        lam_d = rate * gap_ss
        phi_ss = math.exp(-lam_d)
        dphi_ss = -lam_d * phi_ss
        om = -math.expm1(-2.0 * lam_d)
        q_ss = a2 * om
        dq0_ss = 2.0 * a2 * lam_d * phi_ss * phi_ss
        dq1_ss = 2.0 * a2 * om
        phi2 = phi_ss * phi_ss
        for _ in range(max_iter):
            s = p_ss + r
            inv_s = 1.0 / s
            ds0 = e0 * inv_s
            ds1 = e1 * inv_s
            ds2 = (e2 + 2.0 * r) * inv_s
            gain = p_ss * inv_s
            g2 = gain * gain * s
            f0 = e0 * (1.0 - 2.0 * gain) + g2 * ds0
            f1 = e1 * (1.0 - 2.0 * gain) + g2 * ds1
            f2 = e2 * (1.0 - 2.0 * gain) + g2 * ds2
            pq = p_ss * r * inv_s
            f0 = phi2 * f0 + 2.0 * phi_ss * dphi_ss * pq + dq0_ss
            f1 = phi2 * f1 + dq1_ss
            f2 = phi2 * f2
            pq = phi2 * pq + q_ss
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
    terms: tuple[float, float, float, float, float, float, float, float, float, float],
    acc: tuple[float, ...],
    means: tuple[float, float, float, float, float, float, float, float],
) -> tuple[
    int, int, bool, tuple[float, ...], tuple[float, float, float, float, float, float, float, float]
]:
    """The frozen-gain frames of :func:`reml_ou_value_grad` from frame ``k`` on (as in
    :func:`_sum_reml_steady_run`): ``terms`` the update's quantities at the fixed point
    (log S, 1/S, dS/S [3], K, dK [3], 1 - K), ``acc`` the sums (log S, A, B, C and their
    derivatives [3] each), ``means`` (m_y, m_1, dm_y [3], dm_1 [3]).  Returns (the frame
    that ends the run, frames used, True if the run reached the last frame, acc, means)."""
    n = y.shape[0]
    log_ss, inv_ss, ds0_ss, ds1_ss, ds2_ss, k_ss, dk0_ss, dk1_ss, dk2_ss, omk_ss = terms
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
            vy, v1, log_ss, inv_ss, (ds0_ss, ds1_ss, ds2_ss), acc,
            (my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12),
        )  # fmt: skip
        nobs += 1
        dmy0 = omk_ss * dmy0 + dk0_ss * vy
        dmy1 = omk_ss * dmy1 + dk1_ss * vy
        dmy2 = omk_ss * dmy2 + dk2_ss * vy
        my += k_ss * vy
        if not fixed_1:
            dm10 = omk_ss * dm10 + dk0_ss * v1
            dm11 = omk_ss * dm11 + dk1_ss * v1
            dm12 = omk_ss * dm12 + dk2_ss * v1
            m1 += k_ss * v1
        if k == n - 1:
            done = True
            break
        dmy0 = phi_ss * dmy0 + dphi_ss * my
        dmy1 = phi_ss * dmy1
        dmy2 = phi_ss * dmy2
        my *= phi_ss
        if not fixed_1:
            dm10 = phi_ss * dm10 + dphi_ss * m1
            dm11 = phi_ss * dm11
            dm12 = phi_ss * dm12
            m1 *= phi_ss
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
    s = p + r
    inv_s = 1.0 / s
    ds0 = dp0 * inv_s
    ds1 = dp1 * inv_s
    ds2 = (dp2 + 2.0 * r) * inv_s  # dS / S
    vy = yk - my
    v1 = 1.0 - m1
    acc = _ou_accumulate(vy, v1, math.log(s), inv_s, (ds0, ds1, ds2), acc, means)
    gain = p * inv_s
    # dK = (dP - K dS) / S; here ds_ are dS / S, so dK = dP / S - K ds
    dk0 = dp0 * inv_s - gain * ds0
    dk1 = dp1 * inv_s - gain * ds1
    dk2 = dp2 * inv_s - gain * ds2
    omk = 1.0 - gain
    dmy0 = omk * dmy0 + dk0 * vy
    dmy1 = omk * dmy1 + dk1 * vy
    dmy2 = omk * dmy2 + dk2 * vy
    dm10 = omk * dm10 + dk0 * v1
    dm11 = omk * dm11 + dk1 * v1
    dm12 = omk * dm12 + dk2 * v1
    my += gain * vy
    m1 += gain * v1
    # P+ = P r / S ; dP+ = dP (1 - 2K) + K^2 dS
    g2 = gain * gain * s
    dp0 = dp0 * (1.0 - 2.0 * gain) + g2 * ds0
    dp1 = dp1 * (1.0 - 2.0 * gain) + g2 * ds1
    dp2 = dp2 * (1.0 - 2.0 * gain) + g2 * ds2
    p = p * r * inv_s
    return acc, (my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12), (p, dp0, dp1, dp2)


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
    phi = dphi = q = dq0 = dq1 = 0.0
    # steady state (see _STEADY_TOL): iterate P, dP without data at the log's gap
    gap_ss = _steady_gap(dts, rate) if steady_ok and n >= _STEADY_MIN_FRAMES else -1.0
    steady, p_ss, e0, e1, e2, phi_ss, dphi_ss = _ou_fixed_point(
        rate, a2, r, gap_ss, int(n * _STEADY_MAX_FRACTION)
    )
    # the update step's quantities at the fixed point (the same expressions as below)
    s_ss = p_ss + r
    inv_ss = 1.0 / s_ss
    log_ss = math.log(s_ss)
    ds0_ss = e0 * inv_ss
    ds1_ss = e1 * inv_ss
    ds2_ss = (e2 + 2.0 * r) * inv_ss
    k_ss = p_ss * inv_ss
    dk0_ss = e0 * inv_ss - k_ss * ds0_ss
    dk1_ss = e1 * inv_ss - k_ss * ds1_ss
    dk2_ss = e2 * inv_ss - k_ss * ds2_ss
    omk_ss = 1.0 - k_ss
    tol = _STEADY_TOL * s_ss
    steady_terms = (log_ss, inv_ss, ds0_ss, ds1_ss, ds2_ss, k_ss, dk0_ss, dk1_ss, dk2_ss, omk_ss)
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
            lam_d = rate * d
            phi = math.exp(-lam_d)
            dphi = -lam_d * phi  # d phi / d log lambda
            om = -math.expm1(-2.0 * lam_d)
            q = a2 * om
            dq0 = 2.0 * a2 * lam_d * phi * phi
            dq1 = 2.0 * a2 * om
            last_dt = d
        my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12 = means
        dmy0 = phi * dmy0 + dphi * my
        dmy1 = phi * dmy1
        dmy2 = phi * dmy2
        dm10 = phi * dm10 + dphi * m1
        dm11 = phi * dm11
        dm12 = phi * dm12
        my *= phi
        m1 *= phi
        means = (my, m1, dmy0, dmy1, dmy2, dm10, dm11, dm12)
        phi2 = phi * phi
        dp0 = phi2 * dp0 + 2.0 * phi * dphi * p + dq0
        dp1 = phi2 * dp1 + dq1
        dp2 = phi2 * dp2
        p = phi2 * p + q
        k += 1
    sum_logs, aa, bb, cc, dl0, dl1, dl2, da0, da1, da2, db0, db1, db2, dc0, dc1, dc2 = acc
    value = -0.5 * (sum_logs + aa - bb * bb / cc + math.log(cc) + (nobs - 1) * LOG_2PI)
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
        elif nj == 2:
            val, mu, _, _ = _reml_ou2(yT[i], dts, rates, scales, noise, g, steady)
        else:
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

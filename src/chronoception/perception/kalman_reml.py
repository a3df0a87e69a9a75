"""The restricted (REML) likelihood of a sum of J OU terms and its gradient by forward
sensitivities (paper eq. (3), label eq:Gderivates), with the steady-state shortcut for
evenly spaced, complete frames: one recursion for any J, unrolled when J = 2.
The one-term fast path and the batch entry are in :mod:`.kalman_reml_fast`; the model
and its likelihood: :mod:`.kalman`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..arrays import FloatArray
from .kalman import LOG_2PI, _ou_sum_innovation

# --------------------------------------------------------------------------
# Restricted likelihood and its gradient (calibration)
# --------------------------------------------------------------------------

# Steady state of the REML recursions.  The filter's covariance P, its sensitivities
# dP and so the gains do not depend on the data: with evenly spaced, complete frames
# they converge to a fixed point (the Riccati recursion contracts by (phi (1 - K))^2
# per frame), after which only the two filters' means and their sensitivities change.
# The fixed point is found by iterating the same recursion without data at the log's
# gap; the data recursion switches to it once its P and dP are within
# _STEADY_TOL x S of it (the error this leaves in sum log S is at most
# _STEADY_TOL / (1 - contraction), below 1e-10), and leaves it at the first
# missing frame or other gap.  Frames whose gaps differ only by timestamp rounding
# (rate x |gap difference| below _GAP_TOL: phi equal to 1e-12) count as evenly spaced.
_STEADY_TOL = 1e-13
_GAP_TOL = 1e-12
#: the data-free iteration is abandoned (no steady state) after this fraction of the frames
_STEADY_MAX_FRACTION = 0.5
#: series shorter than this always take the full recursion
_STEADY_MIN_FRAMES = 64


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def reml_value(sum_logs: float, aa: float, bb: float, cc: float, nobs: int) -> float:
    """The restricted log-likelihood from its sums sum log S_k, A, B, C over ``nobs``
    observed frames (Harville 1977),

        l_R = -1/2 [ sum log S_k + A - B^2/C + log C + (n - 1) log 2 pi ],

    for the J-term path, the one-term path (:mod:`.kalman_reml_fast`) and, by
    :func:`reml_from_sums`, the general one (:mod:`.statespace`)."""
    return -0.5 * (sum_logs + aa - bb * bb / cc + math.log(cc) + (nobs - 1) * LOG_2PI)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def reml_from_sums(
    acc4: FloatArray, dacc: FloatArray, nobs: int, grad: FloatArray
) -> tuple[float, float, float, int]:
    """The restricted log-likelihood (:func:`reml_value`) from its sums ``acc4`` = (sum
    log S, A, B, C) over ``nobs`` observed frames and its gradient into ``grad`` [P] from
    the sums' derivatives ``dacc`` [4, P].
    Returns (l_R, mu_hat = B / C, C, n); the general path's too (:mod:`.statespace`)."""
    sum_logs, aa, bb, cc = acc4[0], acc4[1], acc4[2], acc4[3]
    value = reml_value(sum_logs, aa, bb, cc, nobs)
    for p in range(dacc.shape[1]):
        grad[p] = -0.5 * (
            dacc[0, p]
            + dacc[1, p]
            - 2.0 * bb * dacc[2, p] / cc
            + bb * bb * dacc[3, p] / (cc * cc)
            + dacc[3, p] / cc
        )
    return value, bb / cc, cc, nobs


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_gains(
    r: float,
    dr: FloatArray,
    cov: FloatArray,
    dcov: FloatArray,
    work: FloatArray,
    dwork: FloatArray,
    dsp: FloatArray,
    nj: int,
    npar: int,
) -> float:
    """Covariance part of the update step of :func:`reml_value_grad`: the innovation
    variance S (returned), PH and the gain K into ``work`` [2, J], their
    sensitivities dPH and dK into ``dwork`` [2, P, J] and dS / S into ``dsp`` [P]."""
    ph = work[0]
    gain = work[1]
    dph = dwork[0]
    dgain = dwork[1]
    s = _ou_sum_innovation(cov, r, ph, nj)
    inv_s = 1.0 / s
    for a in range(nj):
        gain[a] = ph[a] * inv_s
    for p in range(npar):
        acc_s = dr[p]
        for a in range(nj):
            acc = 0.0
            for b in range(nj):
                acc += dcov[p, a, b]
            dph[p, a] = acc
            acc_s += acc
        dsp[p] = acc_s * inv_s
        for a in range(nj):
            dgain[p, a] = (dph[p, a] - gain[a] * acc_s) * inv_s
    return s


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_update_cov(
    cov: FloatArray,
    dcov: FloatArray,
    work: FloatArray,
    dwork: FloatArray,
    inv_s: float,
    nj: int,
    npar: int,
) -> None:
    """Covariance update: P = P- - PH PH^T / S ; dP = dP- - dK PH^T - K dPH^T."""
    ph = work[0]
    gain = work[1]
    dph = dwork[0]
    dgain = dwork[1]
    for p in range(npar):
        for a in range(nj):
            for b in range(nj):
                dcov[p, a, b] -= dgain[p, a] * ph[b] + gain[a] * dph[p, b]
    for a in range(nj):
        for b in range(nj):
            cov[a, b] -= ph[a] * ph[b] * inv_s
    if nj == 1 and cov[0, 0] < 0.0:
        cov[0, 0] = 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def add_reml_sums(acc4: FloatArray, log_s: float, vy_k: float, v1_k: float, inv_s: float) -> None:
    """One observed frame's terms of the REML sums ``acc4`` = (sum log S, A, B, C), with
    innovations ``vy_k`` of the data and ``v1_k`` of the regressor 1 (A = sum vy^2 / S,
    B = sum v1 vy / S, C = sum v1^2 / S); also the general path's (:mod:`.statespace`)."""
    acc4[0] += log_s
    acc4[1] += vy_k * vy_k * inv_s
    acc4[2] += v1_k * vy_k * inv_s
    acc4[3] += v1_k * v1_k * inv_s


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def add_reml_sum_derivatives(
    dacc: FloatArray,
    p: int,
    dsp: float,
    vy_k: float,
    v1_k: float,
    dvy: float,
    dv1: float,
    inv_s: float,
) -> None:
    """The derivatives by parameter ``p`` of :func:`add_reml_sums`' terms into ``dacc``
    [4, P]: d log S = dS / S (``dsp``) and d(u v / S) = (du v + u dv - u v dS / S) / S,
    with the innovations' sensitivities ``dvy``, ``dv1``."""
    dacc[0, p] += dsp
    dacc[1, p] += (2.0 * vy_k * dvy - vy_k * vy_k * dsp) * inv_s
    dacc[2, p] += (dv1 * vy_k + v1_k * dvy - v1_k * vy_k * dsp) * inv_s
    dacc[3, p] += (2.0 * v1_k * dv1 - v1_k * v1_k * dsp) * inv_s


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _regressor_innovation(
    m1: FloatArray, dm1: FloatArray, dv1: FloatArray, nj: int, npar: int
) -> float:
    """The regressor's innovation v1 = 1 - h' m1 (returned) and its sensitivities
    dv1 = -h' dm1 into ``dv1`` [P] (h = 1)."""
    p1 = 0.0
    for a in range(nj):
        p1 += m1[a]
    for p in range(npar):
        acc = 0.0
        for a in range(nj):
            acc -= dm1[p, a]
        dv1[p] = acc
    return 1.0 - p1


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_update_means(
    yk: float,
    inv_s: float,
    log_s: float,
    gain: FloatArray,
    dgain: FloatArray,
    dsp: FloatArray,
    my: FloatArray,
    m1: FloatArray,
    dmy: FloatArray,
    dm1: FloatArray,
    acc4: FloatArray,
    dacc: FloatArray,
    nj: int,
    npar: int,
) -> None:
    """Data part of the update step of :func:`reml_value_grad` at an observed frame.

    Accumulates sum log S, A, B, C into ``acc4`` [4] and their derivatives into
    ``dacc`` [4, P]; updates the two filters' means (on y and on the regressor 1)
    and their sensitivities, given the gains of :func:`_sum_reml_gains`.  The two
    filters stay interleaved in one loop (:func:`_sum_reml_update_y` is the data's
    alone): run one after the other they cost the steady state 1.5-2x, measured.
    """
    py = 0.0
    p1 = 0.0
    for a in range(nj):
        py += my[a]
        p1 += m1[a]
    vy_k = yk - py
    v1_k = 1.0 - p1
    add_reml_sums(acc4, log_s, vy_k, v1_k, inv_s)
    for p in range(npar):
        dvy = 0.0
        dv1 = 0.0
        for a in range(nj):
            dvy -= dmy[p, a]
            dv1 -= dm1[p, a]
        add_reml_sum_derivatives(dacc, p, dsp[p], vy_k, v1_k, dvy, dv1, inv_s)
        # means' sensitivities: m = m- + K v
        for a in range(nj):
            dmy[p, a] += dgain[p, a] * vy_k + gain[a] * dvy
            dm1[p, a] += dgain[p, a] * v1_k + gain[a] * dv1
    for a in range(nj):
        my[a] += gain[a] * vy_k
        m1[a] += gain[a] * v1_k


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_update_y(
    yk: float,
    inv_s: float,
    log_s: float,
    gain: FloatArray,
    dgain: FloatArray,
    dsp: FloatArray,
    my: FloatArray,
    dmy: FloatArray,
    v1_k: float,
    dv1: FloatArray,
    acc4: FloatArray,
    dacc: FloatArray,
    nj: int,
    npar: int,
) -> None:
    """:func:`_sum_reml_update_means` once the regressor's filter is at its fixed point
    (its innovation ``v1_k`` and sensitivities ``dv1`` [P] constant): the same operations
    on the data's filter, the regressor's skipped."""
    py = 0.0
    for a in range(nj):
        py += my[a]
    vy_k = yk - py
    add_reml_sums(acc4, log_s, vy_k, v1_k, inv_s)
    for p in range(npar):
        dvy = 0.0
        for a in range(nj):
            dvy -= dmy[p, a]
        add_reml_sum_derivatives(dacc, p, dsp[p], vy_k, v1_k, dvy, dv1[p], inv_s)
        for a in range(nj):
            dmy[p, a] += dgain[p, a] * vy_k + gain[a] * dvy
    for a in range(nj):
        my[a] += gain[a] * vy_k


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_predict_mean(
    m: FloatArray, dm: FloatArray, work: FloatArray, nj: int, npar: int
) -> None:
    """Prediction of one filter's mean ``m`` [J] (diagonal Phi; the data's once the
    regressor's is fixed), sensitivities ``dm`` [P, J] first (they need the pre-prediction
    m); ``work`` [5, J] holds :func:`_sum_reml_transition`."""
    phi = work[0]
    dphi = work[1]  # d phi_a / d log lambda_a
    for p in range(npar):
        for a in range(nj):
            extra = 0.0
            if p == 2 * a:
                extra = dphi[a] * m[a]
            dm[p, a] = phi[a] * dm[p, a] + extra
    for a in range(nj):
        m[a] *= phi[a]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def ou_transition(rate: float, a2: float, d: float) -> tuple[float, float, float, float, float]:
    """One OU term (rate lambda, variance a^2) over a gap d (paper eq. (1)): phi,
    d phi / d log lambda, Q, dQ / d log lambda, dQ / d log a; also the one-term path's."""
    lam_d = rate * d
    phi = math.exp(-lam_d)
    om = -math.expm1(-2.0 * lam_d)  # 1 - phi^2
    return phi, -lam_d * phi, a2 * om, 2.0 * a2 * lam_d * phi * phi, 2.0 * a2 * om


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_predict_means(
    my: FloatArray,
    m1: FloatArray,
    dmy: FloatArray,
    dm1: FloatArray,
    work: FloatArray,
    nj: int,
    npar: int,
) -> None:
    """:func:`_sum_reml_predict_mean` of both filters in one loop (faster than two calls,
    as :func:`_sum_reml_update_means`)."""
    phi = work[0]
    dphi = work[1]  # d phi_a / d log lambda_a
    for p in range(npar):
        for a in range(nj):
            extra_y = 0.0
            extra_1 = 0.0
            if p == 2 * a:
                extra_y = dphi[a] * my[a]
                extra_1 = dphi[a] * m1[a]
            dmy[p, a] = phi[a] * dmy[p, a] + extra_y
            dm1[p, a] = phi[a] * dm1[p, a] + extra_1
    for a in range(nj):
        my[a] *= phi[a]
        m1[a] *= phi[a]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_transition(
    d: float, rates: FloatArray, a2: FloatArray, work: FloatArray, nj: int
) -> None:
    """Transition of :func:`_sum_reml_predict_cov` over a gap d into ``work`` [5, J]:
    :func:`ou_transition` of each term."""
    for a in range(nj):
        work[0, a], work[1, a], work[2, a], work[3, a], work[4, a] = ou_transition(
            rates[a], a2[a], d
        )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_predict_cov(
    cov: FloatArray, dcov: FloatArray, work: FloatArray, nj: int, npar: int
) -> None:
    """Prediction of the covariance and its sensitivities over one gap (``work`` as above):
    P- = Phi P Phi^T + Q, dP- = dPhi P Phi^T + Phi P dPhi^T + Phi dP Phi^T + dQ."""
    phi = work[0]
    dphi = work[1]
    q = work[2]
    dq_l = work[3]
    dq_a = work[4]
    for p in range(npar):
        for a in range(nj):
            for b in range(nj):
                val = phi[a] * phi[b] * dcov[p, a, b]
                if p == 2 * a:
                    val += dphi[a] * phi[b] * cov[a, b]
                if p == 2 * b:
                    val += phi[a] * dphi[b] * cov[a, b]
                dcov[p, a, b] = val
        for a in range(nj):
            if p == 2 * a:
                dcov[p, a, a] += dq_l[a]
            elif p == 2 * a + 1:
                dcov[p, a, a] += dq_a[a]
    for a in range(nj):
        for b in range(nj):
            cov[a, b] *= phi[a] * phi[b]
        cov[a, a] += q[a]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _steady_gap(dts: FloatArray, rate_max: float) -> float:
    """The gap of an evenly spaced log (see ``_GAP_TOL``), or -1 where most gaps differ."""
    n_gaps = dts.shape[0]
    gap = dts[n_gaps // 2]
    same = 0
    for k in range(n_gaps):
        if abs(dts[k] - gap) * rate_max <= _GAP_TOL:
            same += 1
    return gap if 2 * same > n_gaps else -1.0


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _steady_frame(y: FloatArray, dts: FloatArray, k: int, gap_ss: float, rate: float) -> bool:
    """True if frame ``k`` is observed and the gap after it (if any) is the steady gap."""
    yk: float = y[k]
    return yk == yk and (k == y.shape[0] - 1 or abs(dts[k] - gap_ss) * rate <= _GAP_TOL)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_fixed_point(
    r: float,
    dr: FloatArray,
    cov: FloatArray,
    dcov: FloatArray,
    trans: FloatArray,
    work: FloatArray,
    dwork: FloatArray,
    dsp: FloatArray,
    max_iter: int,
    nj: int,
    npar: int,
) -> bool:
    """Iterate update + prediction of P and dP (no data) from ``cov``/``dcov`` at the gap of
    ``trans`` until they stop changing (to rounding); True if they did within ``max_iter``.
    ``cov``/``dcov`` then hold the predicted fixed point."""
    prev = np.empty((npar + 1, nj, nj))
    for _ in range(max_iter):
        for a in range(nj):
            for b in range(nj):
                prev[0, a, b] = cov[a, b]
                for p in range(npar):
                    prev[p + 1, a, b] = dcov[p, a, b]
        s = _sum_reml_gains(r, dr, cov, dcov, work, dwork, dsp, nj, npar)
        _sum_reml_update_cov(cov, dcov, work, dwork, 1.0 / s, nj, npar)
        _sum_reml_predict_cov(cov, dcov, trans, nj, npar)
        change = 0.0
        for a in range(nj):
            for b in range(nj):
                change = max(change, abs(cov[a, b] - prev[0, a, b]) / (abs(cov[a, b]) + s))
                for p in range(npar):
                    change = max(
                        change, abs(dcov[p, a, b] - prev[p + 1, a, b]) / (abs(dcov[p, a, b]) + s)
                    )
        if change <= 2.5e-16:
            return True
    return False


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _near_fixed_point(
    cov: FloatArray,
    dcov: FloatArray,
    cov_ss: FloatArray,
    dcov_ss: FloatArray,
    s_ss: float,
    nj: int,
    npar: int,
) -> bool:
    """True if P and dP are within ``_STEADY_TOL`` x S of the steady state."""
    tol = _STEADY_TOL * s_ss
    for a in range(nj):
        for b in range(nj):
            if abs(cov[a, b] - cov_ss[a, b]) > tol:
                return False
            for p in range(npar):
                if abs(dcov[p, a, b] - dcov_ss[p, a, b]) > tol:
                    return False
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reml_value_grad(
    y: FloatArray,
    dts: FloatArray,
    rates: FloatArray,
    scales: FloatArray,
    noise: float,
    grad: FloatArray,
    steady: bool = True,
) -> tuple[float, float, float, int]:
    """Restricted log-likelihood of one series with an unknown constant mean.

    Model y = mu 1 + f + eps, f a sum of J OU terms (rates, scales [J]), eps white
    with sd ``noise``; frames at gaps ``dts`` [N-1]; NaN = missing.  Two filters
    share one gain sequence: on y and on the regressor 1.  With
    A = y'K^-1 y, B = 1'K^-1 y, C = 1'K^-1 1 (all sums of innovations^2 / S)

        l_R = -1/2 [ sum log S_k + A - B^2/C + log C + (n - 1) log 2 pi ]

    (Harville 1977; REML for the mean removes the O(1/T) bias of plain ML in
    lambda), and mu_hat = B / C is the GLS mean.  ``grad`` [2J+1] receives
    d l_R / d(log lambda_1, log a_1, ..., log lambda_J, log a_J, log sigma) by
    forward sensitivities.  Returns (l_R, mu_hat, C, n_observed).  ``steady``: take the
    steady-state shortcut (``_STEADY_TOL``); False gives the plain recursion.
    Two terms take the same recursion with J = 2 and P = 5 known when compiled, so
    that its loops unroll: the same operations in the same order (the same bits).
    """
    nj = rates.shape[0]
    if nj == 2:
        return _reml_sum(y, dts, rates, scales, noise, grad, 2, 5, steady)
    return _reml_sum(y, dts, rates, scales, noise, grad, nj, 2 * nj + 1, steady)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_steady_run(
    y: FloatArray,
    dts: FloatArray,
    k: int,
    gap_ss: float,
    rate_max: float,
    inv_s_ss: float,
    log_s_ss: float,
    work_ss: FloatArray,
    dwork_ss: FloatArray,
    dsp_ss: FloatArray,
    trans_ss: FloatArray,
    my: FloatArray,
    m1: FloatArray,
    dmy: FloatArray,
    dm1: FloatArray,
    acc4: FloatArray,
    dacc: FloatArray,
    m1_prev: FloatArray,
    dm1_prev: FloatArray,
    dv1_fix: FloatArray,
    nj: int,
    npar: int,
) -> tuple[int, int, bool]:
    """The frozen-gain frames of :func:`_reml_sum` from frame ``k`` on: only the means move,
    until a missing frame or another gap; the regressor's filter (data-free too) is
    skipped once it stops changing (exactly: then it would repeat the same values),
    tested every 16 frames.  ``dv1_fix`` [P]: the regressor's innovation sensitivities
    once its filter is fixed.  Returns (the frame that ends the
    run, frames used, True if the run reached the last frame)."""
    n = y.shape[0]
    yk = y[k]
    used = 0
    fixed_1 = False
    since = 0
    v1_fix = 0.0
    while True:
        if fixed_1:
            _sum_reml_update_y(
                yk, inv_s_ss, log_s_ss, work_ss[1], dwork_ss[1], dsp_ss,
                my, dmy, v1_fix, dv1_fix, acc4, dacc, nj, npar,
            )  # fmt: skip
        else:
            _sum_reml_update_means(
                yk, inv_s_ss, log_s_ss, work_ss[1], dwork_ss[1], dsp_ss,
                my, m1, dmy, dm1, acc4, dacc, nj, npar,
            )  # fmt: skip
        used += 1
        if k == n - 1:
            return k, used, True
        if fixed_1:
            _sum_reml_predict_mean(my, dmy, trans_ss, nj, npar)
        else:
            _sum_reml_predict_means(my, m1, dmy, dm1, trans_ss, nj, npar)
            since += 1
            if since == 16:
                m1_prev[:] = m1
                dm1_prev[:] = dm1
            elif since == 17:
                since = 0
                if np.array_equal(m1, m1_prev) and np.array_equal(dm1, dm1_prev):
                    fixed_1 = True
                    v1_fix = _regressor_innovation(m1, dm1, dv1_fix, nj, npar)
        k += 1
        yk = y[k]
        if not _steady_frame(y, dts, k, gap_ss, rate_max):
            return k, used, False


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _reml_sum(
    y: FloatArray,
    dts: FloatArray,
    rates: FloatArray,
    scales: FloatArray,
    noise: float,
    grad: FloatArray,
    nj: int,
    npar: int,
    steady_ok: bool,
) -> tuple[float, float, float, int]:
    """The recursion of :func:`reml_value_grad` for J = ``nj`` terms, P = ``npar``."""
    n = y.shape[0]
    r = noise * noise
    dr = np.zeros(npar)
    dr[npar - 1] = 2.0 * r
    a2 = scales * scales
    my = np.zeros(nj)
    m1 = np.zeros(nj)
    cov = np.zeros((nj, nj))
    for a in range(nj):
        cov[a, a] = a2[a]
    dmy = np.zeros((npar, nj))
    dm1 = np.zeros((npar, nj))
    dcov = np.zeros((npar, nj, nj))
    for a in range(nj):
        dcov[2 * a + 1, a, a] = 2.0 * a2[a]
    acc4 = np.zeros(4)  # sum log S, A, B, C
    dacc = np.zeros((4, npar))
    work = np.empty((2, nj))
    dwork = np.empty((2, npar, nj))
    dsp = np.empty(npar)
    trans = np.empty((5, nj))
    # steady state (see _STEADY_TOL): the fixed point of P, dP at the log's gap
    rate_max = 0.0
    for a in range(nj):
        rate_max = max(rate_max, rates[a])
    gap_ss = _steady_gap(dts, rate_max) if steady_ok and n >= _STEADY_MIN_FRAMES else -1.0
    trans_ss = np.empty((5, nj))
    cov_ss = cov.copy()
    dcov_ss = dcov.copy()
    work_ss = np.empty((2, nj))
    dwork_ss = np.empty((2, npar, nj))
    dsp_ss = np.empty(npar)
    steady = False
    s_ss = 1.0
    if gap_ss > 0.0:
        _sum_reml_transition(gap_ss, rates, a2, trans_ss, nj)
        max_iter = int(n * _STEADY_MAX_FRACTION)
        steady = _sum_reml_fixed_point(
            r, dr, cov_ss, dcov_ss, trans_ss, work, dwork, dsp, max_iter, nj, npar
        )
        if steady:
            s_ss = _sum_reml_gains(r, dr, cov_ss, dcov_ss, work_ss, dwork_ss, dsp_ss, nj, npar)
    inv_s_ss = 1.0 / s_ss
    log_s_ss = math.log(s_ss)
    m1_prev = np.empty(nj)
    dm1_prev = np.empty((npar, nj))
    dv1_fix = np.empty(npar)
    last_dt = -1.0
    nobs = 0
    k = 0
    while k < n:
        yk = y[k]
        if (
            steady
            and _steady_frame(y, dts, k, gap_ss, rate_max)
            and _near_fixed_point(cov, dcov, cov_ss, dcov_ss, s_ss, nj, npar)
        ):
            # frozen gains: only the means move, until a missing frame or another gap;
            # the regressor's filter (data-free too) is skipped once it stops changing
            # (exactly: then it would repeat the same values), tested every 16 frames
            cov[:] = cov_ss
            dcov[:] = dcov_ss
            k, used, done = _sum_reml_steady_run(
                y, dts, k, gap_ss, rate_max, inv_s_ss, log_s_ss, work_ss, dwork_ss, dsp_ss,
                trans_ss, my, m1, dmy, dm1, acc4, dacc, m1_prev, dm1_prev, dv1_fix, nj, npar,
            )  # fmt: skip
            nobs += used
            if done:
                break
            continue
        if yk == yk:
            s = _sum_reml_gains(r, dr, cov, dcov, work, dwork, dsp, nj, npar)
            inv_s = 1.0 / s
            _sum_reml_update_means(
                yk, inv_s, math.log(s), work[1], dwork[1], dsp,
                my, m1, dmy, dm1, acc4, dacc, nj, npar,
            )  # fmt: skip
            _sum_reml_update_cov(cov, dcov, work, dwork, inv_s, nj, npar)
            nobs += 1
        if k == n - 1:
            break
        if dts[k] != last_dt:
            _sum_reml_transition(dts[k], rates, a2, trans, nj)
            last_dt = dts[k]
        _sum_reml_predict_means(my, m1, dmy, dm1, trans, nj, npar)
        _sum_reml_predict_cov(cov, dcov, trans, nj, npar)
        k += 1
    return reml_from_sums(acc4, dacc, nobs, grad)

"""The numerical core's fast paths: exact O(N) likelihoods of sums of OU terms by Kalman recursion.

The OU kernel (paper eq. (4)) is Markov (Doob 1942): with frames spaced Delta apart,

    x_{k+1} = phi x_k + w_k,  phi = exp(-lambda Delta),  var(w) = a^2 (1 - phi^2)
    y_k     = x_k + v_k,      var(v) = sigma^2,

so the prediction-error decomposition of the Gaussian likelihood (paper eq. (2),
label eq:equationBI)

    log p(y) = -1/2 sum_k [ log(2 pi S_k) + v_k^2 / S_k ]

with innovations v_k and their variances S_k from a Kalman filter is *exact*
(Schweppe 1965; Harvey 1989, sec. 3.4) and costs O(N) time and O(1) memory per
series.  No N x N matrix is ever formed.  Missing frames (NaN) are skipped in
the update step, which gives the exact marginal likelihood of the observed ones.

Kernels with J > 1 OU terms use the same recursion with a J-dimensional state
(diagonal transition).  Gradients for calibration (paper eq. (3), label
eq:Gderivates) are obtained by *forward sensitivities*: the derivatives of the
filter's mean and covariance are propagated along the same recursion, so the
gradient is O(N J^3 p) instead of the O(N^3) of ``tr((phi phi^T - K^-1) dK)``.

Everything here works on plain float64 arrays; :mod:`.likelihood` validates
user input and chooses the path by the kernel's kind.  These hand-written
recursions are the hot paths for the OU kernels (diagonal transition, h = 1,
steady-state and shared-gain shortcuts); :mod:`.statespace` holds the general
recursions for any state-space kernel, which are their tested reference
(tests/test_kernel_terms.py), as is ``kalman_loglik_numpy``, a pure-numpy
version of the scalar filter.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray

LOG_2PI = math.log(2.0 * math.pi)

# Flush the running product of innovation variances into the log-determinant when
# it leaves this range: one log per many frames instead of one per frame.
_PROD_HI = 1e150
_PROD_LO = 1e-150


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _ou_loglik_per_sensor(
    yT: FloatArray,
    rate: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    spacing: FloatArray,
    out: FloatArray,
) -> None:
    """Scalar OU Kalman filter, one kernel per sensor, NaN = missing.

    yT [M, N] (sensor-major), rate/scale2/noise2 [M], spacing [T] -> out [T, M].
    """
    m_sensors, n = yT.shape
    for t in range(spacing.shape[0]):
        for i in range(m_sensors):
            lam_d = rate[i] * spacing[t]
            phi = math.exp(-lam_d)
            phi2 = phi * phi
            q = -scale2[i] * math.expm1(-2.0 * lam_d)  # a^2 (1 - phi^2), accurate for small lam_d
            r = noise2[i]
            m = 0.0
            p = scale2[i]  # stationary prior variance
            quad = 0.0
            logdet = 0.0
            prod = 1.0
            nobs = 0
            # Steady state: once the Riccati recursion has converged (to rounding),
            # S, K and the posterior variance stay fixed while frames keep coming.
            converged = False
            s = 1.0
            gain = 0.0
            p_post = 0.0
            for k in range(n):
                yk = yT[i, k]
                if yk == yk:  # observed (NaN != NaN)
                    if not converged:
                        s = p + r
                        gain = p / s
                        p_post = p * r / s  # = p - p^2/s, without cancellation
                    prod *= s
                    if prod > _PROD_HI or prod < _PROD_LO:
                        logdet += math.log(prod)
                        prod = 1.0
                    v = yk - m
                    quad += v * v / s
                    m = phi * (m + gain * v)
                    nobs += 1
                    p_next = phi2 * p_post + q
                    if not converged and abs(p_next - p) <= 1e-15 * p:
                        converged = True
                    p = p_next
                else:
                    converged = False
                    m = phi * m
                    p = phi2 * p + q
            logdet += math.log(prod)
            out[t, i] = -0.5 * (quad + logdet + nobs * LOG_2PI)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _ou_loglik_per_sensor_complete(
    y: FloatArray,
    rate: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    spacing: FloatArray,
    out: FloatArray,
) -> None:
    """Scalar OU Kalman filter, one kernel per sensor, no missing frames.

    Same recursion as :func:`_ou_loglik_per_sensor`, with the loops swapped so the
    inner loop runs across sensors (SIMD-friendly).  y [N, M] -> out [T, M].
    """
    n, m_sensors = y.shape
    mean = np.empty(m_sensors)
    p = np.empty(m_sensors)
    quad = np.empty(m_sensors)
    logdet = np.empty(m_sensors)
    prod = np.empty(m_sensors)
    phi = np.empty(m_sensors)
    phi2 = np.empty(m_sensors)
    q = np.empty(m_sensors)
    s_inv = np.empty(m_sensors)
    gain = np.empty(m_sensors)
    for t in range(spacing.shape[0]):
        for i in range(m_sensors):
            lam_d = rate[i] * spacing[t]
            phi[i] = math.exp(-lam_d)
            phi2[i] = phi[i] * phi[i]
            q[i] = -scale2[i] * math.expm1(-2.0 * lam_d)
            mean[i] = 0.0
            p[i] = scale2[i]
            quad[i] = 0.0
            logdet[i] = 0.0
            prod[i] = 1.0
        k = 0
        while k < n:
            converged = True
            for i in range(m_sensors):
                r = noise2[i]
                s = p[i] + r
                inv_s = 1.0 / s
                v = y[k, i] - mean[i]
                quad[i] += v * v * inv_s
                mean[i] = phi[i] * (mean[i] + p[i] * inv_s * v)
                p_next = phi2[i] * (p[i] * r * inv_s) + q[i]
                if abs(p_next - p[i]) > 1e-15 * p[i]:
                    converged = False
                p[i] = p_next
                prod[i] *= s
            # one log per 8 frames: S_k >= a^2 (1 - phi^2) keeps 8-fold products in range
            if (k & 7) == 7 or k == n - 1:
                for i in range(m_sensors):
                    logdet[i] += math.log(prod[i])
                    prod[i] = 1.0
            k += 1
            if converged:
                break
        if k < n:
            # Riccati recursion converged for every sensor: S and K stay fixed from here
            for i in range(m_sensors):
                logdet[i] += math.log(prod[i]) + (n - k) * math.log(p[i] + noise2[i])
                prod[i] = 1.0
                s_inv[i] = 1.0 / (p[i] + noise2[i])
                gain[i] = phi[i] * p[i] * s_inv[i]
            for kk in range(k, n):
                for i in range(m_sensors):
                    v = y[kk, i] - mean[i]
                    quad[i] += v * v * s_inv[i]
                    mean[i] = phi[i] * mean[i] + gain[i] * v
        for i in range(m_sensors):
            out[t, i] = -0.5 * (quad[i] + logdet[i] + n * LOG_2PI)


@numba.njit(cache=True, nogil=True, error_model="numpy", fastmath=True)
def _mean_recursion_row(
    y_row: FloatArray, mean: FloatArray, quad: FloatArray, inv_s: float, gain: float, phi: float
) -> None:
    """One frame of the shared-gain mean recursion for all sensors (a separate function so
    LLVM sees distinct arrays and vectorises it): v = y - m; quad += v^2 / S; m <- phi m + phi K v."""
    for i in range(y_row.shape[0]):
        v = y_row[i] - mean[i]
        quad[i] += v * v * inv_s
        mean[i] = phi * mean[i] + gain * v


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _ou_loglik_shared(
    y: FloatArray,
    rate: float,
    scale2: float,
    noise2: float,
    spacing: FloatArray,
    out: FloatArray,
) -> None:
    """Scalar OU Kalman filter, one kernel for all sensors, no missing frames.

    The variance recursion (S_k, K_k) does not depend on the data, so it is run
    once per candidate spacing and shared by all M sensors; the per-sensor work is
    then a three-flop mean recursion that vectorises across sensors.
    y [N, M] (frame-major) -> out [T, M].
    """
    n, m_sensors = y.shape
    inv_s = np.empty(n)
    gain = np.empty(n)  # phi * K_k: the gain folded into the prediction
    for t in range(spacing.shape[0]):
        lam_d = rate * spacing[t]
        phi = math.exp(-lam_d)
        phi2 = phi * phi
        q = -scale2 * math.expm1(-2.0 * lam_d)
        p = scale2
        logdet = 0.0
        prod = 1.0
        for k in range(n):
            s = p + noise2
            inv_s[k] = 1.0 / s
            gain[k] = phi * p / s
            prod *= s
            if prod > _PROD_HI or prod < _PROD_LO:
                logdet += math.log(prod)
                prod = 1.0
            p = phi2 * (p * noise2 / s) + q
        logdet += math.log(prod)
        mean = np.zeros(m_sensors)
        quad = np.zeros(m_sensors)
        for k in range(n):
            _mean_recursion_row(y[k], mean, quad, inv_s[k], gain[k], phi)
        const = logdet + n * LOG_2PI
        for i in range(m_sensors):
            out[t, i] = -0.5 * (quad[i] + const)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sum_ou_loglik(
    yT: FloatArray,
    rates: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    spacing: FloatArray,
    steps: FloatArray,
    out: FloatArray,
) -> None:
    """Kalman filter for a sum of J OU terms (J-dim diagonal state), NaN = missing.

    yT [M, N]; rates/scale2 [J, M]; noise2 [M]; spacing [T]; steps [N-1]: the
    gap between frames k and k+1 is ``spacing[t] * steps[k]``.  -> out [T, M].
    """
    m_sensors, n = yT.shape
    nj = rates.shape[0]
    mean = np.empty(nj)
    cov = np.empty((nj, nj))
    ph = np.empty(nj)
    gain = np.empty(nj)
    phi = np.empty(nj)
    q = np.empty(nj)
    tmp = np.empty((nj, nj))
    for t in range(spacing.shape[0]):
        for i in range(m_sensors):
            r = noise2[i]
            for a in range(nj):
                mean[a] = 0.0
                for b in range(nj):
                    cov[a, b] = 0.0
                cov[a, a] = scale2[a, i]
            quad = 0.0
            logdet = 0.0
            prod = 1.0
            nobs = 0
            last_step = -1.0  # the transition is recomputed only when the gap changes
            for k in range(n):
                yk = yT[i, k]
                if yk == yk:
                    s = r
                    pred = 0.0
                    for a in range(nj):
                        acc = 0.0
                        for b in range(nj):
                            acc += cov[a, b]
                        ph[a] = acc
                        s += acc
                        pred += mean[a]
                    for a in range(nj):
                        gain[a] = ph[a] / s
                    v = yk - pred
                    quad += v * v / s
                    prod *= s
                    if prod > _PROD_HI or prod < _PROD_LO:
                        logdet += math.log(prod)
                        prod = 1.0
                    nobs += 1
                    for a in range(nj):
                        mean[a] += gain[a] * v
                    # Joseph form (I - K h^T) P (I - K h^T)^T + K R K^T: symmetric, PSD.
                    for a in range(nj):
                        for b in range(nj):
                            tmp[a, b] = cov[a, b] - gain[a] * ph[b]
                    for a in range(nj):
                        acc = 0.0
                        for c in range(nj):
                            acc += tmp[a, c]
                        for b in range(nj):
                            cov[a, b] = tmp[a, b] - acc * gain[b] + gain[a] * r * gain[b]
                if k == n - 1:
                    break
                if steps[k] != last_step:
                    last_step = steps[k]
                    d = spacing[t] * last_step
                    for a in range(nj):
                        lam_d = rates[a, i] * d
                        phi[a] = math.exp(-lam_d)
                        q[a] = -scale2[a, i] * math.expm1(-2.0 * lam_d)
                for a in range(nj):
                    mean[a] *= phi[a]
                for a in range(nj):
                    for b in range(nj):
                        cov[a, b] *= phi[a] * phi[b]
                    cov[a, a] += q[a]
            logdet += math.log(prod)
            out[t, i] = -0.5 * (quad + logdet + nobs * LOG_2PI)


def kalman_loglik_numpy(
    y: FloatArray,
    rate: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    spacing: FloatArray,
) -> FloatArray:
    """Pure-numpy reference of the scalar OU filter, batched over [T, M].

    y [N, M] with NaN = missing; rate/scale2/noise2 [M]; spacing [T] -> [T, M].
    Slower than the compiled path but free of numba; used to cross-check it.
    """
    n, _m_sensors = y.shape
    lam_d = spacing[:, None] * rate[None, :]
    phi = np.exp(-lam_d)
    q = -scale2[None, :] * np.expm1(-2.0 * lam_d)
    mean = np.zeros_like(lam_d)
    p = np.broadcast_to(scale2, lam_d.shape).copy()
    ll = np.zeros_like(lam_d)
    for k in range(n):
        yk = y[k][None, :]
        obs = np.broadcast_to(~np.isnan(yk), lam_d.shape)
        s = p + noise2[None, :]
        v = np.where(obs, np.nan_to_num(yk) - mean, 0.0)
        ll -= np.where(obs, 0.5 * (LOG_2PI + np.log(s) + v * v / s), 0.0)
        mean = np.where(obs, mean + p / s * v, mean)
        p = np.where(obs, p * noise2[None, :] / s, p)
        mean = phi * mean
        p = phi * phi * p + q
    return ll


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
    s = r
    for a in range(nj):
        acc = 0.0
        for b in range(nj):
            acc += cov[a, b]
        ph[a] = acc
        s += acc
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
    and their sensitivities, given the gains of :func:`_sum_reml_gains`.
    """
    py = 0.0
    p1 = 0.0
    for a in range(nj):
        py += my[a]
        p1 += m1[a]
    vy_k = yk - py
    v1_k = 1.0 - p1
    acc4[0] += log_s
    acc4[1] += vy_k * vy_k * inv_s
    acc4[2] += v1_k * vy_k * inv_s
    acc4[3] += v1_k * v1_k * inv_s
    for p in range(npar):
        dvy = 0.0
        dv1 = 0.0
        for a in range(nj):
            dvy -= dmy[p, a]
            dv1 -= dm1[p, a]
        d = dsp[p]
        dacc[0, p] += d
        dacc[1, p] += (2.0 * vy_k * dvy - vy_k * vy_k * d) * inv_s
        dacc[2, p] += (dv1 * vy_k + v1_k * dvy - v1_k * vy_k * d) * inv_s
        dacc[3, p] += (2.0 * v1_k * dv1 - v1_k * v1_k * d) * inv_s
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
    acc4[0] += log_s
    acc4[1] += vy_k * vy_k * inv_s
    acc4[2] += v1_k * vy_k * inv_s
    acc4[3] += v1_k * v1_k * inv_s
    for p in range(npar):
        dvy = 0.0
        for a in range(nj):
            dvy -= dmy[p, a]
        d = dsp[p]
        dacc[0, p] += d
        dacc[1, p] += (2.0 * vy_k * dvy - vy_k * vy_k * d) * inv_s
        dacc[2, p] += (dv1[p] * vy_k + v1_k * dvy - v1_k * vy_k * d) * inv_s
        dacc[3, p] += (2.0 * v1_k * dv1[p] - v1_k * v1_k * d) * inv_s
        for a in range(nj):
            dmy[p, a] += dgain[p, a] * vy_k + gain[a] * dvy
    for a in range(nj):
        my[a] += gain[a] * vy_k


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_predict_y(
    my: FloatArray, dmy: FloatArray, work: FloatArray, nj: int, npar: int
) -> None:
    """:func:`_sum_reml_predict_means` for the data's filter only."""
    phi = work[0]
    dphi = work[1]
    for p in range(npar):
        for a in range(nj):
            extra_y = 0.0
            if p == 2 * a:
                extra_y = dphi[a] * my[a]
            dmy[p, a] = phi[a] * dmy[p, a] + extra_y
    for a in range(nj):
        my[a] *= phi[a]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sum_reml_transition(
    d: float, rates: FloatArray, a2: FloatArray, work: FloatArray, nj: int
) -> None:
    """Transition of :func:`_sum_reml_predict_cov` over a gap d into ``work`` [5, J]:
    phi, d phi / d log lambda, Q, dQ / d log lambda, dQ / d log a (paper eq. (1))."""
    for a in range(nj):
        lam_d = rates[a] * d
        work[0, a] = math.exp(-lam_d)
        work[1, a] = -lam_d * work[0, a]
        om = -math.expm1(-2.0 * lam_d)  # 1 - phi^2
        work[2, a] = a2[a] * om
        work[3, a] = 2.0 * a2[a] * lam_d * work[0, a] * work[0, a]
        work[4, a] = 2.0 * a2[a] * om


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
    """Prediction of the two filters' means (diagonal Phi), sensitivities first (they
    need the pre-prediction m); ``work`` [5, J] holds :func:`_sum_reml_transition`."""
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
    """
    nj = rates.shape[0]
    return _reml_sum(y, dts, rates, scales, noise, grad, nj, 2 * nj + 1, steady)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _reml_ou2(
    y: FloatArray,
    dts: FloatArray,
    rates: FloatArray,
    scales: FloatArray,
    noise: float,
    grad: FloatArray,
    steady: bool,
) -> tuple[float, float, float, int]:
    """:func:`reml_value_grad` for two OU terms: the same operations in the same order
    (the same bits), with J = 2 and P = 5 known when compiled, so the loops unroll."""
    return _reml_sum(y, dts, rates, scales, noise, grad, 2, 5, steady)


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
    tested every 16 frames.  Returns (the frame that ends the run, frames used, True if
    the run reached the last frame)."""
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
            _sum_reml_predict_y(my, dmy, trans_ss, nj, npar)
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
                    p1 = 0.0
                    for a in range(nj):
                        p1 += m1[a]
                    v1_fix = 1.0 - p1
                    for p in range(npar):
                        dv1 = 0.0
                        for a in range(nj):
                            dv1 -= dm1[p, a]
                        dv1_fix[p] = dv1
        k += 1
        yk = y[k]
        if not (yk == yk and (k == n - 1 or abs(dts[k] - gap_ss) * rate_max <= _GAP_TOL)):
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
            and yk == yk
            and (k == n - 1 or abs(dts[k] - gap_ss) * rate_max <= _GAP_TOL)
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
    sum_logs, aa, bb, cc = acc4[0], acc4[1], acc4[2], acc4[3]
    value = -0.5 * (sum_logs + aa - bb * bb / cc + math.log(cc) + (nobs - 1) * LOG_2PI)
    for p in range(npar):
        grad[p] = -0.5 * (
            dacc[0, p]
            + dacc[1, p]
            - 2.0 * bb * dacc[2, p] / cc
            + bb * bb * dacc[3, p] / (cc * cc)
            + dacc[3, p] / cc
        )
    return value, bb / cc, cc, nobs


# --------------------------------------------------------------------------
# Expected Fisher information about the spacing (Cramer-Rao bound)
# --------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True, error_model="numpy")
def fisher_spacing(
    observed: NDArray[np.bool_],
    rates: FloatArray,
    scales: FloatArray,
    noise: float,
    spacing: float,
) -> float:
    """Expected Fisher information I(Delta) of one series about the frame spacing.

    Exact for the linear Gaussian state-space model, in O(N J^3), after
    Cavanaugh & Shumway (1996): with innovations v_k ~ N(0, S_k),

        I = sum_k [ 1/2 (dS_k / S_k)^2 + E[(dv_k)^2] / S_k ],

    where dv_k = -h' g_k and g_k = d m_k^- / d Delta is a linear function of past
    data whose covariance is propagated jointly with the predicted mean:
    z = (m^-, g), z' = A z + b v.  ``observed`` [N] marks non-missing frames.
    """
    n = observed.shape[0]
    nj = rates.shape[0]
    r = noise * noise
    dim = 2 * nj
    cov = np.zeros((nj, nj))
    dcov = np.zeros((nj, nj))
    for a in range(nj):
        cov[a, a] = scales[a] * scales[a]
    cz = np.zeros((dim, dim))
    phi = np.empty(nj)
    dphi = np.empty(nj)
    q = np.empty(nj)
    dq = np.empty(nj)
    for a in range(nj):
        lam_d = rates[a] * spacing
        phi[a] = math.exp(-lam_d)
        dphi[a] = -rates[a] * phi[a]
        q[a] = -scales[a] * scales[a] * math.expm1(-2.0 * lam_d)
        dq[a] = 2.0 * scales[a] * scales[a] * rates[a] * phi[a] * phi[a]
    amat = np.zeros((dim, dim))
    bvec = np.zeros(dim)
    ph = np.empty(nj)
    dph = np.empty(nj)
    gain = np.empty(nj)
    dgain = np.empty(nj)
    tmp = np.empty((dim, dim))
    info = 0.0
    for k in range(n):
        obs = observed[k]
        s = 1.0
        if obs:
            s = r
            ds = 0.0
            for a in range(nj):
                acc = 0.0
                dacc = 0.0
                for b in range(nj):
                    acc += cov[a, b]
                    dacc += dcov[a, b]
                ph[a] = acc
                dph[a] = dacc
                s += acc
                ds += dacc
            # E[(h' g)^2] = h' C_gg h
            egg = 0.0
            for a in range(nj):
                for b in range(nj):
                    egg += cz[nj + a, nj + b]
            info += 0.5 * (ds / s) ** 2 + egg / s
            for a in range(nj):
                gain[a] = ph[a] / s
                dgain[a] = (dph[a] - gain[a] * ds) / s
            for a in range(nj):
                for b in range(nj):
                    dcov[a, b] -= dgain[a] * ph[b] + gain[a] * dph[b]
            for a in range(nj):
                for b in range(nj):
                    cov[a, b] -= ph[a] * ph[b] / s
        else:
            for a in range(nj):
                gain[a] = 0.0
                dgain[a] = 0.0
        if k == n - 1:
            break
        # z' = A z + b v, A = [[Phi, 0], [dPhi, Phi (I - K h')]], b = [Phi K ; dPhi K + Phi dK]
        for a in range(dim):
            bvec[a] = 0.0
            for b in range(dim):
                amat[a, b] = 0.0
        for a in range(nj):
            amat[a, a] = phi[a]
            amat[nj + a, a] = dphi[a]
            for b in range(nj):
                amat[nj + a, nj + b] = phi[a] * ((1.0 if a == b else 0.0) - gain[a])
            bvec[a] = phi[a] * gain[a]
            bvec[nj + a] = dphi[a] * gain[a] + phi[a] * dgain[a]
        for a in range(dim):
            for b in range(dim):
                acc = 0.0
                for c in range(dim):
                    acc += amat[a, c] * cz[c, b]
                tmp[a, b] = acc
        for a in range(dim):
            for b in range(dim):
                acc = 0.0
                for c in range(dim):
                    acc += tmp[a, c] * amat[b, c]
                cz[a, b] = acc + (bvec[a] * bvec[b] * s if obs else 0.0)
        # predict P and dP/dDelta
        for a in range(nj):
            for b in range(nj):
                dcov[a, b] = (
                    phi[a] * phi[b] * dcov[a, b] + (dphi[a] * phi[b] + phi[a] * dphi[b]) * cov[a, b]
                )
                cov[a, b] *= phi[a] * phi[b]
            cov[a, a] += q[a]
            dcov[a, a] += dq[a]
    return info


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
        if not (yk == yk and (k == n - 1 or abs(dts[k] - gap_ss) * rate <= _GAP_TOL)):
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
            and yk == yk
            and (k == n - 1 or abs(dts[k] - gap_ss) * rate <= _GAP_TOL)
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def fisher_spacing_batch(
    observedT: NDArray[np.bool_],
    rates: FloatArray,
    scales: FloatArray,
    noise: FloatArray,
    spacing: float,
    out: FloatArray,
) -> None:
    """:func:`fisher_spacing` for M sensors: observedT [M, N], rates/scales [J, M], noise [M] -> out [M]."""
    m_sensors = observedT.shape[0]
    for i in range(m_sensors):
        out[i] = fisher_spacing(
            observedT[i],
            np.ascontiguousarray(rates[:, i]),
            np.ascontiguousarray(scales[:, i]),
            noise[i],
            spacing,
        )

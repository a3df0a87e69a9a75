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
gradient is O(N J^3 p) instead of the O(N^3) of ``tr((phi phi^T - K^-1) dK)``;
that restricted likelihood is in :mod:`.kalman_reml` (J terms) and
:mod:`.kalman_reml_fast` (one term, and the batch entry).  This module holds the
likelihoods and the Fisher information about the spacing.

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


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_step(rate: float, scale2: float, gap: float) -> tuple[float, float]:
    """One OU step over ``gap`` (module docstring): phi = exp(-lambda Delta) and the process
    noise q = a^2 (1 - phi^2), as -a^2 expm1(-2 lambda Delta): accurate for small gaps."""
    lam_d = rate * gap
    return math.exp(-lam_d), -scale2 * math.expm1(-2.0 * lam_d)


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
            phi, q = _ou_step(rate[i], scale2[i], spacing[t])
            phi2 = phi * phi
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
            phi[i], q[i] = _ou_step(rate[i], scale2[i], spacing[t])
            phi2[i] = phi[i] * phi[i]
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _mean_recursion_row(
    y_row: FloatArray, mean: FloatArray, quad: FloatArray, inv_s: float, gain: float, phi: float
) -> None:
    """One frame of the shared-gain mean recursion for all sensors (a separate function so
    LLVM sees distinct arrays and vectorises it): v = y - m; quad += v^2 / S; m <- phi m + phi K v.

    Without fast-math: each operation is rounded on its own, so the result does not
    depend on how (or whether) a machine's compiler vectorises the loop, and
    :func:`.batch_likelihood._mean_recursions` reproduces it bit for bit on any CPU
    (with fast-math, fused multiply-adds in the vector body but not in the scalar
    tail, at a width that differs between AVX2 and AVX-512 machines, made the two
    differ in the last bit)."""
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
        phi, q = _ou_step(rate, scale2, spacing[t])
        phi2 = phi * phi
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


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_sum_innovation(cov: FloatArray, r: float, ph: FloatArray, nj: int) -> float:
    """Sum of J OU terms (h = 1): P h, the row sums of P, into ``ph`` [J]; returns the
    innovation variance S = h' P h + r."""
    s = r
    for a in range(nj):
        acc = 0.0
        for b in range(nj):
            acc += cov[a, b]
        ph[a] = acc
        s += acc
    return s


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_sum_work(nj: int) -> tuple[FloatArray, ...]:
    """Work space of the filter of J OU terms: cov, tmp [J, J] and ph, gain, phi, q [J]."""
    return (
        np.empty((nj, nj)),
        np.empty((nj, nj)),
        np.empty(nj),
        np.empty(nj),
        np.empty(nj),
        np.empty(nj),
    )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_sum_update(
    cov: FloatArray, ph: FloatArray, gain: FloatArray, r: float, tmp: FloatArray, nj: int
) -> None:
    """Sum of J OU terms: the covariance after an observation with gain K (``gain``
    [J]), P h = ``ph`` and noise variance ``r``, in the Joseph form
    (I - K h^T) P (I - K h^T)^T + K R K^T (symmetric, PSD); ``tmp`` [J, J] work space."""
    for a in range(nj):
        for b in range(nj):
            tmp[a, b] = cov[a, b] - gain[a] * ph[b]
    for a in range(nj):
        acc = 0.0
        for c in range(nj):
            acc += tmp[a, c]
        for b in range(nj):
            cov[a, b] = tmp[a, b] - acc * gain[b] + gain[a] * r * gain[b]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ou_sum_predict(cov: FloatArray, phi: FloatArray, q: FloatArray, nj: int) -> None:
    """Sum of J OU terms: the covariance one gap on, Phi P Phi + diag(q) (diagonal Phi =
    ``phi`` [J], process noise ``q`` [J])."""
    for a in range(nj):
        for b in range(nj):
            cov[a, b] *= phi[a] * phi[b]
        cov[a, a] += q[a]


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
    cov, tmp, ph, gain, phi, q = _ou_sum_work(nj)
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
                    s = _ou_sum_innovation(cov, r, ph, nj)
                    pred = 0.0
                    for a in range(nj):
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
                    _ou_sum_update(cov, ph, gain, r, tmp, nj)
                if k == n - 1:
                    break
                if steps[k] != last_step:
                    last_step = steps[k]
                    d = spacing[t] * last_step
                    for a in range(nj):
                        phi[a], q[a] = _ou_step(rates[a, i], scale2[a, i], d)
                for a in range(nj):
                    mean[a] *= phi[a]
                _ou_sum_predict(cov, phi, q, nj)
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
# Expected Fisher information about the spacing (Cramer-Rao bound)
# --------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fisher_observe(
    cov: FloatArray,
    dcov: FloatArray,
    cz: FloatArray,
    h: FloatArray,
    r: float,
    ph: FloatArray,
    dph: FloatArray,
    gain: FloatArray,
    dgain: FloatArray,
) -> tuple[float, float]:
    """Observation step of :func:`fisher_spacing` and of its general twin
    (:func:`.statespace.fisher_spacing`) at one frame: S = h' P h + r, dS = h' dP h,
    the frame's term 1/2 (dS / S)^2 + h' C_gg h / S of I, P h, dP h, the gain K and dK
    into ``ph``, ``dph``, ``gain``, ``dgain`` [S], and dP after the update; returns
    (S, the term).  The OU path passes h = 1, which
    gives its sums of rows bit for bit (products by 1.0 are exact).  P itself is the
    caller's to update (the OU path's P - P h (P h)' / S, the general Joseph form)."""
    dim = h.shape[0]
    s = r
    ds = 0.0
    for a in range(dim):
        acc = 0.0
        dacc = 0.0
        for b in range(dim):
            acc += cov[a, b] * h[b]
            dacc += dcov[a, b] * h[b]
        ph[a] = acc
        dph[a] = dacc
        s += h[a] * acc
        ds += h[a] * dacc
    egg = 0.0  # E[(h' g)^2] = h' C_gg h
    for a in range(dim):
        for b in range(dim):
            egg += h[a] * cz[dim + a, dim + b] * h[b]
    term = 0.5 * (ds / s) ** 2 + egg / s
    # the gain K = Ph / S and dK = (dPh - K dS) / S; dP -= dK (Ph)' + K (dPh)'
    for a in range(dim):
        gain[a] = ph[a] / s
        dgain[a] = (dph[a] - gain[a] * ds) / s
    for a in range(dim):
        for b in range(dim):
            dcov[a, b] -= dgain[a] * ph[b] + gain[a] * dph[b]
    return s, term


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _mat_mul(left: FloatArray, right: FloatArray, out: FloatArray) -> None:
    """out <- left right for square matrices [D, D], each entry summed over c in order:
    the left product of A C_z A' in :func:`_propagate_joint` and of Phi P Phi' (the
    Phi P of the sensitivities too) in the general path (:mod:`.statespace`)."""
    dim = out.shape[0]
    for a in range(dim):
        for b in range(dim):
            acc = 0.0
            for c in range(dim):
                acc += left[a, c] * right[c, b]
            out[a, b] = acc


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _propagate_joint(
    amat: FloatArray, bvec: FloatArray, s: float, obs: bool, cz: FloatArray, tmp: FloatArray
) -> None:
    """Covariance of z = (m^-, g) over one frame in :func:`fisher_spacing` (and its general
    twin): C_z <- A C_z A' + b b' S where the frame is observed (else A C_z A'), in place;
    ``tmp`` [2S, 2S] is scratch."""
    dim = cz.shape[0]
    _mat_mul(amat, cz, tmp)
    for a in range(dim):
        for b in range(dim):
            acc = 0.0
            for c in range(dim):
                acc += tmp[a, c] * amat[b, c]
            cz[a, b] = acc + (bvec[a] * bvec[b] * s if obs else 0.0)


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
        phi[a], q[a] = _ou_step(rates[a], scales[a] * scales[a], spacing)
        dphi[a] = -rates[a] * phi[a]
        dq[a] = 2.0 * scales[a] * scales[a] * rates[a] * phi[a] * phi[a]
    amat = np.zeros((dim, dim))
    bvec = np.zeros(dim)
    ones = np.ones(nj)  # h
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
            s, term = _fisher_observe(cov, dcov, cz, ones, r, ph, dph, gain, dgain)
            info += term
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
        _propagate_joint(amat, bvec, s, obs, cz, tmp)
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

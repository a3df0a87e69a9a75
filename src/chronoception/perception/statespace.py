"""The general path: Kalman recursions for any kernel given as a state-space model.

Every kernel of :mod:`.kernels` describes itself as a linear-Gaussian
state-space model (:class:`.terms.StateSpaceForm`: transition ``Phi``, process
noise ``Q``, observation ``h``, stationary covariance ``P_inf``, white-noise
variance ``r`` and their derivatives).  The compiled recursions here consume
that description, with the matrices precomputed once per unique gap (regular
sampling: one per candidate spacing), and so serve every kernel:

* :func:`loglik_regular` -- the exact log-likelihood of evenly spaced frames at
  each candidate spacing (paper eq. (2), label eq:equationBI, by the
  prediction-error decomposition; Schweppe 1965; Harvey 1989, sec. 3.4), NaN =
  missing; :func:`loglik_regular_shared`, the same for a shared kernel and complete
  frames with one covariance recursion for all sensors;
* :func:`reml_value_grad` -- the restricted likelihood with an unknown constant
  mean and its gradient by the log-parameters (paper eq. (3), label
  eq:Gderivates) by forward sensitivities (Harville 1977 for REML);
* :func:`fisher_spacing` -- the expected Fisher information about the frame
  spacing (Cavanaugh & Shumway 1996);
* :func:`simulate` -- exact draws, ``x' = Phi x + chol(Q) z``.

The hand-written OU recursions of :mod:`.kalman` are the fast paths of the same
formulas for sums of OU terms (diagonal Phi, h = 1); the tests check each
against its general twin here, and both against dense Cholesky.  The Kalman
update uses the Joseph form ``(I - K h') P (I - K h')' + K r K'`` (symmetric and
positive semi-definite in floating point).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray, IntArray
from .kalman import LOG_2PI, _fisher_observe, _mat_mul, _propagate_joint
from .kalman_reml import add_reml_sum_derivatives, add_reml_sums, reml_from_sums

__all__ = [
    "fisher_spacing",
    "fisher_spacing_batch",
    "loglik_regular",
    "loglik_regular_shared",
    "reml_rows",
    "reml_value_grad",
    "simulate",
]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _predict_cov_from(fp: FloatArray, phi: FloatArray, cov: FloatArray, q: FloatArray) -> None:
    """cov <- (Phi cov) Phi' + Q (symmetrised), in place, from ``fp`` = Phi cov [S, S]
    (:func:`_reml_predict` and :func:`fisher_spacing` have it: their sensitivities need it)."""
    s = cov.shape[0]
    for a in range(s):
        for b in range(a, s):
            acc = 0.0
            for c in range(s):
                acc += fp[a, c] * phi[b, c]
            val = acc + 0.5 * (q[a, b] + q[b, a])
            cov[a, b] = val
            cov[b, a] = val


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _predict_cov(phi: FloatArray, cov: FloatArray, q: FloatArray, tmp: FloatArray) -> None:
    """cov <- Phi cov Phi' + Q (symmetrised), in place; ``tmp`` [S, S] is scratch."""
    _mat_mul(phi, cov, tmp)
    _predict_cov_from(tmp, phi, cov, q)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _joseph_update(
    cov: FloatArray, gain: FloatArray, ph: FloatArray, r: float, h: FloatArray, tmp: FloatArray
) -> None:
    """cov <- (I - K h') cov (I - K h')' + K r K', in place (Joseph form)."""
    s = cov.shape[0]
    # tmp = (I - K h') cov = cov - K (h' cov) = cov - K ph'  (cov symmetric)
    for a in range(s):
        for b in range(s):
            tmp[a, b] = cov[a, b] - gain[a] * ph[b]
    for a in range(s):
        # (tmp (I - K h')')_{ab} = tmp_ab - (tmp h)_a K_b
        th = 0.0
        for c in range(s):
            th += tmp[a, c] * h[c]
        for b in range(s):
            cov[a, b] = tmp[a, b] - th * gain[b] + gain[a] * r * gain[b]
    for a in range(s):
        for b in range(a + 1, s):
            val = 0.5 * (cov[a, b] + cov[b, a])
            cov[a, b] = val
            cov[b, a] = val


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _innovation_variance(cov: FloatArray, h: FloatArray, r: float, ph: FloatArray) -> float:
    """P h into ``ph`` [S]; returns the innovation variance S = h' P h + r."""
    s = r
    for a in range(h.shape[0]):
        acc = 0.0
        for b in range(h.shape[0]):
            acc += cov[a, b] * h[b]
        ph[a] = acc
        s += h[a] * acc
    return s


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _predict_mean(f: FloatArray, mean: FloatArray, scratch: FloatArray) -> None:
    """mean <- Phi mean (Phi = ``f`` [S, S]), in place; ``scratch`` [S]."""
    for a in range(mean.shape[0]):
        acc = 0.0
        for b in range(mean.shape[0]):
            acc += f[a, b] * mean[b]
        scratch[a] = acc
    for a in range(mean.shape[0]):
        mean[a] = scratch[a]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def loglik_regular(
    yT: FloatArray,
    h: FloatArray,
    p_inf: FloatArray,
    phi: FloatArray,
    q: FloatArray,
    r: FloatArray,
    out: FloatArray,
) -> None:
    """Log-likelihood of evenly spaced frames at T candidate spacings, NaN = missing.

    yT [M, N] (sensor-major); h [S]; p_inf [B, S, S]; phi, q [B, T, S, S] (the
    transition over one spacing of candidate t); r [B]; B = 1 (shared kernel) or
    M (per sensor) -> out [T, M].  ``log p = -1/2 sum_k [log 2 pi S_k + v_k^2 / S_k]``
    over the observed frames (paper eq. (2)).
    """
    m_sensors, n = yT.shape
    s_dim = h.shape[0]
    mean = np.empty(s_dim)
    cov = np.empty((s_dim, s_dim))
    ph = np.empty(s_dim)
    gain = np.empty(s_dim)
    tmp = np.empty((s_dim, s_dim))
    shared = phi.shape[0] == 1
    for t in range(phi.shape[1]):
        for i in range(m_sensors):
            ib = 0 if shared else i
            for a in range(s_dim):
                mean[a] = 0.0
                for b in range(s_dim):
                    cov[a, b] = p_inf[ib, a, b]
            quad = 0.0
            logdet = 0.0
            nobs = 0
            for k in range(n):
                yk = yT[i, k]
                if yk == yk:  # observed (NaN != NaN)
                    s = _innovation_variance(cov, h, r[ib], ph)
                    pred = 0.0
                    for a in range(s_dim):
                        pred += h[a] * mean[a]
                    v = yk - pred
                    quad += v * v / s
                    logdet += math.log(s)
                    nobs += 1
                    for a in range(s_dim):
                        gain[a] = ph[a] / s
                        mean[a] += gain[a] * v
                    _joseph_update(cov, gain, ph, r[ib], h, tmp)
                if k == n - 1:
                    break
                _predict_mean(phi[ib, t], mean, ph)
                _predict_cov(phi[ib, t], cov, q[ib, t], tmp)
            out[t, i] = -0.5 * (quad + logdet + nobs * LOG_2PI)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def loglik_regular_shared(
    y: FloatArray,
    h: FloatArray,
    p_inf: FloatArray,
    phi: FloatArray,
    q: FloatArray,
    r: float,
    out: FloatArray,
) -> None:
    """:func:`loglik_regular` for one kernel shared by all sensors and no missing frame.

    The covariance recursion (S_k, K_k) does not depend on the data, so it runs once
    per candidate spacing for all M sensors; each sensor then costs only the mean
    recursion m <- Phi (m + K v).  y [N, M] (frame-major); p_inf [S, S]; phi, q
    [T, S, S] -> out [T, M].
    """
    n, m_sensors = y.shape
    s_dim = h.shape[0]
    cov = np.empty((s_dim, s_dim))
    ph = np.empty(s_dim)
    tmp = np.empty((s_dim, s_dim))
    gains = np.empty((n, s_dim))
    inv_s = np.empty(n)
    mean = np.empty(s_dim)
    nxt = np.empty(s_dim)
    for t in range(phi.shape[0]):
        f = phi[t]
        for a in range(s_dim):
            for b in range(s_dim):
                cov[a, b] = p_inf[a, b]
        logdet = 0.0
        for k in range(n):
            s = _innovation_variance(cov, h, r, ph)
            logdet += math.log(s)
            inv_s[k] = 1.0 / s
            for a in range(s_dim):
                gains[k, a] = ph[a] / s
            _joseph_update(cov, gains[k], ph, r, h, tmp)
            if k < n - 1:
                _predict_cov(f, cov, q[t], tmp)
        const = logdet + n * LOG_2PI
        for i in range(m_sensors):
            for a in range(s_dim):
                mean[a] = 0.0
            quad = 0.0
            for k in range(n):
                pred = 0.0
                for a in range(s_dim):
                    pred += h[a] * mean[a]
                v = y[k, i] - pred
                quad += v * v * inv_s[k]
                for a in range(s_dim):
                    mean[a] += gains[k, a] * v
                _predict_mean(f, mean, nxt)
            out[t, i] = -0.5 * (quad + const)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _reml_observe(
    yk: float,
    h: FloatArray,
    r: float,
    dr: FloatArray,
    cov: FloatArray,
    dcov: FloatArray,
    my: FloatArray,
    m1: FloatArray,
    dmy: FloatArray,
    dm1: FloatArray,
    acc4: FloatArray,
    dacc: FloatArray,
    work: FloatArray,
    dwork: FloatArray,
    tmp: FloatArray,
) -> None:
    """Update step of :func:`reml_value_grad` at an observed frame.

    Innovations v = y - h'm of the data and of the regressor 1, S = h'Ph + r, and
    their sensitivities dv = -h' dm, dS = h' dP h + dr; accumulates sum log S, A, B,
    C into ``acc4`` [4] and their derivatives into ``dacc`` [4, P]; then the means
    m += K v with dm += dK v + K dv, dK = (dP h - K dS) / S, and the covariance
    (Joseph form) with dP -= dK (Ph)' + K (dP h)'.  ``work`` [2, S], ``dwork``
    [2, P, S] and ``tmp`` [S, S] are scratch.
    """
    s_dim = h.shape[0]
    npar = dr.shape[0]
    ph = work[0]
    gain = work[1]
    dph = dwork[0]
    dgain = dwork[1]
    s = _innovation_variance(cov, h, r, ph)
    py = 0.0
    p1 = 0.0
    for a in range(s_dim):
        py += h[a] * my[a]
        p1 += h[a] * m1[a]
    vy_k = yk - py
    v1_k = 1.0 - p1
    inv_s = 1.0 / s
    add_reml_sums(acc4, math.log(s), vy_k, v1_k, inv_s)
    for a in range(s_dim):
        gain[a] = ph[a] * inv_s
    for p in range(npar):
        ds = dr[p]
        dvy = 0.0
        dv1 = 0.0
        for a in range(s_dim):
            acc = 0.0
            for b in range(s_dim):
                acc += dcov[p, a, b] * h[b]
            dph[p, a] = acc
            ds += h[a] * acc
            dvy -= h[a] * dmy[p, a]
            dv1 -= h[a] * dm1[p, a]
        add_reml_sum_derivatives(dacc, p, ds * inv_s, vy_k, v1_k, dvy, dv1, inv_s)
        for a in range(s_dim):
            dgain[p, a] = (dph[p, a] - gain[a] * ds) * inv_s
            dmy[p, a] += dgain[p, a] * vy_k + gain[a] * dvy
            dm1[p, a] += dgain[p, a] * v1_k + gain[a] * dv1
    for a in range(s_dim):
        my[a] += gain[a] * vy_k
        m1[a] += gain[a] * v1_k
    for p in range(npar):
        for a in range(s_dim):
            for b in range(s_dim):
                dcov[p, a, b] -= dgain[p, a] * ph[b] + gain[a] * dph[p, b]
    _joseph_update(cov, gain, ph, r, h, tmp)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _reml_predict(
    f: FloatArray,
    df_all: FloatArray,
    q: FloatArray,
    dq: FloatArray,
    cov: FloatArray,
    dcov: FloatArray,
    my: FloatArray,
    m1: FloatArray,
    dmy: FloatArray,
    dm1: FloatArray,
    work: FloatArray,
    tmp: FloatArray,
) -> None:
    """Prediction step of :func:`reml_value_grad` over one gap (Phi = f, dPhi = df_all [P]).

    Sensitivities first (they need the pre-prediction m and P):
    dm' = Phi dm + dPhi m, dP' = Phi dP Phi' + dPhi P Phi' + Phi P dPhi' + dQ;
    then m' = Phi m, P' = Phi P Phi' + Q.  ``work`` [2, S], ``tmp`` [3, S, S] scratch.
    """
    s_dim = f.shape[0]
    npar = dmy.shape[0]
    vec_y = work[0]
    vec_1 = work[1]
    fp = tmp[0]
    t1 = tmp[1]
    t2 = tmp[2]
    _mat_mul(f, cov, fp)  # Phi P
    for p in range(npar):
        df = df_all[p]
        for a in range(s_dim):
            acc_y = 0.0
            acc_1 = 0.0
            for b in range(s_dim):
                acc_y += f[a, b] * dmy[p, b] + df[a, b] * my[b]
                acc_1 += f[a, b] * dm1[p, b] + df[a, b] * m1[b]
            vec_y[a] = acc_y
            vec_1[a] = acc_1
        for a in range(s_dim):
            dmy[p, a] = vec_y[a]
            dm1[p, a] = vec_1[a]
        for a in range(s_dim):
            for b in range(s_dim):
                acc = 0.0
                for c in range(s_dim):
                    acc += f[a, c] * dcov[p, c, b] + df[a, c] * cov[c, b]
                t1[a, b] = acc  # Phi dP + dPhi P
        for a in range(s_dim):
            for b in range(s_dim):
                acc = dq[p, a, b]
                for c in range(s_dim):
                    acc += t1[a, c] * f[b, c] + fp[a, c] * df[b, c]
                t2[a, b] = acc
        for a in range(s_dim):
            for b in range(s_dim):
                dcov[p, a, b] = t2[a, b]
    _predict_mean(f, my, vec_y)
    _predict_mean(f, m1, vec_1)
    _predict_cov_from(fp, f, cov, q)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reml_value_grad(
    y: FloatArray,
    gap_idx: IntArray,
    h: FloatArray,
    p_inf: FloatArray,
    dp_inf: FloatArray,
    phi: FloatArray,
    q: FloatArray,
    dphi: FloatArray,
    dq: FloatArray,
    r: float,
    dr: FloatArray,
    grad: FloatArray,
) -> tuple[float, float, float, int]:
    """Restricted log-likelihood of one series with an unknown constant mean, and its gradient.

    Model y = mu 1 + f + eps with f the state-space model (h, P_inf, Phi, Q) and eps
    white (variance r); the gap before frame k+1 is unique gap ``gap_idx[k]`` of
    phi/q [G, S, S] (derivatives dphi/dq [G, P, S, S], dp_inf [P, S, S], dr [P] by the
    P log-parameters); NaN = missing.  Two filters share one gain sequence: on y
    and on the regressor 1.  With A = y'K^-1 y, B = 1'K^-1 y, C = 1'K^-1 1

        l_R = -1/2 [ sum log S_k + A - B^2/C + log C + (n - 1) log 2 pi ]

    (Harville 1977), mu_hat = B / C is the GLS mean, and ``grad`` [P] receives
    d l_R / d theta by forward sensitivities (the derivatives of the filter's means
    and covariance propagated along the same recursion).
    Returns (l_R, mu_hat, C, n_observed).
    """
    n = y.shape[0]
    s_dim = h.shape[0]
    npar = dr.shape[0]
    my = np.zeros(s_dim)
    m1 = np.zeros(s_dim)
    cov = p_inf.copy()
    dmy = np.zeros((npar, s_dim))
    dm1 = np.zeros((npar, s_dim))
    dcov = dp_inf.copy()
    acc4 = np.zeros(4)  # sum log S, A, B, C
    dacc = np.zeros((4, npar))
    work = np.empty((2, s_dim))
    dwork = np.empty((2, npar, s_dim))
    tmp = np.empty((3, s_dim, s_dim))
    nobs = 0
    for k in range(n):
        yk = y[k]
        if yk == yk:
            _reml_observe(
                yk, h, r, dr, cov, dcov, my, m1, dmy, dm1, acc4, dacc, work, dwork, tmp[0]
            )
            nobs += 1
        if k == n - 1:
            break
        g = gap_idx[k]
        _reml_predict(phi[g], dphi[g], q[g], dq[g], cov, dcov, my, m1, dmy, dm1, work, tmp)
    return reml_from_sums(acc4, dacc, nobs, grad)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def reml_rows(
    yT: FloatArray,
    gap_idx: IntArray,
    h: FloatArray,
    p_inf: FloatArray,
    dp_inf: FloatArray,
    phi: FloatArray,
    q: FloatArray,
    dphi: FloatArray,
    dq: FloatArray,
    r: float,
    dr: FloatArray,
    values: FloatArray,
    grads: FloatArray,
    means: FloatArray,
) -> None:
    """:func:`reml_value_grad` for the M rows of yT [M, N] under one kernel -> values [M],
    grads [M, P], means [M] (GLS)."""
    g = np.empty(dr.shape[0])
    for i in range(yT.shape[0]):
        val, mu, _, _ = reml_value_grad(
            yT[i], gap_idx, h, p_inf, dp_inf, phi, q, dphi, dq, r, dr, g
        )
        values[i] = val
        means[i] = mu
        for p in range(g.shape[0]):
            grads[i, p] = g[p]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def fisher_spacing(
    observed: NDArray[np.bool_],
    h: FloatArray,
    p_inf: FloatArray,
    phi: FloatArray,
    q: FloatArray,
    dphi: FloatArray,
    dq: FloatArray,
    r: float,
) -> float:
    """Expected Fisher information I(Delta) of one series about the frame spacing.

    Frames at k Delta, ``observed`` [N]; phi, q [S, S] over one spacing and dphi, dq
    their derivatives by Delta.  After Cavanaugh & Shumway (1996): with innovations
    v_k ~ N(0, S_k),

        I = sum_k [ 1/2 (dS_k / S_k)^2 + E[(dv_k)^2] / S_k ],

    where dv_k = -h' g_k and g_k = d m_k^- / d Delta is a linear function of past
    data whose covariance is propagated jointly with the predicted mean:
    z = (m^-, g), z' = A z + b v, A = [[Phi, 0], [dPhi, Phi (I - K h')]],
    b = [Phi K ; dPhi K + Phi dK].  O(N S^3).
    """
    n = observed.shape[0]
    s_dim = h.shape[0]
    dim = 2 * s_dim
    cov = p_inf.copy()
    dcov = np.zeros((s_dim, s_dim))  # P_inf does not depend on Delta
    cz = np.zeros((dim, dim))
    amat = np.zeros((dim, dim))
    bvec = np.zeros(dim)
    ph = np.empty(s_dim)
    dph = np.empty(s_dim)
    gain = np.empty(s_dim)
    dgain = np.empty(s_dim)
    tmp = np.empty((dim, dim))
    tmp_s = np.empty((s_dim, s_dim))
    tmp_a = np.empty((s_dim, s_dim))
    tmp_b = np.empty((s_dim, s_dim))
    info = 0.0
    for k in range(n):
        obs = observed[k]
        s = 1.0
        if obs:
            s, term = _fisher_observe(cov, dcov, cz, h, r, ph, dph, gain, dgain)
            info += term
            _joseph_update(cov, gain, ph, r, h, tmp_s)
        else:
            for a in range(s_dim):
                gain[a] = 0.0
                dgain[a] = 0.0
        if k == n - 1:
            break
        for a in range(s_dim):
            acc = 0.0
            dacc = 0.0
            for c in range(s_dim):
                acc += phi[a, c] * gain[c]
                dacc += dphi[a, c] * gain[c] + phi[a, c] * dgain[c]
            bvec[a] = acc  # Phi K
            bvec[s_dim + a] = dacc  # dPhi K + Phi dK
        for a in range(s_dim):
            for b in range(s_dim):
                amat[a, b] = phi[a, b]
                amat[a, s_dim + b] = 0.0
                amat[s_dim + a, b] = dphi[a, b]
                amat[s_dim + a, s_dim + b] = phi[a, b] - bvec[a] * h[b]  # Phi (I - K h')
        _propagate_joint(amat, bvec, s, obs, cz, tmp)
        # predict dP/dDelta = (Phi dP + dPhi P) Phi' + (Phi P) dPhi' + dQ, then P
        for a in range(s_dim):
            for b in range(s_dim):
                acc = 0.0
                pacc = 0.0
                for c in range(s_dim):
                    acc += phi[a, c] * dcov[c, b] + dphi[a, c] * cov[c, b]
                    pacc += phi[a, c] * cov[c, b]
                tmp_a[a, b] = acc
                tmp_b[a, b] = pacc
        for a in range(s_dim):
            for b in range(s_dim):
                acc = dq[a, b]
                for c in range(s_dim):
                    acc += tmp_a[a, c] * phi[b, c] + tmp_b[a, c] * dphi[b, c]
                dcov[a, b] = acc
        _predict_cov_from(tmp_b, phi, cov, q)
    return info


@numba.njit(cache=True, nogil=True, error_model="numpy")
def fisher_spacing_batch(
    observedT: NDArray[np.bool_],
    h: FloatArray,
    p_inf: FloatArray,
    phi: FloatArray,
    q: FloatArray,
    dphi: FloatArray,
    dq: FloatArray,
    r: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`fisher_spacing` for M sensors: observedT [M, N]; p_inf [B, S, S]; phi, q,
    dphi, dq [B, S, S]; r [B]; B = 1 (shared) or M -> out [M]."""
    shared = phi.shape[0] == 1
    for i in range(observedT.shape[0]):
        ib = 0 if shared else i
        out[i] = fisher_spacing(observedT[i], h, p_inf[ib], phi[ib], q[ib], dphi[ib], dq[ib], r[ib])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def simulate(
    state: FloatArray,
    gap_idx: IntArray,
    h: FloatArray,
    phi: FloatArray,
    chol_q: FloatArray,
    shocks: FloatArray,
    out: FloatArray,
) -> None:
    """Advance the states ``state`` [S, M] through K gaps; exact: x <- Phi x + chol(Q) z.

    gap_idx [K] indexes the unique gaps of phi / chol_q [B, G, S, S] (B = 1 shared or
    M), -1 for a zero gap (no move); shocks [K, S, M] standard normal; row k of
    ``out`` [<= K, M] gets h' x after gap k.
    """
    s_dim, m = state.shape
    n_out = out.shape[0]
    shared = phi.shape[0] == 1
    x = np.empty(s_dim)
    for k in range(gap_idx.shape[0]):
        g = gap_idx[k]
        for i in range(m):
            ib = 0 if shared else i
            if g >= 0:
                for a in range(s_dim):
                    acc = 0.0
                    for b in range(s_dim):
                        acc += (
                            phi[ib, g, a, b] * state[b, i] + chol_q[ib, g, a, b] * shocks[k, b, i]
                        )
                    x[a] = acc
                for a in range(s_dim):
                    state[a, i] = x[a]
            if k < n_out:
                acc = 0.0
                for a in range(s_dim):
                    acc += h[a] * state[a, i]
                out[k, i] = acc

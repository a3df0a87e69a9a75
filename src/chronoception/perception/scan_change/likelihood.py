"""The likelihoods of the scan-change model (package docstring, points 1-2 and 5): a
gap's rigid motion given its length and the commands (a trivariate Student t about the
commanded arc), with its analytic gradient for the calibration's fits, and the world's
change while the robot stands (binomial)."""

from __future__ import annotations

import math

import numba
import numpy as np
import scipy.fft as sp_fft
from numpy.typing import NDArray
from scipy.special import digamma, gammaln

from ...arrays import FloatArray
from .model import ChangeModel, MotionNoise, ScanFeatures

__all__ = [
    "GapLikelihood",
    "change_log_likelihood",
    "gap_log_likelihood",
    "latent_gap_moments",
    "motion_log_likelihood",
]


#: the gap at which the gains are ``gain_v`` and ``gain_w`` (s)
GAIN_REFERENCE_S = 0.1
#: the offsets along the motion fade in over this much motion (m, rad), so that a gap
#: without motion has none
OFFSET_SCALE = 0.005
#: the commanded arcs at every candidate computed once per :class:`GapLikelihood` (False:
#: at every call, as before; the same values; ``bench`` times both)
ARCS_ONCE = True
#: the latent-gap moments from one forward FFT (False: three ``fftconvolve`` of the
#: products, as before; floating-point noise apart the same; ``bench`` times both)
ONE_FORWARD_FFT = True

#: a window's gaps as the compiled likelihoods read them (:func:`_gap_arrays`):
#: (motion [G, 3], information [G, 3, 3], v [G], omega [G], standing [G])
GapArrays = tuple[FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]


def _gap_arrays(features: ScanFeatures) -> GapArrays:
    """The arrays of ``features`` that the compiled likelihoods read (:data:`GapArrays`)."""
    return (
        np.ascontiguousarray(features.motion),
        np.ascontiguousarray(features.information),
        features.v,
        features.omega,
        features.standing,
    )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _det3(h: FloatArray) -> float:
    """det H of a 3 x 3 H, by its first row's cofactors."""
    det: float = (
        h[0, 0] * (h[1, 1] * h[2, 2] - h[1, 2] * h[2, 1])
        - h[0, 1] * (h[1, 0] * h[2, 2] - h[1, 2] * h[2, 0])
        + h[0, 2] * (h[1, 0] * h[2, 1] - h[1, 1] * h[2, 0])
    )
    return det


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _inverse_information(h: FloatArray, matcher_scale: float) -> tuple[float, ...]:
    """The six entries (00, 01, 02, 11, 12, 22) of matcher_scale * H^-1 by the adjugate.

    A singular H (nothing to match) is a very uncertain match: 1e6 * identity."""
    det = _det3(h)
    if not det > 1e-300:
        return 1e6, 0.0, 0.0, 1e6, 0.0, 1e6
    c = matcher_scale / det
    return (
        c * (h[1, 1] * h[2, 2] - h[1, 2] * h[2, 1]),
        c * (h[0, 2] * h[2, 1] - h[0, 1] * h[2, 2]),
        c * (h[0, 1] * h[1, 2] - h[0, 2] * h[1, 1]),
        c * (h[0, 0] * h[2, 2] - h[0, 2] * h[2, 0]),
        c * (h[0, 2] * h[1, 0] - h[0, 0] * h[1, 2]),
        c * (h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]),
    )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _gap_mean(
    v: float, w: float, g: float, gain_v: float, gain_w: float, prm: FloatArray
) -> tuple[float, float, float]:
    """The mean of a gap's measured motion: the commanded arc at gap g with the gains
    ``gain_v``, ``gain_w`` there (prm[0] (g / GAIN_REFERENCE_S)^prm[10], ...) and the
    matcher's offsets; ``prm``: :meth:`MotionNoise.arrays`."""
    vk = gain_v * v
    wk = gain_w * w
    theta = wk * g
    half = 0.5 * theta
    chord = vk * g * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
    # the matcher's offsets along the motion, faded in over OFFSET_SCALE of motion
    chord += prm[12] * chord / (abs(chord) + OFFSET_SCALE)
    theta += prm[13] * theta / (abs(theta) + OFFSET_SCALE)
    return chord * math.cos(half), chord * math.sin(half), theta


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _gap_cholesky(
    sig: tuple[float, ...], still: bool, h: float, prm: FloatArray
) -> tuple[bool, float, float, float, float, float, float]:
    """Cholesky factor (l00, l10, l20, l11, l21, l22) of the covariance of a gap's motion,
    matcher_scale H^-1 + h^2 diag(B) + h^3 diag(C) (no command terms where ``still``;
    ``sig``: matcher_scale H^-1, :func:`_inverse_information`); False where rounding
    leaves it indefinite (a nearly degenerate match)."""
    s00, s01, s02, s11, s12, s22 = sig
    g2 = 0.0 if still else h * h
    g3 = g2 * h
    a00 = s00 + g2 * prm[3] + g3 * prm[6]
    a11 = s11 + g2 * prm[4] + g3 * prm[7]
    a22 = s22 + g2 * prm[5] + g3 * prm[8]
    if not a00 > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    l00 = math.sqrt(a00)
    l10 = s01 / l00
    l20 = s02 / l00
    d1 = a11 - l10 * l10
    if not d1 > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    l11 = math.sqrt(d1)
    l21 = (s12 - l20 * l10) / l11
    d2 = a22 - l20 * l20 - l21 * l21
    if not d2 > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return True, l00, l10, l20, l11, l21, math.sqrt(d2)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _t_logpdf(
    e0: float,
    e1: float,
    e2: float,
    l00: float,
    l10: float,
    l20: float,
    l11: float,
    l21: float,
    l22: float,
    log_det: float,
    nu: float,
) -> float:
    """log t_nu density of the residual e under the covariance L L' (no constant);
    ``log_det`` = log(l00 l11 l22)."""
    z0 = e0 / l00
    z1 = (e1 - l10 * z0) / l11
    z2 = (e2 - l20 * z0 - l21 * z1) / l22
    q = z0 * z0 + z1 * z1 + z2 * z2
    out: float = -log_det - 0.5 * (nu + 3.0) * math.log1p(q / nu)
    return out


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _gap_logpdf(
    e0: float,
    e1: float,
    e2: float,
    sig: tuple[float, ...],
    still: bool,
    h: float,
    prm: FloatArray,
) -> float:
    """log t_nu density (no constant) of a gap's residual e = measured - mean motion under
    the covariance of :func:`_gap_cholesky` (command terms of gap ``h``); a covariance
    that rounding leaves indefinite makes the gap say nothing (0).
    ``prm``: :meth:`MotionNoise.arrays`."""
    ok, l00, l10, l20, l11, l21, l22 = _gap_cholesky(sig, still, h, prm)
    if not ok:
        return 0.0
    log_det = math.log(l00 * l11 * l22)
    return _t_logpdf(e0, e1, e2, l00, l10, l20, l11, l21, l22, log_det, prm[9])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_loglik(
    measured: GapArrays,
    gaps: FloatArray,
    prm: FloatArray,
    own: bool,
    var_gap: float,
    out: FloatArray,
) -> None:
    """Student-t log density of each gap's measured motion at each candidate gap -> out [G, D]
    (``own``: gap k at its own candidate ``gaps[k]`` only -> out [G, 1]).

    Sigma = matcher_scale H^-1 + Delta^2 diag(B) + Delta^3 diag(C) (package doc, 1), the
    command terms left out in a standing gap (the robot does not move at all: its motion
    then says nothing about Delta); the constant log Gamma((nu + 3)/2) - log Gamma(nu/2)
    - 3/2 log(nu pi) is left out.  ``prm``: :meth:`MotionNoise.arrays`.  Where Sigma does
    not depend on the candidate (a standing gap, or ``var_gap > 0``) its factor is
    computed once per gap (the same operations: the same values).
    """
    motion, info, v, w, standing = measured
    if own:
        for k in range(motion.shape[0]):
            sig = _inverse_information(info[k], prm[2])
            g = gaps[k]
            ratio = g / GAIN_REFERENCE_S
            f0, f1, f2 = _gap_mean(
                v[k], w[k], g, prm[0] * ratio ** prm[10], prm[1] * ratio ** prm[11], prm
            )
            e0, e1, e2 = motion[k, 0] - f0, motion[k, 1] - f1, motion[k, 2] - f2
            h = g if var_gap <= 0.0 else var_gap
            out[k, 0] = _gap_logpdf(e0, e1, e2, sig, standing[k], h, prm)
        return
    means = np.empty((motion.shape[0], gaps.shape[0], 3))
    _arc_means(v, w, gaps, prm, means)
    _motion_loglik_at(measured, gaps, means, prm, var_gap, out)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _arc_means(
    v: FloatArray, w: FloatArray, gaps: FloatArray, prm: FloatArray, out: FloatArray
) -> None:
    """The mean motion (:func:`_gap_mean`) of every gap k at every candidate gap d -> out
    [G, D, 3]: what :func:`_motion_loglik_at` needs of the commands and the candidates,
    the same whatever ``var_gap`` (the estimate's passes share it)."""
    n_d = gaps.shape[0]
    gain_v = np.empty(n_d)
    gain_w = np.empty(n_d)
    for d in range(n_d):
        ratio = gaps[d] / GAIN_REFERENCE_S
        gain_v[d] = prm[0] * ratio ** prm[10]
        gain_w[d] = prm[1] * ratio ** prm[11]
    for k in range(v.shape[0]):
        for d in range(n_d):
            out[k, d, 0], out[k, d, 1], out[k, d, 2] = _gap_mean(
                v[k], w[k], gaps[d], gain_v[d], gain_w[d], prm
            )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_loglik_at(
    measured: GapArrays,
    gaps: FloatArray,
    means: FloatArray,
    prm: FloatArray,
    var_gap: float,
    out: FloatArray,
) -> None:
    """:func:`_motion_loglik` (not ``own``) given the mean motions ``means`` [G, D, 3]
    (:func:`_arc_means`) -> out [G, D]."""
    motion, info, _, _, standing = measured
    n_d = gaps.shape[0]
    for k in range(motion.shape[0]):
        sig = _inverse_information(info[k], prm[2])
        m0, m1, m2 = motion[k, 0], motion[k, 1], motion[k, 2]
        mk = means[k]
        if standing[k] or var_gap > 0.0:
            ok, l00, l10, l20, l11, l21, l22 = _gap_cholesky(sig, standing[k], var_gap, prm)
            if not ok:
                out[k, :] = 0.0
                continue
            log_det = math.log(l00 * l11 * l22)
            for d in range(n_d):
                out[k, d] = _t_logpdf(
                    m0 - mk[d, 0], m1 - mk[d, 1], m2 - mk[d, 2], l00, l10, l20, l11, l21, l22,
                    log_det, prm[9],
                )  # fmt: skip
            continue
        for d in range(n_d):
            out[k, d] = _gap_logpdf(
                m0 - mk[d, 0], m1 - mk[d, 1], m2 - mk[d, 2], sig, False, gaps[d], prm
            )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _arc_and_slopes(
    v: float, w: float, g: float, prm: FloatArray, de: FloatArray
) -> tuple[float, float, float]:
    """The mean motion of :func:`_gap_mean` at gap g with its gains there, (chord cos,
    chord sin, turn), and its derivatives by the log-parameters into ``de`` [14, 3] (rows
    0, 1, 10-13: log gains, powers, 1e3 x offsets; the others zero: they do not move the
    mean)."""
    ratio = g / GAIN_REFERENCE_S
    log_ratio = math.log(ratio)
    vk = prm[0] * ratio ** prm[10] * v
    wk = prm[1] * ratio ** prm[11] * w
    theta0 = wk * g
    half = 0.5 * theta0
    if abs(half) > 1e-12:
        sinc = math.sin(half) / half
        dsinc = (half * math.cos(half) - math.sin(half)) / (half * half)
    else:
        sinc, dsinc = 1.0, 0.0
    chord0 = vk * g * sinc
    den_c = abs(chord0) + OFFSET_SCALE
    chord = chord0 + prm[12] * chord0 / den_c
    dchord = 1.0 + prm[12] * OFFSET_SCALE / (den_c * den_c)  # d chord / d chord0
    den_t = abs(theta0) + OFFSET_SCALE
    theta = theta0 + prm[13] * theta0 / den_t
    dtheta = 1.0 + prm[13] * OFFSET_SCALE / (den_t * den_t)
    ch, sh = math.cos(half), math.sin(half)
    de[:, :] = 0.0
    # d mean / d vk
    dc_v = dchord * g * sinc
    mv0, mv1 = dc_v * ch, dc_v * sh
    # d mean / d wk (through the chord's sinc and the half angle g / 2)
    dc_w = dchord * vk * g * dsinc * 0.5 * g
    mw0 = dc_w * ch - chord * sh * 0.5 * g
    mw1 = dc_w * sh + chord * ch * 0.5 * g
    mw2 = dtheta * g
    de[0, 0], de[0, 1] = mv0 * vk, mv1 * vk
    de[10, 0], de[10, 1] = mv0 * vk * log_ratio, mv1 * vk * log_ratio
    de[1, 0], de[1, 1], de[1, 2] = mw0 * wk, mw1 * wk, mw2 * wk
    de[11, 0], de[11, 1], de[11, 2] = (
        mw0 * wk * log_ratio,
        mw1 * wk * log_ratio,
        mw2 * wk * log_ratio,
    )
    off = 1e-3 * chord0 / den_c
    de[12, 0], de[12, 1] = off * ch, off * sh
    de[13, 2] = 1e-3 * theta0 / den_t
    return chord * ch, chord * sh, theta


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_loglik_grad(
    measured: GapArrays,
    gaps: FloatArray,
    prm: FloatArray,
    out: FloatArray,
    grad: FloatArray,
) -> None:
    """:func:`_motion_loglik` with ``own`` (gap k at ``gaps[k]``) -> out [G, 1], and the
    gradient of its sum by :meth:`MotionNoise.to_vector` -> grad [14] (without the
    constant's; :func:`_motion_constant_slope`).

    With e the residual of the mean, A the covariance, u = A^-1 e, q = e'u and
    w = (nu + 3) / (nu + q): d/de = -w u, d/dA = (w u u' - A^-1) / 2,
    d/dnu = -log1p(q / nu) / 2 + (nu + 3) q / (2 nu (nu + q)).
    """
    motion, info, v, w, standing = measured
    de = np.zeros((14, 3))
    grad[:] = 0.0
    nu = prm[9]
    for k in range(motion.shape[0]):
        h = info[k]
        sig = _inverse_information(h, prm[2])
        s00, s01, s02, s11, s12, s22 = sig
        scaled = _det3(h) > 1e-300  # else 1e6 identity, whatever the matcher scale
        g = gaps[k]
        # the value is _motion_loglik's (own): the same mean (_arc_and_slopes computes it
        # as _gap_mean does) and the same Cholesky (a gap it rejects contributes nothing)
        f0, f1, f2 = _arc_and_slopes(v[k], w[k], g, prm, de)
        e0, e1, e2 = motion[k, 0] - f0, motion[k, 1] - f1, motion[k, 2] - f2
        g2 = 0.0 if standing[k] else g * g
        g3 = g2 * g
        ok, l00, l10, l20, l11, l21, l22 = _gap_cholesky(sig, standing[k], g, prm)
        if not ok:
            out[k, 0] = 0.0
            continue
        out[k, 0] = _t_logpdf(
            e0, e1, e2, l00, l10, l20, l11, l21, l22, math.log(l00 * l11 * l22), nu
        )
        # A^-1 = L^-T L^-1
        i00, i11, i22 = 1.0 / l00, 1.0 / l11, 1.0 / l22
        i10 = -l10 * i00 * i11
        i21 = -l21 * i11 * i22
        i20 = -(l20 * i00 + l21 * i10) * i22
        b00 = i00 * i00 + i10 * i10 + i20 * i20
        b01 = i10 * i11 + i20 * i21
        b02 = i20 * i22
        b11 = i11 * i11 + i21 * i21
        b12 = i21 * i22
        b22 = i22 * i22
        u0 = b00 * e0 + b01 * e1 + b02 * e2
        u1 = b01 * e0 + b11 * e1 + b12 * e2
        u2 = b02 * e0 + b12 * e1 + b22 * e2
        q = e0 * u0 + e1 * u1 + e2 * u2
        wq = (nu + 3.0) / (nu + q)
        # the mean's parameters: d/d mean = +w u (e = m - mean)
        for p in range(14):
            grad[p] += wq * (u0 * de[p, 0] + u1 * de[p, 1] + u2 * de[p, 2])
        # the covariance's: G = d/dA
        g00 = 0.5 * (wq * u0 * u0 - b00)
        g11 = 0.5 * (wq * u1 * u1 - b11)
        g22 = 0.5 * (wq * u2 * u2 - b22)
        if scaled:
            g01 = 0.5 * (wq * u0 * u1 - b01)
            g02 = 0.5 * (wq * u0 * u2 - b02)
            g12 = 0.5 * (wq * u1 * u2 - b12)
            grad[2] += g00 * s00 + g11 * s11 + g22 * s22 + 2.0 * (g01 * s01 + g02 * s02 + g12 * s12)
        grad[3] += g00 * g2 * prm[3]
        grad[4] += g11 * g2 * prm[4]
        grad[5] += g22 * g2 * prm[5]
        grad[6] += g00 * g3 * prm[6]
        grad[7] += g11 * g3 * prm[7]
        grad[8] += g22 * g3 * prm[8]
        dnu = -0.5 * math.log1p(q / nu) + 0.5 * (nu + 3.0) * q / (nu * (nu + q))
        grad[9] += dnu * (nu - 2.0)


def _motion_constant_slope(nu: float) -> float:
    """d :func:`_motion_constant` / d log(nu - 2)."""
    slope = 0.5 * digamma(0.5 * (nu + 3.0)) - 0.5 * digamma(0.5 * nu) - 1.5 / nu
    return float(slope * (nu - 2.0))


def _motion_constant(nu: float) -> float:
    return float(gammaln(0.5 * (nu + 3.0)) - gammaln(0.5 * nu) - 1.5 * math.log(nu * math.pi))


def motion_log_likelihood(
    features: ScanFeatures, noise: MotionNoise, gaps: FloatArray, variance_gap: float = 0.0
) -> FloatArray:
    """log p(m_k | Delta) for every gap k and candidate gap Delta: [G, D].

    ``variance_gap > 0``: the command terms of the covariance held at that gap for every
    candidate (package doc, 5), so that only the commanded arc depends on Delta.
    """
    out = np.empty((features.n_gaps, gaps.shape[0]))
    _motion_loglik(
        _gap_arrays(features),
        np.ascontiguousarray(gaps, dtype=np.float64),
        noise.arrays(),
        False,
        float(variance_gap),
        out,
    )
    out += _motion_constant(noise.nu)
    return out


def _change_terms(features: ScanFeatures) -> tuple[FloatArray, FloatArray]:
    """(changed among associated, associated) per gap; zero where the robot moved."""
    still = features.standing
    assoc = np.where(still, features.counts[:, 0], 0).astype(np.float64)
    big = np.where(still, features.counts[:, 2] - features.counts[:, 3], 0).astype(np.float64)
    return big, assoc


def _change_loglik(
    big: FloatArray, assoc: FloatArray, model: ChangeModel, gaps: FloatArray
) -> FloatArray:
    # 1 - pi = (1 - eps) exp(-rho Delta), broadcast over gaps [..., D]
    keep = (1.0 - model.false_share) * np.exp(-model.rate_per_s * gaps)
    keep = np.clip(keep, 1e-300, 1.0 - 1e-15)
    out: FloatArray = big * np.log1p(-keep) + (assoc - big) * np.log(keep)
    return out


def change_log_likelihood(
    features: ScanFeatures, model: ChangeModel, gaps: FloatArray
) -> FloatArray:
    """log p(n_k | Delta) of standing gaps (binomial, without the Delta-free binomial
    coefficient; 0 for gaps in which the robot moved): [G, D]."""
    big, assoc = _change_terms(features)
    return _change_loglik(big[:, None], assoc[:, None], model, gaps[None, :])


class GapLikelihood:
    """:func:`gap_log_likelihood` of one window's ``features`` under one model at any
    ``variance_gap``: what does not depend on it (the commanded arc of every gap at
    every candidate, the world's change) is computed once, so that the estimate's
    passes (package doc, 5) pay only for the densities; the same values as
    :func:`gap_log_likelihood`."""

    def __init__(
        self,
        features: ScanFeatures,
        noise: MotionNoise,
        change: ChangeModel | None,
        gaps: FloatArray,
    ) -> None:
        self._measured = _gap_arrays(features)
        self._gaps = np.ascontiguousarray(gaps, dtype=np.float64)
        self._prm = noise.arrays()
        self._constant = _motion_constant(noise.nu)
        self._means = np.empty((features.n_gaps, self._gaps.shape[0], 3))
        _arc_means(features.v, features.omega, self._gaps, self._prm, self._means)
        self._change = None if change is None else change_log_likelihood(features, change, gaps)

    def __call__(self, variance_gap: float = 0.0) -> FloatArray:
        """log p(m_k, n_k | Delta_k = gaps[d]): [G, D]."""
        if not ARCS_ONCE:
            _, _, v, w, _ = self._measured
            _arc_means(v, w, self._gaps, self._prm, self._means)
        out = np.empty(self._means.shape[:2])
        _motion_loglik_at(
            self._measured, self._gaps, self._means, self._prm, float(variance_gap), out
        )
        out += self._constant
        if self._change is not None:
            out += self._change
        return out


def gap_log_likelihood(
    features: ScanFeatures,
    noise: MotionNoise,
    change: ChangeModel | None,
    gaps: FloatArray,
    variance_gap: float = 0.0,
) -> FloatArray:
    """log p(m_k, n_k | Delta_k = gaps[d]) of every gap: [G, D] (``variance_gap``: see
    :func:`motion_log_likelihood`)."""
    return GapLikelihood(features, noise, change, gaps)(variance_gap)


def _one_fft_convolutions(
    lik: FloatArray, kernel: FloatArray, offsets: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(L * K, L * K_1, L * K_2) on the kept mean gaps (:func:`latent_gap_moments`)."""
    n_gaps, n_grid = lik.shape
    half = (kernel.size - 1) // 2
    size = sp_fft.next_fast_len(n_grid, real=True)
    kernels = np.stack([kernel, kernel * np.exp(-offsets), kernel * np.exp(-2.0 * offsets)])
    spectra = sp_fft.rfft(kernels, size)
    spectrum = sp_fft.rfft(lik, size, axis=1)  # [G, F]
    products = np.empty((3, n_gaps, spectrum.shape[1]), dtype=spectrum.dtype)
    for p in range(3):
        np.multiply(spectrum, spectra[p], out=products[p])
    # output n of the full convolution is mean gap n - half; keep n - half in
    # [half, D - half): n in [2 half, D)
    conv = sp_fft.irfft(products, size, axis=2)[:, :, 2 * half : n_grid]
    return conv[0], conv[1], conv[2]


def latent_gap_moments(
    gap_ll: FloatArray, grid: FloatArray, jitter_sd: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Every gap's length integrated out given the mean gap (package doc, 3): on the
    mean gaps whose whole jitter kernel lies on the grid, (mean gaps [T], log p(data |
    Delta_bar) [T], E[tau | Delta_bar, data] [T], Var[tau | Delta_bar, data] [T]).

    ``gap_ll`` [G, D]: log p(gap k | Delta = grid[d]) on a log-spaced ``grid`` of step
    h.  The prior N(log Delta; log Delta_bar, s_j^2) is a Gaussian kernel K on it, so
    gap k's marginal is z_k = (L_k * K), L_k = exp(gap_ll_k - max), and its first two
    moments are (L_k Delta * K) and (L_k Delta^2 * K).  Delta_j = Delta_bar_i
    exp((j - i) h), so these are Delta_bar_i (L_k * K_1) and Delta_bar_i^2 (L_k * K_2)
    with K_p(u) = K(u) exp(-p u h): three convolutions of the same L_k, one forward
    FFT.  A circular convolution of length >= D is exact on the kept mean gaps (those
    never reach round the circle).
    """
    n_grid = gap_ll.shape[1]
    h = math.log(grid[1] / grid[0])
    half = math.ceil(6.0 * jitter_sd / h)
    offsets: FloatArray = np.arange(-half, half + 1, dtype=np.float64) * h
    kernel = np.exp(-0.5 * (offsets / jitter_sd) ** 2)
    kernel /= kernel.sum()
    top = gap_ll.max(axis=1, keepdims=True)
    lik = np.exp(gap_ll - top)  # [G, D]
    mean_gap = grid[half : n_grid - half]
    if ONE_FORWARD_FFT:
        z, m1, m2 = _one_fft_convolutions(lik, kernel, offsets)
        m1 *= mean_gap
        m2 *= mean_gap**2
    else:  # as before: the three products convolved ("same"), the kept mean gaps
        # scipy.signal (and scipy.stats, which it imports) take ~0.5 s to import
        from scipy.signal import fftconvolve

        inner = slice(half, n_grid - half)
        k2 = kernel[None, :]
        z = fftconvolve(lik, k2, mode="same", axes=1)[:, inner]
        m1 = fftconvolve(lik * grid[None, :], k2, mode="same", axes=1)[:, inner]
        m2 = fftconvolve(lik * grid[None, :] ** 2, k2, mode="same", axes=1)[:, inner]
    # a marginal that rounds to (below) zero: the mean gap's own moments
    tiny = 1e-300
    floored = np.maximum(z, tiny)  # (max(z, 0) floored at tiny: the same)
    empty = ~(z > tiny)
    e1 = np.divide(m1, floored, out=m1)
    e2 = np.divide(m2, floored, out=m2)
    if empty.any():
        e1[empty] = np.broadcast_to(mean_gap, e1.shape)[empty]
        e2[empty] = np.broadcast_to(mean_gap**2, e2.shape)[empty]
    log_ev = (np.log(floored) + top).sum(axis=0)
    return mean_gap, log_ev, e1.sum(axis=0), np.maximum(e2 - e1**2, 0.0).sum(axis=0)

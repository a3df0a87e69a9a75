"""The scan-change model: features of a scan pair, the self-motion and world-change
models, their likelihoods and the fitted model (:class:`ScanChangeCalibration`); see the
package docstring."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import digamma, gammaln

from ...arrays import FloatArray
from ...json_format import JsonFormat
from ..motion import as_commands, gap_commands
from ..scan_matching import BeamGeometry, match_scan_sequence

__all__ = [
    "ChangeModel",
    "MotionNoise",
    "ScanChangeCalibration",
    "ScanFeatures",
    "gap_log_likelihood",
    "movement_regime",
    "scan_features",
]

SCAN_CHANGE_FORMAT = "chronoception.scan-change/1"

#: window lengths (s) of the calibration windows (leave-one-run-out spread, kappa)
WINDOW_LENGTHS_S = (2.0, 5.0, 10.0, 20.0, 30.0)
#: the grid of one gap's length (s): log-spaced, GRID_PER_DECADE points per decade
GRID_PER_DECADE = 400
#: most calibration gaps used in a maximum-likelihood fit (a seeded subsample beyond)
MAX_FIT_GAPS = 10000
#: passes with the command terms of the motion covariance held at the previous pass's
#: mean gap (package doc, 5)
VARIANCE_PASSES = 2
#: share of the leave-one-run-out errors trimmed at each end for their mean
TRIM = 0.025
#: kappa is never below this
MIN_KAPPA = 0.05
#: a kappa below 1 (held-out errors narrower than the posterior) is recorded only from at
#: least this many held-out windows of one length (fewer: kappa >= 1); estimation uses
#: it only when asked to (``narrow=True``: measured on the perception benchmark, the
#: narrowing that is right at home under-covers where the world differs)
MIN_WINDOWS_TO_NARROW = 20
#: How far the bias of the model differs from one world to another: the standard
#: deviation, across the 12 robot worlds of the perception benchmark's development suite
#: (``DEFAULT_SUITE``, each calibrated on 4 x 300 s, seed 0), of their calibrations'
#: trimmed-mean held-out log errors at each window length of ``WINDOW_LENGTHS_S``
#: (``perception-benchmark`` reports it again as ``between_world_log_bias_sd``).  A
#: window outside its calibration's movement has this added to its variance: what the
#: bias is elsewhere is not known, but it has varied this much across our worlds.
BETWEEN_WORLD_LOG_BIAS_SD = (0.0345, 0.0135, 0.0069, 0.0118, 0.0171)
#: a window is inside the calibration's movement when its mean speed and turn rate lie
#: within [(1 - m) lo, (1 + m) hi] of the calibration windows' range at its length, and
#: its standing share at most hi + m_stand
REGIME_MARGIN = 0.1
REGIME_STAND_MARGIN = 0.05
#: a log evidence over the mean gap that varies by less than this is flat: the frames
#: carry no information about time
UNINFORMATIVE_LOG_EVIDENCE = 1e-6


# ----------------------------------------------------------------------------- features
@dataclass(frozen=True)
class ScanFeatures:
    """What the model reads from N frames and their commands (per gap k = 0..N-2).

    ``motion`` [G, 3] (t_x, t_y, dtheta) measured by scan matching, ``information``
    [G, 3, 3] (the matcher's H over its residual variance: its inverse is the
    covariance of the matched motion were the residuals independent), ``counts`` [G, 4] (associated, valid, changed, unassociated points of
    scan k+1), ``v``, ``omega`` [G] the mean commands over the gap, ``standing`` [G]
    True where the commands at both ends of the gap are zero (the robot stood still).
    """

    motion: FloatArray
    information: FloatArray
    counts: NDArray[np.int64]
    v: FloatArray
    omega: FloatArray
    standing: NDArray[np.bool_]

    @property
    def n_gaps(self) -> int:
        return int(self.v.shape[0])


def scan_features(
    frames: ArrayLike,
    commands: ArrayLike,
    geometry: BeamGeometry,
    *,
    scale_m: float = 0.05,
    change_threshold_m: float = 0.2,
) -> ScanFeatures:
    """Match every frame to the one before it (:func:`.scan_matching.match_scan_sequence`),
    starting on the commanded arcs; frames [N, M] (ranges, NaN = missing), commands [N, 2]."""
    y = np.asarray(frames, dtype=np.float64)
    if y.ndim != 2 or y.shape[0] < 3:
        raise ValueError(f"'frames' must be an array [N >= 3, M], got shape {y.shape}")
    c = as_commands(commands, y.shape[0])
    v, w = gap_commands(c)
    match = match_scan_sequence(
        y, geometry, v, w, scale_m=scale_m, change_threshold_m=change_threshold_m
    )
    still = np.all(c == 0.0, axis=1)
    # the matcher's covariance is residual_var * H^-1: scale the information by it, so
    # that noisier scans (or a poorer match) make a less certain motion
    var = np.where(np.isfinite(match.residual_var), match.residual_var, 1.0)
    info = match.information / np.maximum(var, 1e-12)[:, None, None]
    return ScanFeatures(match.motions, info, match.counts, v, w, still[:-1] & still[1:])


def movement_regime(features: ScanFeatures) -> FloatArray:
    """What a window's own movement was: [mean |v| (m/s), mean |omega| (rad/s), share
    of gaps standing], from the commands alone."""
    return np.array(
        [
            float(np.mean(np.abs(features.v))),
            float(np.mean(np.abs(features.omega))),
            float(np.mean(features.standing)),
        ]
    )


# ----------------------------------------------------------------------------- models
@dataclass(frozen=True)
class MotionNoise:
    """How the measured motion of a gap relates to the commanded arc (package doc, 1).

    The mean: the arc of the commands times the gains, the gains changing slowly with
    the gap as (Delta / GAIN_REFERENCE_S)^power (commands err more over longer gaps),
    plus a constant offset along the motion (the scan matcher's own bias, a fraction of
    a millimetre).  The scatter: ``matcher_scale`` H^-1 + Delta^2 diag(b) + Delta^3
    diag(c), Student t with ``nu`` degrees of freedom.
    """

    gain_v: float = 1.0
    gain_w: float = 1.0
    matcher_scale: float = 1.0
    b_diag: tuple[float, float, float] = (1e-4, 1e-4, 1e-3)
    c_diag: tuple[float, float, float] = (1e-2, 1e-2, 1e-1)
    nu: float = 4.0
    power_v: float = 0.0
    power_w: float = 0.0
    offset_m: float = 0.0
    offset_rad: float = 0.0

    def to_vector(self) -> FloatArray:
        return np.array(
            [
                math.log(self.gain_v),
                math.log(self.gain_w),
                math.log(self.matcher_scale),
                *np.log(self.b_diag),
                *np.log(self.c_diag),
                math.log(self.nu - 2.0),
                self.power_v,
                self.power_w,
                1e3 * self.offset_m,
                1e3 * self.offset_rad,
            ]
        )

    @classmethod
    def from_vector(cls, p: FloatArray) -> MotionNoise:
        q = np.asarray(p, dtype=np.float64)
        e = np.exp(q[:10])
        return cls(
            float(e[0]),
            float(e[1]),
            float(e[2]),
            (float(e[3]), float(e[4]), float(e[5])),
            (float(e[6]), float(e[7]), float(e[8])),
            2.0 + float(e[9]),
            float(q[10]),
            float(q[11]),
            1e-3 * float(q[12]),
            1e-3 * float(q[13]),
        )

    def arrays(self) -> FloatArray:
        """The parameters of the compiled likelihood, in its order."""
        return np.array(
            [
                self.gain_v,
                self.gain_w,
                self.matcher_scale,
                *self.b_diag,
                *self.c_diag,
                self.nu,
                self.power_v,
                self.power_w,
                self.offset_m,
                self.offset_rad,
            ]
        )


#: the gap at which the gains are ``gain_v`` and ``gain_w`` (s)
GAIN_REFERENCE_S = 0.1
#: the offsets along the motion fade in over this much motion (m, rad), so that a gap
#: without motion has none
OFFSET_SCALE = 0.005


@dataclass(frozen=True)
class ChangeModel:
    """How much of a standing robot's scan changes in a gap (package doc, 2)."""

    rate_per_s: float = 0.01
    false_share: float = 1e-3

    def to_vector(self) -> FloatArray:
        return np.array([math.log(self.rate_per_s), math.log(self.false_share)])

    @classmethod
    def from_vector(cls, p: FloatArray) -> ChangeModel:
        return cls(float(math.exp(p[0])), float(min(math.exp(p[1]), 0.5)))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _inverse_information(h: FloatArray, matcher_scale: float) -> tuple[float, ...]:
    """The six entries (00, 01, 02, 11, 12, 22) of matcher_scale * H^-1 by the adjugate.

    A singular H (nothing to match) is a very uncertain match: 1e6 * identity."""
    det = (
        h[0, 0] * (h[1, 1] * h[2, 2] - h[1, 2] * h[2, 1])
        - h[0, 1] * (h[1, 0] * h[2, 2] - h[1, 2] * h[2, 0])
        + h[0, 2] * (h[1, 0] * h[2, 1] - h[1, 1] * h[2, 0])
    )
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
    s00: float,
    s01: float,
    s02: float,
    s11: float,
    s12: float,
    s22: float,
    still: bool,
    h: float,
    prm: FloatArray,
) -> tuple[bool, float, float, float, float, float, float]:
    """Cholesky factor (l00, l10, l20, l11, l21, l22) of the covariance of a gap's motion,
    matcher_scale H^-1 + h^2 diag(B) + h^3 diag(C) (no command terms where ``still``);
    False where rounding leaves it indefinite (a nearly degenerate match)."""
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
    m0: float,
    m1: float,
    m2: float,
    s00: float,
    s01: float,
    s02: float,
    s11: float,
    s12: float,
    s22: float,
    v: float,
    w: float,
    still: bool,
    g: float,
    gv: float,
    prm: FloatArray,
) -> float:
    """log t_nu density of one gap's measured motion (m0, m1, m2) at gap g (no constant);
    the command terms of the covariance are those of gap ``gv`` (``gv <= 0``: of g); a
    covariance that rounding leaves indefinite makes the gap say nothing (0).
    ``prm``: :meth:`MotionNoise.arrays`."""
    ratio = g / GAIN_REFERENCE_S
    f0, f1, f2 = _gap_mean(v, w, g, prm[0] * ratio ** prm[10], prm[1] * ratio ** prm[11], prm)
    ok, l00, l10, l20, l11, l21, l22 = _gap_cholesky(
        s00, s01, s02, s11, s12, s22, still, g if gv <= 0.0 else gv, prm
    )
    if not ok:
        return 0.0
    log_det = math.log(l00 * l11 * l22)
    return _t_logpdf(m0 - f0, m1 - f1, m2 - f2, l00, l10, l20, l11, l21, l22, log_det, prm[9])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_loglik(
    motion: FloatArray,
    info: FloatArray,
    v: FloatArray,
    w: FloatArray,
    standing: NDArray[np.bool_],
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
    if own:
        for k in range(motion.shape[0]):
            s00, s01, s02, s11, s12, s22 = _inverse_information(info[k], prm[2])
            out[k, 0] = _gap_logpdf(
                motion[k, 0], motion[k, 1], motion[k, 2], s00, s01, s02, s11, s12, s22,
                v[k], w[k], standing[k], gaps[k], var_gap, prm,
            )  # fmt: skip
        return
    n_d = gaps.shape[0]
    gain_v = np.empty(n_d)
    gain_w = np.empty(n_d)
    for d in range(n_d):
        ratio = gaps[d] / GAIN_REFERENCE_S
        gain_v[d] = prm[0] * ratio ** prm[10]
        gain_w[d] = prm[1] * ratio ** prm[11]
    for k in range(motion.shape[0]):
        s00, s01, s02, s11, s12, s22 = _inverse_information(info[k], prm[2])
        m0, m1, m2 = motion[k, 0], motion[k, 1], motion[k, 2]
        if standing[k] or var_gap > 0.0:
            ok, l00, l10, l20, l11, l21, l22 = _gap_cholesky(
                s00, s01, s02, s11, s12, s22, standing[k], var_gap, prm
            )
            if not ok:
                out[k, :] = 0.0
                continue
            log_det = math.log(l00 * l11 * l22)
            for d in range(n_d):
                f0, f1, f2 = _gap_mean(v[k], w[k], gaps[d], gain_v[d], gain_w[d], prm)
                out[k, d] = _t_logpdf(
                    m0 - f0, m1 - f1, m2 - f2, l00, l10, l20, l11, l21, l22, log_det, prm[9]
                )
            continue
        for d in range(n_d):
            g = gaps[d]
            f0, f1, f2 = _gap_mean(v[k], w[k], g, gain_v[d], gain_w[d], prm)
            ok, l00, l10, l20, l11, l21, l22 = _gap_cholesky(
                s00, s01, s02, s11, s12, s22, False, g, prm
            )
            if not ok:
                out[k, d] = 0.0
                continue
            log_det = math.log(l00 * l11 * l22)
            out[k, d] = _t_logpdf(
                m0 - f0, m1 - f1, m2 - f2, l00, l10, l20, l11, l21, l22, log_det, prm[9]
            )


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _arc_and_slopes(
    v: float, w: float, g: float, prm: FloatArray, de: FloatArray
) -> tuple[float, float, float]:
    """The mean motion of :func:`_gap_logpdf` at gap g, (chord cos, chord sin, turn), and
    its derivatives by the log-parameters into ``de`` [14, 3] (rows 0, 1, 10-13: log gains,
    powers, 1e3 x offsets; the others zero: they do not move the mean)."""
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
    motion: FloatArray,
    info: FloatArray,
    v: FloatArray,
    w: FloatArray,
    standing: NDArray[np.bool_],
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
    de = np.zeros((14, 3))
    grad[:] = 0.0
    nu = prm[9]
    for k in range(motion.shape[0]):
        h = info[k]
        s00, s01, s02, s11, s12, s22 = _inverse_information(h, prm[2])
        det = (
            h[0, 0] * (h[1, 1] * h[2, 2] - h[1, 2] * h[2, 1])
            - h[0, 1] * (h[1, 0] * h[2, 2] - h[1, 2] * h[2, 0])
            + h[0, 2] * (h[1, 0] * h[2, 1] - h[1, 1] * h[2, 0])
        )
        scaled = det > 1e-300  # else 1e6 identity, whatever the matcher scale
        g = gaps[k]
        m0, m1, m2 = motion[k, 0], motion[k, 1], motion[k, 2]
        out[k, 0] = _gap_logpdf(
            m0, m1, m2, s00, s01, s02, s11, s12, s22, v[k], w[k], standing[k], g, 0.0, prm
        )
        f0, f1, f2 = _arc_and_slopes(v[k], w[k], g, prm, de)
        e0, e1, e2 = m0 - f0, m1 - f1, m2 - f2
        g2 = 0.0 if standing[k] else g * g
        g3 = g2 * g
        # the Cholesky of _gap_logpdf (a gap it rejects contributes nothing)
        ok, l00, l10, l20, l11, l21, l22 = _gap_cholesky(
            s00, s01, s02, s11, s12, s22, standing[k], g, prm
        )
        if not ok:
            continue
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
        np.ascontiguousarray(features.motion),
        np.ascontiguousarray(features.information),
        features.v,
        features.omega,
        features.standing,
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


def gap_log_likelihood(
    features: ScanFeatures,
    noise: MotionNoise,
    change: ChangeModel | None,
    gaps: FloatArray,
    variance_gap: float = 0.0,
) -> FloatArray:
    """log p(m_k, n_k | Delta_k = gaps[d]) of every gap: [G, D] (``variance_gap``: see
    :func:`motion_log_likelihood`)."""
    ll = motion_log_likelihood(features, noise, gaps, variance_gap)
    if change is not None:
        ll += change_log_likelihood(features, change, gaps)
    return ll


# ----------------------------------------------------------------------------- calibration
@dataclass
class ScanChangeCalibration(JsonFormat):
    """A fitted scan-change model (see the package docstring).

    Attributes
    ----------
    geometry : BeamGeometry
        The LIDAR's beams.
    motion_noise : MotionNoise
    change : ChangeModel or None
        None: the world-change term is not used.
    jitter_sd : float
        s_j, the spread of log gap lengths about the mean gap.
    kappa_window_s, kappa, log_bias, log_bias_se : list of float
        Window lengths, and the spread factor kappa, the mean log error and its standard
        error measured there (leave one run out; module doc, 4).
    regime_min, regime_max : list of [float, float, float]
        Per window length, the range of the calibration windows' movement (mean
        commanded speed, mean |turn rate|, standing share; :func:`movement_regime`).
    gap_range_s : (float, float)
        Smallest and largest gap of the calibration windows.
    scale_m, change_threshold_m : float
        Scan-matching settings (features must be computed with these).
    n_frames : int
        Frames per calibration window (as estimation is meant to use).
    diagnostics : dict
        Per window length: z statistics of the leave-one-run-out estimates.
    """

    FORMAT: ClassVar[str] = SCAN_CHANGE_FORMAT
    FORMAT_NAME: ClassVar[str] = "scan-change calibration"

    geometry: BeamGeometry
    motion_noise: MotionNoise
    change: ChangeModel | None
    jitter_sd: float
    kappa_window_s: list[float]
    kappa: list[float]
    gap_range_s: tuple[float, float]
    log_bias: list[float] = field(default_factory=list)
    log_bias_se: list[float] = field(default_factory=list)
    regime_min: list[list[float]] = field(default_factory=list)
    regime_max: list[list[float]] = field(default_factory=list)
    scale_m: float = 0.05
    change_threshold_m: float = 0.2
    n_frames: int = 60
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def kappa_at(self, tau_s: float) -> float:
        """kappa at ``tau_s``: log kappa interpolated linearly in log tau between the
        calibration window lengths (constant beyond them)."""
        if not self.kappa:
            return 1.0
        return math.exp(self._interpolate(np.log(np.asarray(self.kappa)), tau_s))

    def log_bias_at(self, tau_s: float) -> float:
        """The mean log error of held-out calibration windows at ``tau_s`` (interpolated
        as :meth:`kappa_at`)."""
        if not self.log_bias:
            return 0.0
        return self._interpolate(np.asarray(self.log_bias), tau_s)

    def between_world_bias_sd_at(self, tau_s: float) -> float:
        """:data:`BETWEEN_WORLD_LOG_BIAS_SD` at ``tau_s`` (interpolated in log tau between
        ``WINDOW_LENGTHS_S``, constant beyond them)."""
        return float(
            np.interp(
                math.log(max(tau_s, 1e-12)),
                np.log(np.asarray(WINDOW_LENGTHS_S)),
                np.asarray(BETWEEN_WORLD_LOG_BIAS_SD),
            )
        )

    def log_bias_se_at(self, tau_s: float) -> float:
        """The standard error of :meth:`log_bias_at` (interpolated as :meth:`kappa_at`)."""
        if not self.log_bias_se:
            return 0.0
        return self._interpolate(np.asarray(self.log_bias_se), tau_s)

    def inside_regime(self, features: ScanFeatures, tau_s: float) -> bool:
        """Whether a window's movement lies within the calibration windows' range at
        the length nearest ``tau_s`` (always True for files without the ranges)."""
        if not self.regime_min:
            return True
        lengths = np.log(np.asarray(self.kappa_window_s, dtype=np.float64))
        j = int(np.argmin(np.abs(lengths - math.log(max(tau_s, 1e-12)))))
        lo, hi = np.asarray(self.regime_min[j]), np.asarray(self.regime_max[j])
        r = movement_regime(features)
        moving = bool(
            np.all(r[:2] >= (1.0 - REGIME_MARGIN) * lo[:2] - 1e-12)
            and np.all(r[:2] <= (1.0 + REGIME_MARGIN) * hi[:2] + 1e-12)
        )
        return moving and bool(r[2] <= hi[2] + REGIME_STAND_MARGIN)

    def _interpolate(self, values: FloatArray, tau_s: float) -> float:
        lengths = np.log(np.asarray(self.kappa_window_s, dtype=np.float64))
        return float(np.interp(math.log(max(tau_s, 1e-12)), lengths, values))

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": SCAN_CHANGE_FORMAT,
            "geometry": asdict(self.geometry),
            "motion_noise": asdict(self.motion_noise),
            "change": None if self.change is None else asdict(self.change),
            "jitter_sd": self.jitter_sd,
            "kappa_window_s": list(self.kappa_window_s),
            "kappa": list(self.kappa),
            "log_bias": list(self.log_bias),
            "log_bias_se": list(self.log_bias_se),
            "regime_min": [list(v) for v in self.regime_min],
            "regime_max": [list(v) for v in self.regime_max],
            "gap_range_s": list(self.gap_range_s),
            "scale_m": self.scale_m,
            "change_threshold_m": self.change_threshold_m,
            "n_frames": self.n_frames,
            "diagnostics": self.diagnostics,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ScanChangeCalibration:
        cls.check_format(data)
        try:
            geo = data["geometry"]
            mn = data["motion_noise"]
            ch = data["change"]
            return cls(
                geometry=BeamGeometry(
                    float(geo["angle_min"]),
                    float(geo["increment"]),
                    int(geo["n_beams"]),
                    float(geo["range_max"]),
                ),
                motion_noise=MotionNoise(
                    float(mn["gain_v"]),
                    float(mn["gain_w"]),
                    float(mn["matcher_scale"]),
                    tuple(float(v) for v in mn["b_diag"]),  # type: ignore[arg-type]
                    tuple(float(v) for v in mn["c_diag"]),  # type: ignore[arg-type]
                    float(mn["nu"]),
                    float(mn.get("power_v", 0.0)),
                    float(mn.get("power_w", 0.0)),
                    float(mn.get("offset_m", 0.0)),
                    float(mn.get("offset_rad", 0.0)),
                ),
                change=None
                if ch is None
                else ChangeModel(float(ch["rate_per_s"]), float(ch["false_share"])),
                jitter_sd=float(data["jitter_sd"]),
                kappa_window_s=[float(v) for v in data["kappa_window_s"]],
                kappa=[float(v) for v in data["kappa"]],
                gap_range_s=(float(data["gap_range_s"][0]), float(data["gap_range_s"][1])),
                log_bias=[float(v) for v in data.get("log_bias", [])],
                log_bias_se=[float(v) for v in data.get("log_bias_se", [])],
                regime_min=[[float(x) for x in v] for v in data.get("regime_min", [])],
                regime_max=[[float(x) for x in v] for v in data.get("regime_max", [])],
                scale_m=float(data["scale_m"]),
                change_threshold_m=float(data["change_threshold_m"]),
                n_frames=int(data["n_frames"]),
                diagnostics=dict(data.get("diagnostics") or {}),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(
                f"scan-change calibration is missing or has a malformed field: {exc}"
            ) from None

"""Elapsed time from how scans change, with the robot's own movement as a known input.

The independent-beam OU model (:mod:`.estimation`) reads time off how much each beam's
range changes.  On a moving robot most of that change is the robot's own motion: the
whole scan turns and shifts with it, and beams see the same objects.  This model
separates the two, scan pair by scan pair (a first-order Markov model over scans):

1. **Self-motion.** Scan matching (:mod:`.scan_matching`) measures the rigid motion
   m_k = (t_x, t_y, dtheta) between frames k and k+1.  The robot's velocity commands
   (its efference copy, :mod:`.motion`) say what motion a gap of Delta seconds makes:
   the arc f(g_v v_k, g_w omega_k, Delta).  So

       m_k | Delta_k ~ t_nu( f(g_v v_k, g_w omega_k, Delta_k),  c_H H_k^-1 + Delta_k^2 B + Delta_k^3 C ),

   a trivariate Student t: c_H H_k^-1 is the scan matcher's uncertainty (H_k its
   Gauss-Newton information), Delta^2 B a velocity-level mismatch between command and
   motion, Delta^3 C the command's wander within the gap (for a velocity that moves as a
   random walk between set-points, the integrated error grows as Delta^3; both are
   zero in a gap where the robot stood still, which its motion then says nothing
   about), heavy tails for failed matches.  Gains g (executed / commanded) and B, C (diagonal), c_H, nu are
   fitted by maximum likelihood on the calibration log, whose gaps are known.
2. **World change.**  While the robot stands still (its commands zero at both ends of
   a gap) the scan changes only where the world moves.  Of the points of scan k+1
   that scan k explains (associated), n_k have a residual beyond ``change_threshold_m``:

       n_k ~ Binomial(a_k, pi_k),  pi_k = 1 - (1 - eps) exp(-rho Delta_k),

   rho the rate at which the world changes a beam, eps the share that noise and the
   scan matcher change.  Fitted by maximum likelihood on the standing gaps of the
   calibration log (none: the term is off, and a robot that stands still the whole
   interval has only the prior).  rho is what a busier world has more of: a robot
   that stands in a busier world than its calibration's judges the time longer, and
   nothing tells it otherwise.  While the robot moves its own motion says far more,
   and how much it uncovers is not modelled: the term is used for standing gaps only.
3. **Gaps.**  The N frames of an estimate are nearly, not exactly, evenly spaced (the
   real frames nearest an even grid).  Each gap has its own Delta_k, with
   log Delta_k ~ N(log Delta_bar, s_j^2) given the mean gap Delta_bar, and the elapsed
   time is tau = sum_k Delta_k.  Given Delta_bar the gaps are independent, so
   p(data | Delta_bar) = prod_k int p(m_k, n_k | Delta) p(Delta | Delta_bar) dDelta is
   exact on a grid of Delta (O(N) per candidate), and given Delta_bar each gap's
   posterior mean and variance add up to those of tau.  A gap whose motion is measured
   counts with its own length; a gap where the robot stood still falls back on the
   world's change and on Delta_bar.
4. **Honest spread.**  Gaps of one window are not independent (commands err alike for
   a while; how busy the world is varies slowly), so the posterior can be too narrow;
   where the latent gaps' jitter is wider than the frames' real spacing it is too wide.
   At calibration, windows of known length (2-30 s, overlapping by half) of the
   calibration runs are estimated with models fitted *without* their run (leave one
   run out: the run-to-run variation of the world enters).  At each window length, the
   trimmed mean b of their errors log(tau_hat / tau) is the model's bias there (about
   -1 % at 30 s: over half a second a robot's speed dips between the commands it was
   sampled at, and never rises above them), se(b) its standard error from the runs'
   own means (the run is what varies), z = (log tau_hat - log tau - b) / sd(log tau |
   data), and kappa = (q_95(|z|) / 1.96)^2 the factor by which the posterior variance
   of log tau is off (the sandwich idea of :mod:`.dependence`, measured on held-out
   runs; a quantile rather than mean z^2, which a few failed scan matches would
   dominate).  kappa < 1 narrows the posterior, trusted only from
   ``MIN_WINDOWS_TO_NARROW`` windows or more.  Estimation interpolates b, se(b) and
   log kappa in log tau between the window lengths, takes b out of log tau and
   stretches the posterior about its mode to the variance kappa sd^2 + se(b)^2.  The
   run-to-run part of the bias is inside kappa (each run's errors come from models
   that did not see it).  What a world unlike the calibration's adds is not known:
   a window whose own movement (mean commanded speed and turn rate, share of the
   time standing) lies outside the range the calibration windows of its length
   covered is flagged ``outside_calibration``; its posterior is then not narrowed
   (kappa >= 1) and the bias is added to its variance as well, b^2 + se(b)^2 (the
   correction the model needed at home is what it may be off by elsewhere).  How
   well that covers is measured on held-out worlds (``perception-benchmark``).

5. **Only the arc carries time.**  The covariance of a gap's motion grows with Delta,
   so a likelihood that lets it vary with the candidate Delta also reads time off how
   *scattered* the motions are - a statement about the robot's command noise that holds
   only where the calibration measured it (a robot that turns in place scatters
   differently from one that wanders: measured, -12 % at 30 s held out).  Estimation
   therefore evaluates a pilot with the full model, then holds the command terms at
   the pilot's mean gap and lets only the commanded arc depend on Delta (twice): a
   weighted least-squares fit of the arcs, which does not need the variance function
   to be right (quasi-likelihood; Wedderburn 1974; McCullagh & Nelder 1989, ch. 9).

Calibrate with :class:`ScanChangeCalibrator` (or :func:`calibrate_scan_change`) on
recordings with timestamps and commands; estimate with
:func:`estimate_elapsed_time_from_scans` on frames and commands alone.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize
from scipy.signal import fftconvolve
from scipy.special import gammaln

from ..arrays import FloatArray, IntArray
from .estimation import ElapsedTimeEstimate, PriorLike, parse_prior
from .motion import as_commands, gap_commands
from .sampling import nearest_frames
from .scan_matching import BeamGeometry, match_scan_sequence

__all__ = [
    "ChangeModel",
    "MotionNoise",
    "ScanChangeCalibration",
    "ScanChangeCalibrator",
    "ScanFeatures",
    "calibrate_scan_change",
    "estimate_elapsed_time_from_scans",
    "estimate_from_features",
    "fit_efference_copy",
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
#: mean gap (module doc, 5)
VARIANCE_PASSES = 2
#: share of the leave-one-run-out errors trimmed at each end for their mean
TRIM = 0.025
#: kappa is never below this
MIN_KAPPA = 0.05
#: a kappa below 1 (held-out errors narrower than the posterior) is trusted only from at
#: least this many held-out windows of one length (fewer: kappa >= 1)
MIN_WINDOWS_TO_NARROW = 20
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
    """How the measured motion of a gap relates to the commanded arc (module doc, 1).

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
    """How much of a standing robot's scan changes in a gap (module doc, 2)."""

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
    the command terms of the covariance are those of gap ``gv`` (``gv <= 0``: of g).
    ``prm``: :meth:`MotionNoise.arrays`."""
    ratio = g / GAIN_REFERENCE_S
    vk = prm[0] * ratio ** prm[10] * v
    wk = prm[1] * ratio ** prm[11] * w
    theta = wk * g
    half = 0.5 * theta
    chord = vk * g * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
    # the matcher's offsets along the motion, faded in over OFFSET_SCALE of motion
    chord += prm[12] * chord / (abs(chord) + OFFSET_SCALE)
    theta += prm[13] * theta / (abs(theta) + OFFSET_SCALE)
    e0 = m0 - chord * math.cos(half)
    e1 = m1 - chord * math.sin(half)
    e2 = m2 - theta
    h = g if gv <= 0.0 else gv
    g2 = 0.0 if still else h * h
    g3 = g2 * h
    a00 = s00 + g2 * prm[3] + g3 * prm[6]
    a11 = s11 + g2 * prm[4] + g3 * prm[7]
    a22 = s22 + g2 * prm[5] + g3 * prm[8]
    nu = prm[9]
    # Cholesky of the 3 x 3 covariance; rounding that leaves it indefinite (a nearly
    # degenerate match) makes the gap say nothing
    if not a00 > 0.0:
        return 0.0
    l00 = math.sqrt(a00)
    l10 = s01 / l00
    l20 = s02 / l00
    d1 = a11 - l10 * l10
    if not d1 > 0.0:
        return 0.0
    l11 = math.sqrt(d1)
    l21 = (s12 - l20 * l10) / l11
    d2 = a22 - l20 * l20 - l21 * l21
    if not d2 > 0.0:
        return 0.0
    l22 = math.sqrt(d2)
    z0 = e0 / l00
    z1 = (e1 - l10 * z0) / l11
    z2 = (e2 - l20 * z0 - l21 * z1) / l22
    q = z0 * z0 + z1 * z1 + z2 * z2
    out: float = -math.log(l00 * l11 * l22) - 0.5 * (nu + 3.0) * math.log1p(q / nu)
    return out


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

    Sigma = matcher_scale H^-1 + Delta^2 diag(B) + Delta^3 diag(C) (module doc, 1), the
    command terms left out in a standing gap (the robot does not move at all: its motion
    then says nothing about Delta); the constant log Gamma((nu + 3)/2) - log Gamma(nu/2)
    - 3/2 log(nu pi) is left out.  ``prm``: :meth:`MotionNoise.arrays`.
    """
    for k in range(motion.shape[0]):
        s00, s01, s02, s11, s12, s22 = _inverse_information(info[k], prm[2])
        m0, m1, m2 = motion[k, 0], motion[k, 1], motion[k, 2]
        if own:
            out[k, 0] = _gap_logpdf(
                m0, m1, m2, s00, s01, s02, s11, s12, s22, v[k], w[k], standing[k], gaps[k],
                var_gap, prm,
            )  # fmt: skip
            continue
        for d in range(gaps.shape[0]):
            out[k, d] = _gap_logpdf(
                m0, m1, m2, s00, s01, s02, s11, s12, s22, v[k], w[k], standing[k], gaps[d],
                var_gap, prm,
            )  # fmt: skip


def _motion_constant(nu: float) -> float:
    return float(gammaln(0.5 * (nu + 3.0)) - gammaln(0.5 * nu) - 1.5 * math.log(nu * math.pi))


def motion_log_likelihood(
    features: ScanFeatures, noise: MotionNoise, gaps: FloatArray, variance_gap: float = 0.0
) -> FloatArray:
    """log p(m_k | Delta) for every gap k and candidate gap Delta: [G, D].

    ``variance_gap > 0``: the command terms of the covariance held at that gap for every
    candidate (module doc, 5), so that only the commanded arc depends on Delta.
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


# ----------------------------------------------------------------------------- posterior
def _gap_grid(lo: float, hi: float) -> FloatArray:
    n = max(8, math.ceil(GRID_PER_DECADE * math.log10(hi / lo)) + 1)
    return np.geomspace(lo, hi, n)


@dataclass(frozen=True)
class _Posterior:
    mean_gap: FloatArray  # Delta_bar grid [T]
    log_evidence: FloatArray  # log p(data | Delta_bar) [T]
    tau_mean: FloatArray  # E[tau | Delta_bar, data] [T]
    tau_var: FloatArray  # Var[tau | Delta_bar, data] [T]


def _latent_gap_posterior(gap_ll: FloatArray, grid: FloatArray, jitter_sd: float) -> _Posterior:
    """Integrate every gap's length out given the mean gap (module doc, 3).

    On a log-spaced grid of step h, the prior N(log Delta; log Delta_bar, s_j^2) is a
    Gaussian kernel, so the marginal of each gap is a convolution of exp(ll) with it.
    """
    h = math.log(grid[1] / grid[0])
    half = math.ceil(6.0 * jitter_sd / h)
    offsets = np.arange(-half, half + 1) * h
    kernel = np.exp(-0.5 * (offsets / jitter_sd) ** 2)
    kernel /= kernel.sum()
    top = gap_ll.max(axis=1, keepdims=True)
    lik = np.exp(gap_ll - top)  # [G, D]
    k2 = kernel[None, :]
    z = np.maximum(fftconvolve(lik, k2, mode="same", axes=1), 0.0)
    m1 = fftconvolve(lik * grid[None, :], k2, mode="same", axes=1)
    m2 = fftconvolve(lik * grid[None, :] ** 2, k2, mode="same", axes=1)
    # keep mean gaps whose whole jitter kernel lies on the grid
    inner = slice(half, grid.size - half)
    z, m1, m2 = z[:, inner], m1[:, inner], m2[:, inner]
    tiny = 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        e1 = np.where(z > tiny, m1 / np.maximum(z, tiny), grid[None, inner])
        e2 = np.where(z > tiny, m2 / np.maximum(z, tiny), grid[None, inner] ** 2)
    log_ev = (np.log(np.maximum(z, tiny)) + top).sum(axis=0)
    return _Posterior(
        mean_gap=grid[inner],
        log_evidence=log_ev,
        tau_mean=e1.sum(axis=0),
        tau_var=np.maximum(e2 - e1**2, 0.0).sum(axis=0),
    )


def _tau_density(post: _Posterior, prior: Any, n_gaps: int) -> tuple[FloatArray, FloatArray]:
    """Posterior density of tau on a log grid: the mixture over Delta_bar of
    N(tau; E[tau | Delta_bar], Var[tau | Delta_bar]), times the prior on tau."""
    # prior on the mean gap through tau ~ n_gaps * Delta_bar (uniform prior: flat in tau,
    # i.e. flat in Delta_bar; the grid is log-spaced, so weight by Delta_bar)
    log_w = post.log_evidence + np.log(post.mean_gap) + prior.log_density(n_gaps * post.mean_gap)
    finite = np.isfinite(log_w)
    if not finite.any():
        raise ValueError("the prior gives zero density everywhere in the search range")
    log_w = np.where(finite, log_w, -np.inf)
    w = np.exp(log_w - log_w.max())
    w /= w.sum()
    keep = w > 1e-12 * w.max()
    mu, var, wk = post.tau_mean[keep], post.tau_var[keep], w[keep]
    sd = np.sqrt(np.maximum(var, (1e-4 * mu) ** 2))
    lo = max(float(np.min(mu - 8.0 * sd)), float(np.min(mu)) * 1e-3, 1e-9)
    hi = max(float(np.max(mu + 8.0 * sd)), 2.0 * lo)
    taus = np.geomspace(lo, hi, 2000)
    dens = (
        wk[None, :]
        * np.exp(-0.5 * ((taus[:, None] - mu[None, :]) / sd[None, :]) ** 2)
        / sd[None, :]
    ).sum(1)
    return taus, dens


def _summary(
    taus: FloatArray, dens: FloatArray, kappa: float
) -> tuple[float, float, float, tuple[float, float], FloatArray, FloatArray]:
    """Mode, mean, sd, 95 % interval (highest density in log tau); the density in log tau
    stretched by sqrt(kappa) about its mode (module doc, 4; kappa < 1 narrows it)."""
    x = np.log(taus)
    px = dens * taus  # density in log tau
    top = int(np.argmax(px))
    mode_x = float(x[top])
    if 0 < top < x.size - 1:
        f = np.log(np.maximum(px[top - 1 : top + 2], 1e-300))
        xs = x[top - 1 : top + 2]
        denom = (xs[0] - xs[1]) * (xs[0] - xs[2]) * (xs[1] - xs[2])
        a = (xs[2] * (f[1] - f[0]) + xs[1] * (f[0] - f[2]) + xs[0] * (f[2] - f[1])) / denom
        b = (
            xs[2] ** 2 * (f[0] - f[1]) + xs[1] ** 2 * (f[2] - f[0]) + xs[0] ** 2 * (f[1] - f[2])
        ) / denom
        if a < 0:
            mode_x = float(np.clip(-b / (2 * a), xs[0], xs[2]))
    stretch = math.sqrt(max(kappa, MIN_KAPPA))
    xs_new = mode_x + (x - mode_x) * stretch
    grid = np.exp(xs_new)
    p_new = px / stretch  # density in the new log tau
    dens_tau = p_new / grid
    mass = np.trapezoid(dens_tau, grid)
    dens_tau = dens_tau / mass
    mean = float(np.trapezoid(grid * dens_tau, grid))
    var = float(np.trapezoid((grid - mean) ** 2 * dens_tau, grid))
    # 95 % highest-density interval in log tau: it always holds the mode (a central
    # interval need not, e.g. when the posterior is flat up to the edge of the range)
    x_new = np.log(grid)
    p_log = dens_tau * grid
    cell = np.gradient(x_new) * p_log
    order = np.argsort(-p_log, kind="stable")
    inside = order[: int(np.searchsorted(np.cumsum(cell[order]) / cell.sum(), 0.95)) + 1]
    ci = (float(grid[inside.min()]), float(grid[inside.max()]))
    mode = min(max(math.exp(mode_x), ci[0]), ci[1])
    return mode, mean, math.sqrt(max(var, 0.0)), ci, grid, dens_tau


# ----------------------------------------------------------------------------- calibration
@dataclass
class ScanChangeCalibration:
    """A fitted scan-change model (see the module docstring).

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

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ScanChangeCalibration:
        if not isinstance(data, dict) or data.get("format") != SCAN_CHANGE_FORMAT:
            raise ValueError(
                f"not a scan-change calibration (expected format {SCAN_CHANGE_FORMAT!r})"
            )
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

    @classmethod
    def from_json(cls, text: str) -> ScanChangeCalibration:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(
                f"calibration is not valid JSON: {exc.msg} (line {exc.lineno})"
            ) from None
        return cls.from_dict(data)


@dataclass(frozen=True)
class _GapData:
    """Calibration gaps: features of every window, its run, length and true gaps."""

    features: list[ScanFeatures]
    true_gaps: list[FloatArray]
    runs: IntArray
    lengths: FloatArray


def _stack(feats: Sequence[ScanFeatures]) -> ScanFeatures:
    return ScanFeatures(
        np.concatenate([f.motion for f in feats]),
        np.concatenate([f.information for f in feats]),
        np.concatenate([f.counts for f in feats]),
        np.concatenate([f.v for f in feats]),
        np.concatenate([f.omega for f in feats]),
        np.concatenate([f.standing for f in feats]),
    )


def _subset(f: ScanFeatures, idx: IntArray) -> ScanFeatures:
    return ScanFeatures(
        f.motion[idx], f.information[idx], f.counts[idx], f.v[idx], f.omega[idx], f.standing[idx]
    )


def _fit_motion_noise(
    f: ScanFeatures,
    gaps: FloatArray,
    start: MotionNoise,
    scales: tuple[float, ...] = (1.0, 10.0),
    keep_offsets: bool = False,
) -> MotionNoise:
    """Maximum likelihood of :class:`MotionNoise` on gaps of known length."""
    g = np.ascontiguousarray(gaps, dtype=np.float64)

    def nll(p: FloatArray) -> float:
        # a line-search trial far out (exp overflows) is rejected by its value, silently
        with np.errstate(over="ignore", invalid="ignore"):
            noise = MotionNoise.from_vector(p)
            out = np.empty((f.n_gaps, 1))
            # one candidate per gap: its true length (loop over the gaps' own Delta)
            _motion_loglik_diag(f, noise, g, out)
            val = -(float(out.sum()) + f.n_gaps * _motion_constant(noise.nu))
        return val if math.isfinite(val) else 1e300

    # L-BFGS on log parameters from two starts (the default start and one with command
    # errors ten times larger), the better kept
    best = None
    for scale in scales:
        x0 = start.to_vector()
        x0[3:9] += math.log(scale)
        if not keep_offsets:
            x0[10:] = 0.0
        res = minimize(nll, x0, method="L-BFGS-B", options={"maxiter": 1000})
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    return MotionNoise.from_vector(best.x)


def _motion_loglik_diag(
    f: ScanFeatures, noise: MotionNoise, gaps: FloatArray, out: FloatArray
) -> None:
    """log p(m_k | Delta = gaps[k]) for each gap k (its own candidate) -> out [G, 1]."""
    _motion_loglik(
        np.ascontiguousarray(f.motion),
        np.ascontiguousarray(f.information),
        f.v,
        f.omega,
        f.standing,
        np.ascontiguousarray(gaps),
        noise.arrays(),
        True,
        0.0,
        out,
    )


#: fewest standing gaps (and changed points in them) to fit the world-change rate
MIN_STANDING_GAPS = 50


def _fit_change(f: ScanFeatures, gaps: FloatArray) -> ChangeModel | None:
    """Maximum likelihood of :class:`ChangeModel` on the standing gaps of known length;
    None when the calibration log has too few of them (its robot never stood still)."""
    big, assoc = _change_terms(f)
    still = f.standing & (assoc > 0)
    if still.sum() < MIN_STANDING_GAPS or big[still].sum() < 10:
        return None
    big, assoc, gaps = big[still], assoc[still], gaps[still]

    def nll(p: FloatArray) -> float:
        val = -float(np.sum(_change_loglik(big, assoc, ChangeModel.from_vector(p), gaps)))
        return val if math.isfinite(val) else 1e300

    share = float(big.sum() / assoc.sum())
    start = np.array(
        [math.log(max(share / float(np.mean(gaps)), 1e-6)), math.log(max(share / 10, 1e-6))]
    )
    res = minimize(
        nll, start, method="Nelder-Mead", options={"maxiter": 2000, "xatol": 1e-6, "fatol": 1e-6}
    )
    return ChangeModel.from_vector(res.x)


class ScanChangeCalibrator:
    """Calibration of the scan-change model (scikit-learn style; module docstring).

    Parameters
    ----------
    use_change : bool
        Use the world-change term (2); False: self-motion only.
    jitter_sd : float
        s_j, the spread of log gap lengths about the mean gap (frames "nearly evenly
        spaced"; the real frames nearest an even grid of a 20 Hz log are within 30 %).
    n_frames : int
        Frames per calibration window (the N of the estimates it is meant for).
    window_lengths_s : tuple of float
        Lengths of the calibration windows.
    scale_m, change_threshold_m : float
        Scan-matching settings (:func:`scan_features`).
    max_windows : int
        Most calibration windows of each length per recording (spread evenly over it).
    seed : int
        Seed of the subsample of gaps the maximum-likelihood fits use.

    Attributes
    ----------
    calibration_ : ScanChangeCalibration
    """

    def __init__(
        self,
        use_change: bool = True,
        jitter_sd: float = 0.25,
        n_frames: int = 60,
        window_lengths_s: tuple[float, ...] = WINDOW_LENGTHS_S,
        scale_m: float = 0.05,
        change_threshold_m: float = 0.2,
        max_windows: int = 30,
        seed: int = 0,
    ) -> None:
        self.use_change = use_change
        self.jitter_sd = jitter_sd
        self.n_frames = n_frames
        self.window_lengths_s = window_lengths_s
        self.scale_m = scale_m
        self.change_threshold_m = change_threshold_m
        self.max_windows = max_windows
        self.seed = seed

    def _windows(
        self,
        recordings: Sequence[tuple[FloatArray, FloatArray, FloatArray]],
        geometry: BeamGeometry,
    ) -> _GapData:
        feats, true_gaps, runs, lengths = [], [], [], []
        for r, (frames, t, commands) in enumerate(recordings):
            dt = float(np.median(np.diff(t)))
            for length in self.window_lengths_s:
                span = round(length / dt)
                if span < 2 or span >= t.size:
                    continue
                # overlapping by half: twice the windows of the long lengths for kappa
                starts = list(range(0, t.size - span, max(1, span // 2)))
                if len(starts) > self.max_windows:
                    # evenly over the run
                    grid = np.linspace(0, t.size - 1 - span, self.max_windows)
                    starts = [int(v) for v in np.rint(grid)]
                for lo in starts:
                    idx = lo + nearest_frames(span + 1, self.n_frames)
                    feats.append(
                        scan_features(
                            frames[idx], commands[idx], geometry,
                            scale_m=self.scale_m, change_threshold_m=self.change_threshold_m,
                        )
                    )  # fmt: skip
                    true_gaps.append(np.diff(t[idx]))
                    runs.append(r)
                    lengths.append(length)
        if not feats:
            raise ValueError("the recordings are too short for any calibration window")
        return _GapData(feats, true_gaps, np.array(runs, dtype=np.intp), np.array(lengths))

    def _fit_models(
        self, data: _GapData, which: NDArray[np.bool_], start: MotionNoise | None = None
    ) -> tuple[MotionNoise, ChangeModel | None]:
        idx = np.flatnonzero(which)
        f = _stack([data.features[i] for i in idx])
        gaps = np.concatenate([data.true_gaps[i] for i in idx])
        rng = np.random.default_rng(self.seed)
        if gaps.size > MAX_FIT_GAPS:
            pick = np.sort(rng.choice(gaps.size, MAX_FIT_GAPS, replace=False))
            f, gaps = _subset(f, pick), gaps[pick]
        if start is None:
            noise = _fit_motion_noise(f, gaps, MotionNoise())
        else:
            noise = _fit_motion_noise(f, gaps, start, scales=(1.0,), keep_offsets=True)
        change = _fit_change(f, gaps) if self.use_change else None
        return noise, change

    def fit(
        self,
        recordings: Sequence[tuple[ArrayLike, ArrayLike, ArrayLike]],
        geometry: BeamGeometry,
    ) -> ScanChangeCalibrator:
        """Fit on recordings ``(frames [N, M], timestamps [N], commands [N, 2])``."""
        if not isinstance(geometry, BeamGeometry):
            raise TypeError("'geometry' must be a BeamGeometry (BeamGeometry.from_angles(...))")
        if len(recordings) == 0:
            raise ValueError("'recordings' must hold at least one (frames, timestamps, commands)")
        recs = []
        for r, (frames, timestamps, commands) in enumerate(recordings):
            y = np.asarray(frames, dtype=np.float64)
            t = np.asarray(timestamps, dtype=np.float64)
            if y.ndim != 2 or y.shape[1] != geometry.n_beams or t.shape != (y.shape[0],):
                raise ValueError(
                    f"recordings[{r}]: frames must be [N, {geometry.n_beams}] with one timestamp per frame"
                )
            if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
                raise ValueError(
                    f"recordings[{r}]: timestamps must be finite and strictly increasing"
                )
            recs.append((y, t, as_commands(commands, y.shape[0], f"recordings[{r}] commands")))
        self.calibration_ = self._fit_windows(self._windows(recs, geometry), geometry)
        return self

    def _fit_windows(self, data: _GapData, geometry: BeamGeometry) -> ScanChangeCalibration:
        """The models, and kappa from the leave-one-run-out estimates of the windows."""
        noise, change = self._fit_models(data, np.ones(data.runs.size, dtype=bool))
        all_gaps = np.concatenate(data.true_gaps)
        cal = ScanChangeCalibration(
            geometry=geometry,
            motion_noise=noise,
            change=change,
            jitter_sd=float(self.jitter_sd),
            kappa_window_s=[],
            kappa=[],
            gap_range_s=(float(all_gaps.min()), float(all_gaps.max())),
            scale_m=float(self.scale_m),
            change_threshold_m=float(self.change_threshold_m),
            n_frames=int(self.n_frames),
        )
        # leave one run out: each window estimated by models fitted without its run
        z = np.full(data.runs.size, np.nan)
        held: dict[int, ScanChangeCalibration] = {}
        for r in np.unique(data.runs):
            others = data.runs != r
            if not others.any():
                held[int(r)] = cal
                continue
            n_r, c_r = self._fit_models(data, others, start=noise)
            held[int(r)] = replace(cal, motion_noise=n_r, change=c_r)
        err = np.full(data.runs.size, np.nan)  # log(tau_hat / tau)
        sds = np.full(data.runs.size, np.nan)  # sd of log tau under the posterior
        for i, feats in enumerate(data.features):
            est = _estimate(feats, held[int(data.runs[i])], parse_prior("uniform"), kappa=1.0)
            err[i] = math.log(est.map) - math.log(float(data.true_gaps[i].sum()))
            sds[i] = _log_sd(est)
        diag: dict[str, Any] = {}
        for length in self.window_lengths_s:
            sel = (data.lengths == length) & np.isfinite(err) & (sds > 0)
            if sel.sum() < 3:
                continue
            e, sd, runs = err[sel], sds[sel], data.runs[sel]
            # the mean error (trimmed: a failed match should not set it), its standard
            # error from the runs' own means, and the spread about it in units of the
            # posterior sd
            bias = _trimmed_mean(e)
            run_means = np.array([_trimmed_mean(e[runs == r]) for r in np.unique(runs)])
            bias_se = (
                float(np.std(run_means, ddof=1) / math.sqrt(run_means.size))
                if run_means.size > 1
                else abs(bias)
            )
            z = (e - bias) / sd
            floor = MIN_KAPPA if sel.sum() >= MIN_WINDOWS_TO_NARROW else 1.0
            cal.kappa_window_s.append(float(length))
            cal.kappa.append(max(floor, (float(np.quantile(np.abs(z), 0.95)) / 1.96) ** 2))
            cal.log_bias.append(bias)
            cal.log_bias_se.append(bias_se)
            regimes = np.array(
                [movement_regime(data.features[i]) for i in np.flatnonzero(data.lengths == length)]
            )
            cal.regime_min.append([float(v) for v in regimes.min(axis=0)])
            cal.regime_max.append([float(v) for v in regimes.max(axis=0)])
            diag[f"{length:g}"] = {
                "n_windows": int(sel.sum()),
                "n_runs": int(run_means.size),
                "mean_log_error": float(np.mean(e)),
                "trimmed_mean_log_error": bias,
                "trimmed_mean_log_error_se": bias_se,
                "mean_posterior_log_sd": float(np.mean(sd)),
                "coverage95_unstretched": float(np.mean(np.abs(e / sd) < 1.96)),
            }
        cal.diagnostics = diag
        return cal


def _trimmed_mean(e: FloatArray) -> float:
    """Mean of ``e`` without the ``TRIM`` share at each end (of two values, whose
    quantiles exclude both: their mean)."""
    lo, hi = np.quantile(e, [TRIM, 1.0 - TRIM])
    kept = e[(e >= lo) & (e <= hi)]
    return float(np.mean(kept if kept.size else e))


def calibrate_scan_change(
    recordings: Sequence[tuple[ArrayLike, ArrayLike, ArrayLike]],
    geometry: BeamGeometry,
    **params: Any,
) -> ScanChangeCalibration:
    """:class:`ScanChangeCalibrator` ``(**params).fit(recordings, geometry).calibration_``."""
    return ScanChangeCalibrator(**params).fit(recordings, geometry).calibration_


#: a single calibration log is cut into at most this many parts of at least
#: MIN_PART_S, so that the spread is measured on held-out parts (leave one part out)
MAX_PARTS = 4
MIN_PART_S = 60.0


def fit_efference_copy(
    frames: ArrayLike,
    timestamps: ArrayLike,
    commands: ArrayLike,
    lidar: tuple[float, float, float],
    **params: Any,
) -> ScanChangeCalibration:
    """The scan-change model of one LIDAR log with its velocity commands.

    The log is cut into up to ``MAX_PARTS`` consecutive parts of at least
    ``MIN_PART_S`` seconds, taken as the runs of :class:`ScanChangeCalibrator`, so that
    its spread (kappa) and bias are measured on parts no fit saw; a log shorter than
    two parts is measured in-sample (too narrow in new runs: calibrate on longer logs).

    Parameters
    ----------
    frames : array [N, M]
        Ranges (m) of the M beams, NaN = missing.
    timestamps : array [N]
    commands : array [N, 2]
        Linear (m/s) and angular (rad/s) command at each frame.
    lidar : (float, float, float)
        (angle_min, angle_max, range_max) of the beams.
    **params
        Passed to :class:`ScanChangeCalibrator`.
    """
    y = np.asarray(frames, dtype=np.float64)
    t = np.asarray(timestamps, dtype=np.float64)
    if y.ndim != 2 or t.shape != (y.shape[0],):
        raise ValueError("frames must be [N, M] with one timestamp per frame")
    c = as_commands(commands, y.shape[0])
    try:
        a_min, a_max, r_max = (float(v) for v in lidar)
    except (TypeError, ValueError):
        raise ValueError("'lidar' must be (angle_min, angle_max, range_max)") from None
    if y.shape[1] < 3 or not a_max > a_min:
        raise ValueError("the efference-copy model needs >= 3 beams and angle_max > angle_min")
    geometry = BeamGeometry(a_min, (a_max - a_min) / (y.shape[1] - 1), y.shape[1], r_max)
    duration = float(t[-1] - t[0])
    parts = int(max(1, min(MAX_PARTS, duration // MIN_PART_S)))
    edges = np.searchsorted(t, t[0] + duration * np.arange(parts + 1) / parts)
    edges[-1] = t.size
    runs = [(y[a:b], t[a:b], c[a:b]) for a, b in itertools.pairwise(edges.tolist())]
    return ScanChangeCalibrator(**params).fit(runs, geometry).calibration_


def _density_log_sd(taus: FloatArray, dens: FloatArray) -> float:
    """sd of log tau under a density of tau on a grid."""
    x = np.log(taus)
    p = dens * taus
    mass = float(np.trapezoid(p, x))
    if not mass > 0:
        return 0.0
    p = p / mass
    m = float(np.trapezoid(x * p, x))
    return math.sqrt(max(float(np.trapezoid((x - m) ** 2 * p, x)), 0.0))


def _log_sd(est: ElapsedTimeEstimate) -> float:
    """sd of log tau under the estimate's posterior."""
    x = np.log(est.grid)
    p = est.posterior * est.grid
    mass = np.trapezoid(p, x)
    if not mass > 0:
        return 0.0
    p = p / mass
    m = float(np.trapezoid(x * p, x))
    return math.sqrt(max(float(np.trapezoid((x - m) ** 2 * p, x)), 0.0))


# ----------------------------------------------------------------------------- estimation
def _estimate(
    features: ScanFeatures, cal: ScanChangeCalibration, prior: Any, kappa: float | None
) -> ElapsedTimeEstimate:
    n_gaps = features.n_gaps
    lo = cal.gap_range_s[0] / 30.0
    hi = cal.gap_range_s[1] * 30.0
    grid = _gap_grid(lo, hi)
    # a pilot with the full model, then the command terms of the covariance held at the
    # pilot's mean gap (module doc, 5): twice, the second from the first's result
    variance_gap = 0.0
    for _ in range(1 + VARIANCE_PASSES):
        ll = gap_log_likelihood(features, cal.motion_noise, cal.change, grid, variance_gap)
        post = _latent_gap_posterior(ll, grid, cal.jitter_sd)
        taus, dens = _tau_density(post, prior, n_gaps)
        variance_gap = float(taus[int(np.argmax(dens * taus))]) / n_gaps
    # the mode before stretching picks kappa's window length
    pilot = float(taus[int(np.argmax(dens * taus))])
    if kappa is None:
        # the held-out windows' mean error at this length is taken out, and its standard
        # error added to the variance (module doc, 4)
        bias = cal.log_bias_at(pilot)
        sd_log = _density_log_sd(taus, dens)
        k = cal.kappa_at(pilot)
        spread = cal.log_bias_se_at(pilot) ** 2
        outside = not cal.inside_regime(features, pilot)
        if outside:
            # not validated here: no narrowing, and the bias counts as unknown too
            k = max(k, 1.0)
            spread += bias**2
        if sd_log > 0:
            k += spread / sd_log**2
        taus = taus * math.exp(-bias)
        dens = dens * math.exp(bias)
    else:
        k, outside = kappa, False
    mode, mean, sd, ci, g, d = _summary(taus, dens, k)
    w = post.log_evidence
    top = int(np.argmax(w))
    at_boundary = top in (0, w.size - 1) or not (ci[0] > n_gaps * lo and ci[1] < n_gaps * hi)
    if float(np.max(w) - np.min(w)) < UNINFORMATIVE_LOG_EVIDENCE:
        # the frames say nothing about time (the robot stood still throughout, and the
        # calibration never saw it stand: no world-change term): the posterior is the
        # prior, and the interval the whole search range, flagged as at its edge
        first, last = float(n_gaps * post.mean_gap[0]), float(n_gaps * post.mean_gap[-1])
        ci = (min(first, ci[0]), max(last, ci[1]))
        at_boundary = True
    return ElapsedTimeEstimate(
        map=mode,
        mean=mean,
        sd=sd,
        interval95=ci,
        grid=g,
        posterior=d,
        sensors=np.arange(cal.geometry.n_beams),
        crb_sd=float("nan"),
        n_frames=n_gaps + 1,
        prior=getattr(prior, "name", "uniform"),
        at_boundary=bool(at_boundary),
        inflation=float(k),
        outside_calibration=outside,
    )


def estimate_from_features(
    features: ScanFeatures, calibration: ScanChangeCalibration, prior: PriorLike = "uniform"
) -> ElapsedTimeEstimate:
    """:func:`estimate_elapsed_time_from_scans` from features already computed with the
    calibration's scan-matching settings (:func:`scan_features`)."""
    return _estimate(features, calibration, parse_prior(prior), kappa=None)


def estimate_elapsed_time_from_scans(
    frames: ArrayLike,
    commands: ArrayLike,
    calibration: ScanChangeCalibration,
    prior: PriorLike = "uniform",
) -> ElapsedTimeEstimate:
    """Posterior over the time spanned by LIDAR ``frames`` given the robot's ``commands``.

    No timestamps and no frame rate are used: time is read off how far the scans moved
    for the motion the commands ask for, and how much of the world changed.

    Parameters
    ----------
    frames : array [N, M]
        N >= 3 scans (ranges in metres, NaN = missing) of the calibration's M beams,
        nearly evenly spaced in time (e.g. the real frames nearest an even grid,
        :func:`~chronoception.perception.nearest_frames`).
    commands : array [N, 2]
        The velocity command (linear m/s, angular rad/s) in effect at each frame.
    calibration : ScanChangeCalibration
    prior : str or prior object
        As :func:`~chronoception.perception.estimate_elapsed_time`.

    Returns
    -------
    ElapsedTimeEstimate
        ``inflation`` is kappa; ``crb_sd`` is NaN (no Cramer-Rao bound for this model);
        ``sensors`` are all beams.
    """
    if not isinstance(calibration, ScanChangeCalibration):
        raise TypeError(
            f"'calibration' must be a ScanChangeCalibration, got {type(calibration).__name__}"
        )
    y = np.asarray(frames, dtype=np.float64)
    if y.ndim != 2 or y.shape[1] != calibration.geometry.n_beams:
        raise ValueError(
            f"frames must be [N, {calibration.geometry.n_beams}] (the calibration's beams), got {y.shape}"
        )
    feats = scan_features(
        y, commands, calibration.geometry,
        scale_m=calibration.scale_m, change_threshold_m=calibration.change_threshold_m,
    )  # fmt: skip
    return _estimate(feats, calibration, parse_prior(prior), kappa=None)

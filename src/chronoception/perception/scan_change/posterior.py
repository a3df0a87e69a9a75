"""Estimation with the scan-change model: each gap's length integrated out given the
mean gap, the posterior of tau and its honest spread (package docstring, 3-5)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ...arrays import FloatArray
from ..estimation import ElapsedTimeEstimate, PriorLike, parse_prior
from ..scan_matching import BeamGeometry
from .likelihood import GapLikelihood, latent_gap_moments
from .model import (
    GRID_PER_DECADE,
    MIN_KAPPA,
    UNINFORMATIVE_LOG_EVIDENCE,
    VARIANCE_PASSES,
    ScanChangeCalibration,
    ScanFeatures,
    between_world_bias_sd,
    scan_features,
)

__all__ = [
    "estimate_elapsed_time_from_scans",
    "estimate_from_features",
    "estimates_from_features",
    "window_features",
]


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
    """Integrate every gap's length out given the mean gap (package doc, 3;
    :func:`.likelihood.latent_gap_moments`)."""
    return _Posterior(*latent_gap_moments(gap_ll, grid, jitter_sd))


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
    stretched by sqrt(kappa) about its mode (package doc, 4; kappa < 1 narrows it)."""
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


# ----------------------------------------------------------------------------- estimation
@dataclass(frozen=True)
class _WindowPosterior:
    """A window's posterior of tau before its calibrated spread (the passes of
    :func:`_window_posterior`), with what the interval needs of the window."""

    features: ScanFeatures
    taus: FloatArray
    dens: FloatArray
    post: _Posterior
    pilot: float  # the mode before stretching: it picks kappa's window length
    lo: float  # the gap grid's ends
    hi: float


def _window_posterior(
    features: ScanFeatures, cal: ScanChangeCalibration, prior: Any
) -> _WindowPosterior:
    n_gaps = features.n_gaps
    lo = cal.gap_range_s[0] / 30.0
    hi = cal.gap_range_s[1] * 30.0
    grid = _gap_grid(lo, hi)
    # a pilot with the full model, then the command terms of the covariance held at the
    # pilot's mean gap (package doc, 5): twice, the second from the first's result
    variance_gap = 0.0
    gap_ll = GapLikelihood(features, cal.motion_noise, cal.change, grid)
    for _ in range(1 + VARIANCE_PASSES):
        ll = gap_ll(variance_gap)
        post = _latent_gap_posterior(ll, grid, cal.jitter_sd)
        taus, dens = _tau_density(post, prior, n_gaps)
        variance_gap = float(taus[int(np.argmax(dens * taus))]) / n_gaps
    pilot = float(taus[int(np.argmax(dens * taus))])
    return _WindowPosterior(features, taus, dens, post, pilot, lo, hi)


def _estimate(
    features: ScanFeatures,
    cal: ScanChangeCalibration,
    prior: Any,
    kappa: float | None,
    narrow: bool = False,
) -> ElapsedTimeEstimate:
    _check_narrow(narrow)
    return _interval(_window_posterior(features, cal, prior), cal, prior, kappa, narrow)


def _check_narrow(narrow: Any) -> None:
    if not isinstance(narrow, bool):
        raise TypeError(f"'narrow' must be True or False, got {narrow!r}")


def _interval(
    wp: _WindowPosterior,
    cal: ScanChangeCalibration,
    prior: Any,
    kappa: float | None,
    narrow: bool,
) -> ElapsedTimeEstimate:
    """The estimate from a window's posterior: its calibrated spread (kappa None) or
    ``kappa`` itself, the 95 % interval and the flags."""
    features, taus, dens, post, pilot = wp.features, wp.taus, wp.dens, wp.post, wp.pilot
    n_gaps, lo, hi = features.n_gaps, wp.lo, wp.hi
    if kappa is None:
        # the held-out windows' mean error at this length is taken out, and its standard
        # error added to the variance (package doc, 4)
        bias = cal.log_bias_at(pilot)
        sd_log = _density_log_sd(taus, dens)
        k = cal.kappa_at(pilot)
        if not narrow:
            # a posterior wider at home than its errors is not narrowed (package doc, 4)
            k = max(k, 1.0)
        spread = cal.log_bias_se_at(pilot) ** 2
        outside = not cal.inside_regime(features, pilot)
        if outside:
            # not validated here: no narrowing, and the bias counts as unknown: the
            # correction made at home, and how much the bias varied across our worlds
            k = max(k, 1.0)
            spread += bias**2 + between_world_bias_sd(pilot) ** 2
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
    features: ScanFeatures,
    calibration: ScanChangeCalibration,
    prior: PriorLike = "uniform",
    *,
    narrow: bool = False,
) -> ElapsedTimeEstimate:
    """:func:`estimate_elapsed_time_from_scans` from features already computed with the
    calibration's scan-matching settings (:func:`scan_features`)."""
    return _estimate(features, calibration, parse_prior(prior), kappa=None, narrow=narrow)


def estimates_from_features(
    features: ScanFeatures,
    calibration: ScanChangeCalibration,
    prior: PriorLike = "uniform",
    *,
    narrow: Sequence[bool] = (False, True),
) -> tuple[ElapsedTimeEstimate, ...]:
    """:func:`estimate_from_features` once for each entry of ``narrow``, from one
    posterior (each the same as its own call; the posterior, not the interval, is the
    work)."""
    if isinstance(narrow, bool) or not isinstance(narrow, Sequence):
        raise TypeError(f"'narrow' must be a sequence of True / False, got {narrow!r}")
    for n in narrow:
        _check_narrow(n)
    pri = parse_prior(prior)
    wp = _window_posterior(features, calibration, pri)
    return tuple(_interval(wp, calibration, pri, None, n) for n in narrow)


def estimate_elapsed_time_from_scans(
    frames: ArrayLike,
    commands: ArrayLike,
    calibration: ScanChangeCalibration,
    prior: PriorLike = "uniform",
    *,
    narrow: bool = False,
    range_max: float | None = None,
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
    narrow : bool
        Let the calibration's kappa below 1 narrow the posterior (default False).  It is
        right in the calibration's own world, and too narrow where the world differs
        (measured: ``perception-benchmark``, README).
    range_max : float, optional
        The range limit (m) of the LIDAR that took ``frames``: readings at or beyond it
        are misses.  None: the calibration's.  Give it when the frames' LIDAR reports a
        different limit (a ROS ``LaserScan``'s ``range_max``): a LIDAR that reports its
        misses as its maximum range would otherwise show a ring of points that moves
        with the robot, and the scans would seem to move less than they did (measured:
        a 5 m LIDAR judged with a 12 m calibration's limit, -5 % at 2-5 s).

    Returns
    -------
    ElapsedTimeEstimate
        ``inflation`` is kappa; ``crb_sd`` is NaN (no Cramer-Rao bound for this model);
        ``sensors`` are all beams.
    """
    feats = window_features(frames, commands, calibration, range_max)
    return _estimate(feats, calibration, parse_prior(prior), kappa=None, narrow=narrow)


def window_features(
    frames: ArrayLike,
    commands: ArrayLike,
    calibration: ScanChangeCalibration,
    range_max: float | None = None,
) -> ScanFeatures:
    """The scan-matching features of a window for ``calibration``, its inputs checked as
    :func:`estimate_elapsed_time_from_scans` checks them: matched once, a window then
    gives several intervals (:func:`estimates_from_features`, e.g. with and without
    ``narrow``).

    Parameters
    ----------
    frames, commands, calibration, range_max
        As :func:`estimate_elapsed_time_from_scans`.

    Returns
    -------
    ScanFeatures

    Raises
    ------
    TypeError
        If ``calibration`` is not a :class:`ScanChangeCalibration`.
    ValueError
        If the frames do not have the calibration's beams, are fewer than 3, or hold no
        return.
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
    geometry = frames_geometry(calibration, range_max)
    feats = scan_features(
        y, commands, geometry,
        scale_m=calibration.scale_m, change_threshold_m=calibration.change_threshold_m,
    )  # fmt: skip
    # a return as the scan matcher counts one; with none the posterior is the prior's
    with np.errstate(invalid="ignore"):
        if not np.any((y > 0.0) & (y < geometry.range_max)):
            raise ValueError(
                "no reading of the frames is a return (each is NaN, <= 0 or at least the "
                f"LIDAR's range_max, {geometry.range_max:g} m): they say nothing about the time"
            )
    return feats


def frames_geometry(calibration: ScanChangeCalibration, range_max: float | None) -> BeamGeometry:
    """The calibration's beams with the range limit of the LIDAR that took the frames
    (``range_max``; None: the calibration's own)."""
    if range_max is None:
        return calibration.geometry
    if isinstance(range_max, bool) or not (isinstance(range_max, (int, float)) and range_max > 0):
        raise ValueError(f"'range_max' must be a positive number of metres, got {range_max!r}")
    return replace(calibration.geometry, range_max=float(range_max))

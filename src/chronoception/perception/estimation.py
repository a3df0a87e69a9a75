"""Estimating elapsed time: the posterior over tau given frames without timestamps.

Bayes' rule (paper eq. (1), label eq:bayesian), p(tau | O) ~ p(O | tau) p(tau),
with p(O | tau) the GP likelihood of the N frames at spacing Delta = tau / (N - 1)
(paper eq. (2)).  Under the uniform prior (the paper's Assumption 1) the MAP is
the maximum-likelihood duration.  The posterior is evaluated on an adaptive
grid: a coarse log-spaced pass over a wide range, then a fine log-spaced pass
over the region that holds the mass.  The Cramer-Rao sd comes from the exact
expected Fisher information of the state-space model (:func:`.likelihood.spacing_information`).

The 95 % interval is the central (equal-tailed) posterior interval, extended to
the MAP when the MAP falls outside it.  That happens when the posterior is a
narrow peak beside a broad plateau (a few frames, or dependent sensors whose
likelihood levels off at long durations): the peak holds the mode but under
2.5 % of the mass.  Extending the central interval, rather than reporting a
highest-posterior-density set, keeps what the interval means everywhere else: it
is unchanged whenever it already holds the MAP (so its coverage on data the model
fits is that of the central interval), it does not depend on measuring tau in
seconds or in log seconds (an HPD set does), and it is one interval where an
HPD set of a bimodal posterior is two.  Its mass is then above 95 %.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray, IntArray
from .calibration import Calibration
from .kernels import StateSpaceKernel
from .likelihood import as_frames, loglik_matrix, spacing_information
from .spacing import warn_if_uneven

__all__ = [
    "ElapsedTimeEstimate",
    "GaussianPrior",
    "LogUniformPrior",
    "PosteriorSummary",
    "TabulatedPrior",
    "UniformPrior",
    "estimate_elapsed_time",
    "fisher_information",
    "parse_prior",
]

#: coarse and fine grid sizes (candidates); the fine pass spans the region within
#: ``_REFINE_NATS`` of the coarse maximum
_COARSE = 40
_FINE = 56
_REFINE_NATS = 25.0
#: the default search range in units of lambda * Delta (per frame gap)
_U_MIN = 1e-4
_U_MAX = 30.0
#: the edge zones of a search range: its outermost 1/39 in log tau at either end (one
#: coarse grid step of the default estimate)
_EDGE_FRACTION = 1.0 / (_COARSE - 1)
#: a posterior with this much mass in an edge zone is cut by the search range (a fifth of
#: the 2.5 % the 95 % interval leaves out at each end)
_EDGE_MASS = 0.005


# ----------------------------------------------------------------------------- priors
@dataclass(frozen=True)
class UniformPrior:
    """Flat in tau over the search range: the MAP is the maximum-likelihood duration."""

    name = "uniform"

    def log_density(self, tau: FloatArray) -> FloatArray:
        return np.zeros_like(tau)


@dataclass(frozen=True)
class LogUniformPrior:
    """p(tau) ~ 1 / tau: scale-free ignorance about the duration."""

    name = "log-uniform"

    def log_density(self, tau: FloatArray) -> FloatArray:
        return -np.log(tau)


@dataclass(frozen=True)
class GaussianPrior:
    """A Gaussian prior on tau (e.g. the durations a task usually has)."""

    mean_s: float
    sd_s: float
    name = "gaussian"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mean_s) and math.isfinite(self.sd_s) and self.sd_s > 0):
            raise ValueError(
                f"Gaussian prior needs a finite mean and sd > 0, got {self.mean_s}, {self.sd_s}"
            )

    def log_density(self, tau: FloatArray) -> FloatArray:
        return -0.5 * ((tau - self.mean_s) / self.sd_s) ** 2


@dataclass(frozen=True)
class TabulatedPrior:
    """A prior given as density values at points tau_s (linear interpolation, 0 outside)."""

    tau_s: FloatArray
    density: FloatArray
    name = "tabulated"

    def __post_init__(self) -> None:
        t = np.asarray(self.tau_s, dtype=np.float64)
        d = np.asarray(self.density, dtype=np.float64)
        if t.ndim != 1 or d.shape != t.shape or t.size < 2:
            raise ValueError(
                "a tabulated prior needs 1-D 'tau_s' and 'density' of equal length >= 2"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(d))) or np.any(np.diff(t) <= 0):
            raise ValueError(
                "a tabulated prior needs finite, strictly increasing 'tau_s' and finite 'density'"
            )
        if np.any(d < 0) or not np.any(d > 0):
            raise ValueError("a tabulated prior's 'density' must be >= 0 and not all zero")
        object.__setattr__(self, "tau_s", t)
        object.__setattr__(self, "density", d)

    def log_density(self, tau: FloatArray) -> FloatArray:
        with np.errstate(divide="ignore"):
            return np.log(np.interp(tau, self.tau_s, self.density, left=0.0, right=0.0))


Prior = UniformPrior | LogUniformPrior | GaussianPrior | TabulatedPrior


@dataclass(frozen=True)
class _CallablePrior:
    func: Callable[[FloatArray], FloatArray]
    name = "callable"

    def log_density(self, tau: FloatArray) -> FloatArray:
        dens = np.asarray(self.func(tau), dtype=np.float64)
        if dens.shape != tau.shape or np.any(~np.isfinite(dens)) or np.any(dens < 0):
            raise ValueError("a prior function must return finite densities >= 0, one per tau")
        with np.errstate(divide="ignore"):
            return np.log(dens)


PriorLike = (
    Prior | _CallablePrior | str | tuple[ArrayLike, ArrayLike] | Callable[[FloatArray], FloatArray]
)


def parse_prior(prior: PriorLike) -> Prior | _CallablePrior:
    """Accept ``"uniform"``, ``"log-uniform"``, ``"gaussian:MEAN,SD"``, a prior object,
    a ``(tau_s, density)`` pair, or a function of tau returning densities."""
    if isinstance(
        prior, UniformPrior | LogUniformPrior | GaussianPrior | TabulatedPrior | _CallablePrior
    ):
        return prior
    if isinstance(prior, str):
        text = prior.strip().lower()
        if text in ("uniform", "flat"):
            return UniformPrior()
        if text in ("log-uniform", "loguniform", "jeffreys"):
            return LogUniformPrior()
        if text.startswith("gaussian"):
            try:
                _, args = text.split(":", 1)
                mean_s, sd_s = (float(v) for v in args.split(","))
            except ValueError:
                raise ValueError(
                    "a Gaussian prior is written 'gaussian:MEAN,SD' (seconds), e.g. 'gaussian:5,2'"
                ) from None
            return GaussianPrior(mean_s, sd_s)
        raise ValueError(
            f"unknown prior {prior!r} (expected uniform, log-uniform or gaussian:MEAN,SD)"
        )
    if isinstance(prior, tuple) and len(prior) == 2:
        return TabulatedPrior(
            np.asarray(prior[0], dtype=np.float64), np.asarray(prior[1], dtype=np.float64)
        )
    if callable(prior):
        return _CallablePrior(prior)
    raise TypeError(
        f"'prior' must be a name, a prior object, a (tau_s, density) pair or a function, got {type(prior).__name__}"
    )


# ----------------------------------------------------------------------------- result
@dataclass(frozen=True)
class PosteriorSummary:
    """A posterior over elapsed time on a grid and its summary (what
    :class:`ElapsedTimeEstimate` and the tracker's :class:`~.streaming.TrackerUpdate` share).

    Attributes
    ----------
    map : float
        Posterior mode in seconds (= the maximum-likelihood duration under the uniform prior).
    mean, sd : float
        Posterior mean and standard deviation (s).
    interval95 : tuple of float
        The central 95 % posterior interval (s), extended to the MAP when the MAP
        lies outside it (a narrow peak beside a broad plateau; the interval then
        holds more than 95 % of the mass): the MAP is always inside.
    grid : ndarray
        The tau values (s) the posterior was evaluated at (fine pass).
    posterior : ndarray
        Posterior density on ``grid`` (integrates to 1 by the trapezoid rule).
    """

    map: float
    mean: float
    sd: float
    interval95: tuple[float, float]
    grid: FloatArray
    posterior: FloatArray


@dataclass(frozen=True)
class ElapsedTimeEstimate(PosteriorSummary):
    """Posterior over the elapsed time tau between the first and the last frame.

    Attributes
    ----------
    map, mean, sd, interval95, grid, posterior
        The posterior and its summary (see :class:`PosteriorSummary`).
    sensors : ndarray of int
        Sensors used (indices into the calibration's sensors).
    crb_sd : float
        Cramer-Rao sd at the MAP, 1 / sqrt(I(tau)), the best sd an unbiased
        estimator can have under the model with these sensors.
    n_frames : int
        Frames used.
    prior : str
        Name of the prior.
    at_boundary : bool
        True when the search range, not the frames, bounds the estimate: the MAP
        lies in an edge zone of the range (its outermost 1/39 in log tau), or an
        edge zone holds at least 0.5 % of the posterior mass, so that the interval
        runs into the range's end.  Widen ``tau_range``, or use more frames.
    inflation : float
        kappa, the sandwich factor applied for dependent sensors (1 = treated as
        independent).  With kappa > 1 the posterior is the robust (sandwich)
        approximation: Gaussian in log tau around the maximum-likelihood duration,
        kappa times wider than the likelihood's curvature says.  ``crb_sd`` is the
        independent-sensor bound.
    outside_calibration : bool
        True when the window's own movement lies outside what the calibration saw
        (the scan-change model: the robot's mean commanded speed and turn rate, and the
        share of the time it stood): the calibration's bias correction and spread are
        not validated there, so the interval is not narrowed below the posterior and
        is widened by the calibration's own bias; it may still not cover.  Always
        False for the GP model.
    """

    sensors: IntArray
    crb_sd: float
    n_frames: int
    prior: str
    at_boundary: bool
    inflation: float = 1.0
    outside_calibration: bool = False

    def to_dict(self, include_posterior: bool = True) -> dict[str, Any]:
        out: dict[str, Any] = {
            "map": self.map,
            "mean": self.mean,
            "sd": self.sd,
            "interval95": list(self.interval95),
            "sensors": [int(i) for i in self.sensors],
            "crb_sd": self.crb_sd if math.isfinite(self.crb_sd) else None,
            "n_frames": self.n_frames,
            "prior": self.prior,
            "at_boundary": self.at_boundary,
            "inflation": self.inflation,
            "outside_calibration": self.outside_calibration,
        }
        if include_posterior:
            out["grid"] = [float(v) for v in self.grid]
            out["posterior"] = [float(v) for v in self.posterior]
        return out


# ----------------------------------------------------------------------------- helpers
def fisher_information(
    observed: NDArray[np.bool_],
    kernel: StateSpaceKernel,
    tau: float,
    sensors: ArrayLike | None = None,
) -> FloatArray:
    """Expected Fisher information about tau of each sensor, I_i(tau) [M].

    ``observed`` [N, M] marks non-missing frames; Delta = tau / (N - 1) and
    I(tau) = I(Delta) / (N - 1)^2.
    """
    n, m = observed.shape
    idx = np.arange(m) if sensors is None else np.asarray(sensors, dtype=np.intp)
    info = spacing_information(observed[:, idx].T, kernel.select(idx), tau / (n - 1))
    scaled: FloatArray = info / (n - 1) ** 2
    return scaled


def _sensor_indices(sensors: ArrayLike, m: int) -> IntArray:
    """``sensors``, a 1-D array of integer indices of m sensors: sorted, each once."""
    given = np.asarray(sensors)
    # a float or bool is no index: 1.5 or True would be read as sensor [1]
    if given.ndim != 1 or (given.size and given.dtype.kind not in "iu"):
        raise TypeError(
            "'sensors' must be None, an int K, or a 1-D array of integer sensor indices, "
            f"got {sensors!r}"
        )
    chosen = np.unique(given.astype(np.intp))
    if chosen.size == 0 or chosen.min() < 0 or chosen.max() >= m:
        raise ValueError(f"'sensors' must be indices in 0..{m - 1}")
    return chosen


def _reference_rate(kernel: StateSpaceKernel, m: int) -> float:
    """A typical rate to scale the search range: the variance-weighted mean rate."""
    return kernel.reference_rate(m)


def _loglik_on(y: FloatArray, kernel: StateSpaceKernel, taus: FloatArray) -> FloatArray:
    n = y.shape[0]
    ll: FloatArray = loglik_matrix(y, kernel, taus / (n - 1)).sum(axis=1)
    return ll


def _parabola_peak(x: FloatArray, f: FloatArray) -> tuple[float, float]:
    """Curvature -f'' and vertex of the parabola through three points (x clipped to their span).

    Used to place the mode between grid points and to read the likelihood's curvature.
    """
    denom = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
    a = (x[2] * (f[1] - f[0]) + x[1] * (f[0] - f[2]) + x[0] * (f[2] - f[1])) / denom
    b = (x[2] ** 2 * (f[0] - f[1]) + x[1] ** 2 * (f[2] - f[0]) + x[0] ** 2 * (f[1] - f[2])) / denom
    if a >= 0:
        return 0.0, float(x[1])
    return float(-2.0 * a), float(np.clip(-b / (2 * a), x[0], x[2]))


def _summarise(
    grid: FloatArray, logpost: FloatArray
) -> tuple[float, float, float, tuple[float, float], FloatArray]:
    finite = np.isfinite(logpost)
    if not finite.any():
        raise ValueError("the prior gives zero density everywhere in the search range")
    top = int(np.argmax(np.where(finite, logpost, -np.inf)))
    dens = np.exp(np.where(finite, logpost - logpost[top], -np.inf))
    mass = np.trapezoid(dens, grid)
    dens = dens / mass
    # mode: parabola through the top three points in log tau
    mode = float(grid[top])
    if 0 < top < grid.size - 1 and np.all(finite[top - 1 : top + 2]):
        curvature, vertex = _parabola_peak(
            np.log(grid[top - 1 : top + 2]), logpost[top - 1 : top + 2]
        )
        if curvature > 0:
            mode = float(np.exp(vertex))
    mean = float(np.trapezoid(grid * dens, grid))
    var = float(np.trapezoid((grid - mean) ** 2 * dens, grid))
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(grid))])
    cdf /= cdf[-1]
    lo = float(np.interp(0.025, cdf, grid))
    hi = float(np.interp(0.975, cdf, grid))
    # the central interval, extended to the mode when a narrow peak holds under 2.5 % of
    # the mass (see the module docstring)
    lo, hi = min(lo, mode), max(hi, mode)
    return mode, mean, math.sqrt(max(var, 0.0)), (lo, hi), dens


def _touches_range(
    grid: FloatArray, dens: FloatArray, mode: float, low: float, high: float
) -> bool:
    """Whether the search range [low, high], not the data, bounds the posterior.

    True when the mode lies in an edge zone of the range (its outermost
    ``_EDGE_FRACTION`` in log tau) or an edge zone holds at least ``_EDGE_MASS`` of
    the posterior (``dens`` on ``grid``, normalised by the trapezoid rule).
    """
    zone = math.exp(_EDGE_FRACTION * math.log(high / low))
    low_edge, high_edge = low * zone, high / zone
    if mode <= low_edge or mode >= high_edge:
        return True
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(grid))])
    cdf /= cdf[-1]
    below = float(np.interp(low_edge, grid, cdf, left=0.0, right=1.0))
    above = 1.0 - float(np.interp(high_edge, grid, cdf, left=0.0, right=1.0))
    return max(below, above) >= _EDGE_MASS


def _sandwich_posterior(
    grid: FloatArray,
    loglik: FloatArray,
    kappa: float,
    prior: Prior | _CallablePrior,
    support: tuple[float, float],
) -> tuple[FloatArray, float, float, float, tuple[float, float], FloatArray]:
    """Posterior from the sandwich-corrected likelihood, Gaussian in log tau.

    The dependent-sensor likelihood is too sharp by kappa near its maximum, but its
    far tail is not a scaled copy: as tau grows the frames decorrelate and the
    likelihood levels off at the independent-frames value, so tempering the whole
    curve by 1/kappa would hand that plateau a large share of the mass.  The robust
    (sandwich) approximation keeps the maximum-likelihood duration and its observed
    curvature c in log tau, with variance kappa / c: L(tau) ~ exp(-(log tau - log
    tau_ML)^2 / (2 kappa / c)), times the prior.
    """
    top = int(np.argmax(loglik))
    x = np.log(grid)
    mode_ml = float(grid[top])
    curvature = 0.0
    if 0 < top < grid.size - 1:
        curvature, vertex = _parabola_peak(x[top - 1 : top + 2], loglik[top - 1 : top + 2])
        if curvature > 0:
            mode_ml = float(np.exp(vertex))
    if curvature <= 0:
        # no interior maximum: fall back to tempering the tabulated likelihood
        mode, mean, sd, ci, dens = _summarise(grid, loglik / kappa + prior.log_density(grid))
        return grid, mode, mean, sd, ci, dens
    s_log = math.sqrt(kappa / curvature)
    # +-7 sd in log tau, within the search range (the prior's support)
    low = max(support[0], mode_ml * math.exp(-min(7.0 * s_log, 700.0)))
    high = min(support[1], mode_ml * math.exp(min(7.0 * s_log, 700.0)))
    new_grid = np.geomspace(low, high, grid.size)
    logpost = -0.5 * ((np.log(new_grid) - math.log(mode_ml)) / s_log) ** 2 + prior.log_density(
        new_grid
    )
    mode, mean, sd, ci, dens = _summarise(new_grid, logpost)
    return new_grid, mode, mean, sd, ci, dens


# ----------------------------------------------------------------------------- API
def estimate_elapsed_time(
    frames: ArrayLike,
    calibration: Calibration,
    prior: PriorLike = "uniform",
    sensors: int | ArrayLike | None = None,
    *,
    tau_range: tuple[float, float] | None = None,
    dependence: str = "auto",
    commands: ArrayLike | None = None,
    range_max: float | None = None,
    narrow: bool = False,
) -> ElapsedTimeEstimate:
    """Posterior over the elapsed time spanned by ``frames`` (no timestamps used).

    The frames are assumed evenly spaced over [0, tau] (paper, Problem 1); pick
    them with :func:`~chronoception.perception.nearest_frames` from a fixed-rate
    recording.  They are centred with the *calibrated* means, not their own
    (which would absorb slow change and bias short intervals).

    Parameters
    ----------
    frames : array [N, M]
        N >= 3 frames of the calibration's M sensors, NaN = missing.
    calibration : Calibration
        From :func:`calibrate` (or :meth:`Calibration.from_kernel`).
    prior : str, prior object, (tau_s, density) pair or callable
        ``"uniform"`` (default; MAP = MLE as in the paper), ``"log-uniform"``,
        ``"gaussian:MEAN,SD"``/:class:`GaussianPrior`, a tabulated density or a function.
    sensors : int, array of int or None
        None: every included sensor.  K: the K sensors with the most Fisher
        information about tau at a first estimate (independent-sensor model).
        An array: exactly those sensors.
    tau_range : (float, float), optional
        Search range in seconds; default lambda * Delta in [1e-4, 30].
    dependence : {"auto", "independent"}
        ``"auto"``: when the calibration measured how dependent its sensors are
        (:mod:`.dependence`), temper the likelihood by the sandwich factor kappa
        and choose ``sensors=K`` greedily with redundancy in mind.
        ``"independent"``: the paper's independent-sensor model throughout.
    commands : array [N, 2], optional
        The robot's velocity command at each of the frames (linear m/s, angular
        rad/s): the estimate is then the scan-change model's with efference copy
        (:func:`.scan_change.estimate_elapsed_time_from_scans`, the calibration's
        ``scan_change``), the best recipe when a robot knows its commands.  Set-points
        carry no duration: still no clock.  ``sensors``, ``tau_range`` and
        ``dependence`` do not apply to it.
    range_max : float, optional
        With ``commands``: the range limit (m) of the LIDAR that took ``frames``, when
        it is not the calibration's (readings at or beyond it are misses; see
        :func:`.scan_change.estimate_elapsed_time_from_scans`).
    narrow : bool
        With ``commands``: let the calibration narrow the interval where its held-out
        windows erred less than the posterior said (default False).  Right when the
        robot runs in the world it was calibrated in, too narrow where the world
        differs (measured: ``perception-benchmark``'s ``scan-change-narrow`` rows beside
        the default's, README).

    Returns
    -------
    ElapsedTimeEstimate

    Warns
    -----
    UnevenSpacingWarning
        When the calibration log's frames were not evenly spaced in time
        (``calibration.frame_spacing``): frames from the same recorder break the
        assumption of evenly spaced frames.
    """
    if commands is not None:
        if not isinstance(calibration, Calibration):
            raise TypeError(
                f"'calibration' must be a Calibration, got {type(calibration).__name__}"
            )
        if calibration.scan_change is None:
            raise ValueError(
                "the calibration has no efference-copy model: calibrate on a log with "
                "commands and the LIDAR's beams (calibrate(..., commands=, lidar=)), or "
                "leave out commands"
            )
        if sensors is not None or tau_range is not None:
            raise ValueError("'sensors' and 'tau_range' do not apply with 'commands'")
        from .scan_change import estimate_elapsed_time_from_scans

        return estimate_elapsed_time_from_scans(
            frames,
            commands,
            calibration.scan_change,
            prior=prior,
            range_max=range_max,
            narrow=narrow,
        )
    if range_max is not None:
        raise ValueError("'range_max' applies with 'commands' only (the scan-change model)")
    if narrow is not False:
        raise ValueError("'narrow' applies with 'commands' only (the scan-change model)")
    est = _estimate(frames, calibration, prior, sensors, tau_range, dependence)
    warn_if_uneven(calibration.frame_spacing, "the calibration log's frames")
    return est


def _estimate(
    frames: ArrayLike,
    calibration: Calibration,
    prior: PriorLike,
    sensors: int | ArrayLike | None,
    tau_range: tuple[float, float] | None,
    dependence: str,
) -> ElapsedTimeEstimate:
    """:func:`estimate_elapsed_time` without the warnings (it calls itself for a pilot)."""
    if not isinstance(calibration, Calibration):
        raise TypeError(f"'calibration' must be a Calibration, got {type(calibration).__name__}")
    y = as_frames(frames, min_frames=3)
    n, m = y.shape
    if m != calibration.n_sensors:
        raise ValueError(
            f"frames have {m} sensors but the calibration is for {calibration.n_sensors}; "
            "use a calibration made from the same sensors"
        )
    pri = parse_prior(prior)
    if dependence not in ("auto", "independent"):
        raise ValueError(f"'dependence' must be 'auto' or 'independent', got {dependence!r}")
    windows = calibration.score_windows if dependence == "auto" else None
    usable = np.array(
        [i for i in calibration.included if np.count_nonzero(~np.isnan(y[:, i])) >= 2],
        dtype=np.intp,
    )
    if usable.size == 0:
        raise ValueError("no calibrated sensor has at least two observed frames in 'frames'")

    chosen: IntArray
    if sensors is None:
        chosen = usable
    elif isinstance(sensors, int | np.integer) and not isinstance(sensors, bool):
        if sensors < 1:
            raise ValueError(f"'sensors' must be >= 1, got {sensors}")
        chosen = usable
        if sensors < usable.size:
            pilot = _estimate(y, calibration, pri, usable, tau_range, dependence)
            if windows is not None:
                chosen = windows.select(usable, int(sensors), pilot.map)
            else:
                info = fisher_information(~np.isnan(y), calibration.kernel, pilot.map, usable)
                order = np.argsort(-info, kind="stable")[: int(sensors)]
                chosen = np.sort(usable[order])
    else:
        chosen = _sensor_indices(sensors, m)
        bad = np.setdiff1d(chosen, usable)
        if bad.size:
            raise ValueError(
                f"sensors {bad.tolist()[:5]} are excluded by the calibration or have < 2 observed frames"
            )

    kernel = calibration.kernel.select(chosen)
    yc = y[:, chosen] - calibration.mean[chosen]
    if tau_range is None:
        rate = _reference_rate(kernel, chosen.size)
        lo, hi = (n - 1) * _U_MIN / rate, (n - 1) * _U_MAX / rate
    else:
        lo, hi = (float(v) for v in tau_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(
                f"'tau_range' must be two finite numbers 0 < low < high, got {tau_range}"
            )

    coarse = np.geomspace(lo, hi, _COARSE)
    ll = _loglik_on(yc, kernel, coarse)
    kappa = 1.0
    if windows is not None:
        kappa = windows.inflation(chosen, float(coarse[int(np.argmax(ll))]))
    # with kappa > 1 the refinement follows the likelihood itself (its maximum is the MLE)
    lp = ll + (pri.log_density(coarse) if kappa == 1.0 else 0.0)
    if not np.isfinite(lp).any():
        raise ValueError("the prior gives zero density everywhere in the search range")
    top = int(np.nanargmax(np.where(np.isfinite(lp), lp, -np.inf)))
    inside = np.flatnonzero(lp >= lp[top] - _REFINE_NATS)
    i0 = max(int(inside.min()) - 1, 0)
    i1 = min(int(inside.max()) + 1, _COARSE - 1)
    fine = np.geomspace(coarse[i0], coarse[i1], _FINE)
    llf = _loglik_on(yc, kernel, fine)
    if kappa == 1.0:
        mode, mean, sd, ci, dens = _summarise(fine, llf + pri.log_density(fine))
    else:
        fine, mode, mean, sd, ci, dens = _sandwich_posterior(fine, llf, kappa, pri, (lo, hi))
    at_boundary = _touches_range(fine, dens, mode, lo, hi)
    info = fisher_information(~np.isnan(yc), kernel, mode).sum()
    crb = float(1.0 / math.sqrt(info)) if info > 0 else float("inf")
    return ElapsedTimeEstimate(
        map=mode,
        mean=mean,
        sd=sd,
        interval95=ci,
        grid=fine,
        posterior=dens,
        sensors=chosen,
        crb_sd=crb,
        n_frames=n,
        prior=pri.name,
        at_boundary=bool(at_boundary),
        inflation=kappa,
    )

"""Many elapsed-time MAPs at once: the batched twin of :func:`.estimate_elapsed_time`.

A trainer of K agents that perceive time asks, at every tick, for the MAP duration of
the intervals of the agents that just heard their second tone, each agent with its own
calibration. :class:`BatchedMapEstimator` answers for all of them in one call: the
likelihoods of every agent's frames at its candidate durations come from one compiled
loop over agents (the same Kalman recursion :func:`.estimate_elapsed_time` runs,
:func:`.kalman._ou_loglik_shared`), and the adaptive grid, the sandwich correction and
the parabolic mode are the reference's own arithmetic, vectorised over agents. The MAPs
equal ``estimate_elapsed_time(frames[b], calibrations[k]).map`` (tested to 1e-12
relative; in practice bit for bit).

The compiled path covers what the GP timer uses: the uniform prior, every calibrated
sensor, the default search range, ``dependence="auto"``, and a shared single-OU kernel
with noise and no missing frame (what ``calibrate(shared=True)`` fits). Any other
calibration or recording takes :func:`.estimate_elapsed_time` itself, one at a time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import kalman
from .calibration import Calibration
from .estimation import (
    _COARSE,
    _FINE,
    _REFINE_NATS,
    _U_MAX,
    _U_MIN,
    _estimate,
)
from .spacing import warn_if_uneven

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

__all__ = ["BatchedMapEstimator", "estimate_elapsed_time_maps"]


@numba.njit(cache=True, nogil=True)
def _shared_ou_logliks(
    y: FloatArray,
    rate: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    spacings: FloatArray,
    out: FloatArray,
) -> None:
    """Per-sensor log-likelihoods of B recordings, each with its own shared OU kernel.

    y [B, N, M] centred frames, rate/scale2/noise2 [B], spacings [B, T] -> out [B, T, M]:
    the compiled recursion :func:`.likelihood.loglik_matrix` runs for a shared OU kernel
    (:func:`.kalman._ou_loglik_shared`), one recording after another. (Running the
    candidates' mean recursions side by side was no faster here and changes the last
    bits through a different fused multiply-add pattern, so the reference's own loop
    is called.)
    """
    for b in range(y.shape[0]):
        kalman._ou_loglik_shared(y[b], rate[b], scale2[b], noise2[b], spacings[b], out[b])


@numba.njit(cache=True, nogil=True)
def _sandwich_range(
    mode_ml: FloatArray, s_log: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The sandwich posterior's grid ends and log(mode) (estimation._sandwich_posterior).

    Compiled scalar ``math`` calls: the same libm results as the reference's Python
    ``math.exp`` / ``math.log`` (numpy's vectorised exp differs in the last bit).
    """
    n = mode_ml.shape[0]
    low = np.empty(n)
    high = np.empty(n)
    log_mode = np.empty(n)
    for i in range(n):
        low[i] = max(lo[i], mode_ml[i] * math.exp(-min(7.0 * s_log[i], 700.0)))
        high[i] = min(hi[i], mode_ml[i] * math.exp(min(7.0 * s_log[i], 700.0)))
        log_mode[i] = math.log(mode_ml[i])
    return low, high, log_mode


@numba.njit(cache=True, nogil=True)
def _libm_power(x: FloatArray, exponent: float) -> FloatArray:
    """x ** exponent elementwise by libm ``pow``: what a numpy float64 *scalar* computes
    (an array's ``x**2`` is x * x, which differs from pow(x, 2) in the last bit at times).
    The exponent is a run-time argument so the compiler cannot turn pow into a product."""
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = math.pow(x[i], exponent)
    return out


def _parabola_peaks(x: FloatArray, f: FloatArray) -> tuple[FloatArray, FloatArray]:
    """:func:`.estimation._parabola_peak` for rows of three points x, f [B, 3]."""
    x0, x1, x2 = (np.ascontiguousarray(x[:, j]) for j in range(3))
    f0, f1, f2 = f[:, 0], f[:, 1], f[:, 2]
    denom = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (f1 - f0) + x1 * (f0 - f2) + x0 * (f2 - f1)) / denom
    sq0, sq1, sq2 = (_libm_power(v, 2.0) for v in (x0, x1, x2))
    b = (sq2 * (f0 - f1) + sq1 * (f2 - f0) + sq0 * (f1 - f2)) / denom
    peaked = a < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.clip(-b / (2 * a), x0, x2)
    curvature = np.where(peaked, -2.0 * a, 0.0)
    return curvature, np.where(peaked, vertex, x1)


def _modes(grid: FloatArray, logpost: FloatArray) -> FloatArray:
    """The mode of :func:`.estimation._summarise` for rows of ``grid``, ``logpost`` [B, T]
    (every row with a finite value)."""
    rows = np.arange(grid.shape[0])
    finite = np.isfinite(logpost)
    top = np.argmax(np.where(finite, logpost, -np.inf), axis=1)
    mode = grid[rows, top]
    n = grid.shape[1]
    inner = (top > 0) & (top < n - 1)
    at = np.clip(top, 1, n - 2)[:, None] + np.arange(-1, 2)
    inner &= finite[rows[:, None], at].all(axis=1)
    if inner.any():
        sel = np.flatnonzero(inner)
        curvature, vertex = _parabola_peaks(
            np.log(grid[sel[:, None], at[sel]]), logpost[sel[:, None], at[sel]]
        )
        ok = curvature > 0
        mode[sel[ok]] = np.exp(vertex[ok])
    out: FloatArray = mode
    return out


@dataclass(frozen=True)
class _Compiled:
    """What the compiled path needs of one calibration."""

    sensors: IntArray  # the calibrated sensors (every one is used)
    mean: FloatArray  # their calibrated means
    rate: float
    scale2: float
    noise2: float
    reference_rate: float
    log_windows: FloatArray  # log window lengths of the score windows [L] (empty: none)
    kappa: FloatArray  # the sandwich factor of ``sensors`` at each window length [L]


def _compile(calibration: Calibration) -> _Compiled | None:
    """The constants of one calibration, or None if it needs the general path."""
    kernel = calibration.kernel
    if not (kernel.is_ou and kernel.n_terms == 1 and kernel.is_shared):
        return None
    rates, scales, noise = kernel.arrays(1)
    if not noise[0] > 0:  # sigma = 0 takes the sufficient-statistics path
        return None
    sensors = np.asarray(calibration.included, dtype=np.intp)
    windows = calibration.score_windows
    if windows is None:
        log_windows, kappa = np.zeros(0), np.zeros(0)
    else:
        log_windows = np.log(windows.window_s)
        # ScoreWindows.inflation at each level, by the same arithmetic (the sensors are fixed)
        kappa = np.array(
            [windows.inflation(sensors, float(w)) for w in windows.window_s], dtype=np.float64
        )
    return _Compiled(
        sensors=sensors,
        mean=np.asarray(calibration.mean, dtype=np.float64)[sensors],
        rate=float(rates[0, 0]),
        scale2=float(scales[0, 0] ** 2),
        noise2=float(noise[0] ** 2),
        reference_rate=kernel.reference_rate(sensors.size),
        log_windows=log_windows,
        kappa=kappa,
    )


class BatchedMapEstimator:
    """MAP elapsed times of many recordings, each with its own (fixed) calibration.

    Parameters
    ----------
    calibrations : sequence of Calibration
        One per source (e.g. per agent); :meth:`map` names sources by index.

    Notes
    -----
    ``estimator.map(frames, sources)[b]`` equals
    ``estimate_elapsed_time(frames[b], calibrations[sources[b]]).map`` (uniform prior,
    every calibrated sensor, default search range, ``dependence="auto"``).
    """

    def __init__(self, calibrations: Sequence[Calibration]) -> None:
        cals = list(calibrations)
        if not cals:
            raise ValueError("'calibrations' must hold at least one Calibration")
        for i, cal in enumerate(cals):
            if not isinstance(cal, Calibration):
                raise TypeError(
                    f"calibrations[{i}] must be a Calibration, got {type(cal).__name__}"
                )
        self.calibrations = cals
        self._compiled = [_compile(c) for c in cals]
        # sources that share a sensor set are estimated together
        keys: dict[tuple[int, ...], int] = {}
        self._group = np.array(
            [
                -1 if c is None else keys.setdefault(tuple(c.sensors.tolist()), len(keys))
                for c in self._compiled
            ],
            dtype=np.intp,
        )
        self._group_sensors = [np.array(k, dtype=np.intp) for k in keys]
        n_levels = max((c.kappa.size for c in self._compiled if c is not None), default=0)
        # padded per-source tables: an absent level is infinitely far from any duration
        self._log_windows = np.full((len(cals), max(n_levels, 1)), np.inf)
        self._kappa = np.ones((len(cals), max(n_levels, 1)))
        self._has_windows = np.zeros(len(cals), dtype=bool)
        self._n_sensors = np.array([c.n_sensors for c in cals], dtype=np.intp)
        self._mean = np.zeros((len(cals), int(self._n_sensors.max())))
        self._kernel = np.zeros((len(cals), 4))  # rate, scale2, noise2, reference rate
        for k, c in enumerate(self._compiled):
            if c is None:
                continue
            self._log_windows[k, : c.kappa.size] = c.log_windows
            self._kappa[k, : c.kappa.size] = c.kappa
            self._has_windows[k] = c.kappa.size > 0
            self._mean[k, c.sensors] = c.mean
            self._kernel[k] = (c.rate, c.scale2, c.noise2, c.reference_rate)
        self._uneven = next(
            (
                c.frame_spacing
                for c in cals
                if c.frame_spacing is not None and not c.frame_spacing.even
            ),
            None,
        )

    def map(self, frames: ArrayLike, sources: ArrayLike) -> FloatArray:
        """MAP elapsed times (s) of ``frames`` [B, N, M], recording b by ``sources[b]``.

        Parameters
        ----------
        frames : array [B, N, M]
            B recordings of N >= 3 frames each (the frames an estimate uses, e.g.
            :func:`.nearest_frames` of each recording), NaN = missing.
        sources : array of int [B]
            Index into ``calibrations`` of each recording.

        Returns
        -------
        ndarray [B]
            ``estimate_elapsed_time(frames[b], calibrations[sources[b]]).map``.

        Warns
        -----
        UnevenSpacingWarning
            Once per call, when a calibration log's frames were not evenly spaced.
        """
        y = np.asarray(frames, dtype=np.float64)
        src = np.asarray(sources, dtype=np.intp)
        if y.ndim != 3 or src.shape != (y.shape[0],):
            raise ValueError(
                f"'frames' must be [B, N, M] and 'sources' [B], got {y.shape} and {src.shape}"
            )
        if src.size and (src.min() < 0 or src.max() >= len(self.calibrations)):
            raise ValueError(f"'sources' must be indices in 0..{len(self.calibrations) - 1}")
        if y.shape[1] < 3:
            raise ValueError(f"'frames' needs at least 3 frames, got {y.shape[1]}")
        wrong = self._n_sensors[src] != y.shape[2]
        if wrong.any():
            raise ValueError(
                f"frames have {y.shape[2]} sensors but the calibration is for "
                f"{self._n_sensors[src[np.argmax(wrong)]]}; use a calibration made from the "
                "same sensors"
            )
        out = np.empty(y.shape[0])
        general = self._group[src] < 0
        for g, sensors in enumerate(self._group_sensors):
            rows = np.flatnonzero(self._group[src] == g)
            if rows.size == 0:
                continue
            yc = y[rows][:, :, sensors] - self._mean[src[rows]][:, None, sensors]
            complete = np.isfinite(yc).all(axis=(1, 2))  # else the reference says why
            general[rows[~complete]] = True
            rows, yc = rows[complete], yc[complete]
            if rows.size:
                maps = self._shared_ou(yc, src[rows])
                general[rows[np.isnan(maps)]] = True
                out[rows] = maps
        for b in np.flatnonzero(general):
            out[b] = _estimate(y[b], self.calibrations[src[b]], "uniform", None, None, "auto").map
        warn_if_uneven(self._uneven, "the calibration log's frames")
        return out

    def _shared_ou(self, yc: FloatArray, src: IntArray) -> FloatArray:
        """MAPs of complete centred frames yc [B, N, m] under shared OU kernels (NaN: a
        recording the general path must take)."""
        b_count, n, m = yc.shape
        rows = np.arange(b_count)
        rate, scale2, noise2, ref = (np.ascontiguousarray(c) for c in self._kernel[src].T)
        lo, hi = (n - 1) * _U_MIN / ref, (n - 1) * _U_MAX / ref
        yc = np.ascontiguousarray(yc)

        def logliks(taus: FloatArray) -> FloatArray:
            per_sensor = np.empty((b_count, taus.shape[1], m))
            _shared_ou_logliks(yc, rate, scale2, noise2, taus / (n - 1), per_sensor)
            summed: FloatArray = per_sensor.sum(axis=2)
            return summed

        coarse = np.geomspace(lo, hi, _COARSE, axis=1)
        ll = logliks(coarse)
        usable = np.isfinite(ll).any(axis=1)
        # kappa at the window length nearest (in log tau) to the coarse maximum
        kappa = np.ones(b_count)
        windowed = self._has_windows[src]
        if windowed.any():
            w = np.flatnonzero(windowed)
            tau = coarse[w, np.argmax(ll[w], axis=1)]
            dist = np.abs(self._log_windows[src[w]] - np.log(np.maximum(tau, 1e-12))[:, None])
            kappa[w] = self._kappa[src[w], np.argmin(dist, axis=1)]
        lp = np.where(np.isfinite(ll), ll, -np.inf)
        top = np.argmax(lp, axis=1)
        inside = ll >= ll[rows, top][:, None] - _REFINE_NATS
        i0 = np.maximum(np.argmax(inside, axis=1) - 1, 0)
        i1 = np.minimum(_COARSE - 1 - np.argmax(inside[:, ::-1], axis=1) + 1, _COARSE - 1)
        fine = np.geomspace(coarse[rows, i0], coarse[rows, i1], _FINE, axis=1)
        llf = logliks(fine)
        maps = np.full(b_count, np.nan)
        plain = usable & (kappa == 1.0) & np.isfinite(llf).any(axis=1)
        if plain.any():
            maps[plain] = _modes(fine[plain], llf[plain])
        robust = np.flatnonzero(usable & (kappa != 1.0))
        if robust.size:
            maps[robust] = self._sandwich_modes(
                fine[robust], llf[robust], kappa[robust], lo[robust], hi[robust]
            )
        return maps

    @staticmethod
    def _sandwich_modes(
        grid: FloatArray, loglik: FloatArray, kappa: FloatArray, lo: FloatArray, hi: FloatArray
    ) -> FloatArray:
        """The mode of :func:`.estimation._sandwich_posterior` (uniform prior) per row; NaN
        where the likelihood has no interior maximum (the general path tempers it)."""
        rows = np.arange(grid.shape[0])
        top = np.argmax(loglik, axis=1)
        n = grid.shape[1]
        inner = (top > 0) & (top < n - 1)
        at = np.clip(top, 1, n - 2)[:, None] + np.arange(-1, 2)
        x = np.log(grid)
        curvature, vertex = _parabola_peaks(x[rows[:, None], at], loglik[rows[:, None], at])
        curvature = np.where(inner, curvature, 0.0)
        ok = curvature > 0
        out = np.full(grid.shape[0], np.nan)
        if not ok.any():
            return out
        sel = np.flatnonzero(ok)
        mode_ml = np.exp(vertex[sel])
        s_log = np.sqrt(kappa[sel] / curvature[sel])
        low, high, log_mode = _sandwich_range(mode_ml, s_log, lo[sel], hi[sel])
        new_grid = np.geomspace(low, high, n, axis=1)
        logpost = -0.5 * ((np.log(new_grid) - log_mode[:, None]) / s_log[:, None]) ** 2
        out[sel] = _modes(new_grid, logpost)
        return out


def estimate_elapsed_time_maps(
    frames: ArrayLike, calibrations: Sequence[Calibration] | Calibration
) -> FloatArray:
    """MAP elapsed times of recordings ``frames`` [B, N, M], one calibration each (or one
    for all): ``estimate_elapsed_time(frames[b], calibrations[b]).map`` for every b.

    See :class:`BatchedMapEstimator` (build it once to reuse the calibrations' constants).
    """
    y = np.asarray(frames, dtype=np.float64)
    if y.ndim != 3:
        raise ValueError(f"'frames' must be [B recordings, N frames, M sensors], got {y.shape}")
    if isinstance(calibrations, Calibration):
        return BatchedMapEstimator([calibrations]).map(y, np.zeros(y.shape[0], dtype=np.intp))
    cals = list(calibrations)
    if len(cals) != y.shape[0]:
        raise ValueError(
            f"'calibrations' must hold one Calibration per recording ({y.shape[0]}), got {len(cals)}"
        )
    return BatchedMapEstimator(cals).map(y, np.arange(y.shape[0]))

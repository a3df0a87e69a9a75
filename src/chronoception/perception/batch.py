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
sensor, the default search range, ``dependence="auto"``, no missing frame, and a kernel
that is a sum of OU terms with noise: a shared single-OU kernel (what
``calibrate(shared=True, n_terms=1)`` fits; its variance recursions cached,
:mod:`.batch_likelihood`) or per-sensor terms (the robot's per-beam calibrations, one or
two terms: the reference's own compiled filters, per recording, in one compiled loop).
Any other calibration or recording takes :func:`.estimate_elapsed_time` itself, one at a
time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray, IntArray
from .batch_likelihood import _per_sensor_logliks, _TermsCache, _VarianceCache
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

__all__ = ["MAX_SENSORS", "BatchedMapEstimator", "estimate_elapsed_time_maps"]

#: calibrations of more sensors take the general path (the compiled sum covers 1024)
MAX_SENSORS = 1024


@numba.njit(cache=True, nogil=True)
def _refinement(
    ll: FloatArray,
    coarse: FloatArray,
    log_windows: FloatArray,
    kappa_table: FloatArray,
    refine_nats: float,
) -> tuple[FloatArray, IntArray, IntArray, NDArray[np.bool_]]:
    """What the coarse pass decides (estimation._estimate): kappa at the window length
    nearest the coarse maximum, the fine pass's span [i0, i1] of coarse indices, and
    whether any candidate is finite (else the reference raises)."""
    n_b, n_t = ll.shape
    kappa = np.ones(n_b)
    i0 = np.zeros(n_b, dtype=np.intp)
    i1 = np.zeros(n_b, dtype=np.intp)
    ok = np.zeros(n_b, dtype=np.bool_)
    for b in range(n_b):
        # np.argmax(ll): the first maximum, or the first NaN
        best = 0
        for t in range(1, n_t):
            if ll[b, best] == ll[b, best] and (ll[b, t] > ll[b, best] or ll[b, t] != ll[b, t]):
                best = t
        if log_windows.shape[1] > 0 and np.isfinite(log_windows[b, 0]):
            log_tau = math.log(max(coarse[b, best], 1e-12))
            level = 0
            for w in range(1, log_windows.shape[1]):
                if abs(log_windows[b, w] - log_tau) < abs(log_windows[b, level] - log_tau):
                    level = w
            kappa[b] = kappa_table[b, level]
        # the maximum over finite values, then the candidates within refine_nats of it
        top = -1
        for t in range(n_t):
            if np.isfinite(ll[b, t]) and (top < 0 or ll[b, t] > ll[b, top]):
                top = t
        if top < 0:
            continue
        ok[b] = True
        floor = ll[b, top] - refine_nats
        first, last = n_t, -1
        for t in range(n_t):
            if ll[b, t] >= floor:
                first = min(first, t)
                last = t
        i0[b] = max(first - 1, 0)
        i1[b] = min(last + 1, n_t - 1)
    return kappa, i0, i1, ok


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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _parabolas(x: FloatArray, f: FloatArray, two: float) -> tuple[FloatArray, FloatArray]:
    """:func:`.estimation._parabola_peak` for rows of three points x, f [B, 3]: the
    curvature (0 where the parabola has no peak) and the vertex (clipped to [x0, x2];
    the middle point where no peak). The reference's IEEE operations in its order; the
    squares are libm ``pow`` as a numpy float64 scalar computes them (``two`` = 2.0 is an
    argument so that the compiler cannot turn pow into a product)."""
    n = x.shape[0]
    curvature = np.empty(n)
    vertex = np.empty(n)
    for r in range(n):
        x0, x1, x2 = x[r, 0], x[r, 1], x[r, 2]
        f0, f1, f2 = f[r, 0], f[r, 1], f[r, 2]
        denom = (x0 - x1) * (x0 - x2) * (x1 - x2)
        a = (x2 * (f1 - f0) + x1 * (f0 - f2) + x0 * (f2 - f1)) / denom
        sq0, sq1, sq2 = math.pow(x0, two), math.pow(x1, two), math.pow(x2, two)
        b = (sq2 * (f0 - f1) + sq1 * (f2 - f0) + sq0 * (f1 - f2)) / denom
        if a < 0:
            v = -b / (2 * a)
            if v < x0:  # np.clip(v, x0, x2); NaN stays NaN
                v = x0
            elif v > x2:
                v = x2
            curvature[r] = -2.0 * a
            vertex[r] = v
        else:
            curvature[r] = 0.0
            vertex[r] = x1
    return curvature, vertex


@numba.njit(cache=True, nogil=True)
def _peak_points(grid: FloatArray, logpost: FloatArray) -> tuple[FloatArray, IntArray]:
    """The grid maximum of each row of ``logpost`` over its finite values (the first
    one; index 0 when none is finite) and, for rows whose maximum is inner with finite
    neighbours, its index (else -1): the first steps of :func:`_modes`."""
    n_b, n = logpost.shape
    mode = np.empty(n_b)
    inner = np.full(n_b, -1, dtype=np.intp)
    for r in range(n_b):
        top = 0
        best = -np.inf
        for t in range(n):
            v = logpost[r, t]
            if np.isfinite(v) and v > best:
                best = v
                top = t
        mode[r] = grid[r, top]
        if (
            0 < top < n - 1
            and np.isfinite(logpost[r, top])
            and np.isfinite(logpost[r, top - 1])
            and np.isfinite(logpost[r, top + 1])
        ):
            inner[r] = top
    return mode, inner


def _row_grids(low: FloatArray, high: FloatArray, n: int) -> FloatArray:
    """Row b: n candidates geometrically spaced from ``low[b]`` to ``high[b]`` [B, n], in
    C order (``geomspace`` along axis 1 returns F order, which compiles the kernels that
    read the grids a second time)."""
    return np.ascontiguousarray(np.geomspace(low, high, n, axis=1))


def _modes(grid: FloatArray, logpost: FloatArray) -> FloatArray:
    """The mode of :func:`.estimation._summarise` for rows of ``grid``, ``logpost`` [B, T]
    (every row with a finite value)."""
    mode, top = _peak_points(grid, logpost)
    sel = np.flatnonzero(top >= 0)
    if sel.size:
        at = top[sel, None] + np.arange(-1, 2)
        curvature, vertex = _parabolas(
            np.log(grid[sel[:, None], at]), logpost[sel[:, None], at], 2.0
        )
        ok = curvature > 0
        mode[sel[ok]] = np.exp(vertex[ok])
    return mode


@numba.njit(cache=True, nogil=True)
def _centred(
    frames: FloatArray,
    rows: IntArray,
    picks: IntArray,
    lengths: IntArray,
    sensors: IntArray,
    mean: FloatArray,
    src: IntArray,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Recording b's frames ``frames[rows[b], picks[b, :lengths[b]]]`` at ``sensors``
    less its source's means ``mean[src[b], sensors]`` -> yc [B, max length, m] (zeros past
    a row's length), and whether every frame it reads is finite: the gather, the
    subtraction and the check of :meth:`BatchedMapEstimator.map` in one pass."""
    n_b, m = rows.shape[0], sensors.shape[0]
    width = 0
    for b in range(n_b):
        width = max(width, lengths[b])
    yc = np.zeros((n_b, width, m))
    complete = np.ones(n_b, dtype=np.bool_)
    for b in range(n_b):
        r, s = rows[b], src[b]
        for t in range(lengths[b]):
            f = picks[b, t]
            for i in range(m):
                v = frames[r, f, sensors[i]] - mean[s, sensors[i]]
                yc[b, t, i] = v
                if not np.isfinite(v):
                    complete[b] = False
    return yc, complete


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
    # per-sensor OU terms (None: the shared single-OU kernel above), as the reference
    # passes them to its filters: rates and squared scales [J, m], squared noise [m]
    per_sensor: tuple[FloatArray, FloatArray, FloatArray] | None = None


def _per_sensor_terms(
    calibration: Calibration, sensors: IntArray
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """(rates, scales^2, noise^2) of the kernel restricted to ``sensors`` when the
    reference runs a per-sensor Kalman filter on it (not the sigma = 0 statistics)."""
    kernel = calibration.kernel.select(sensors)
    rates, scales, noise = kernel.arrays(sensors.size)
    if kernel.n_terms == 1 and not np.any(noise):
        return None
    return rates, scales**2, noise**2


def _compile(calibration: Calibration) -> _Compiled | None:
    """The constants of one calibration, or None if it needs the general path."""
    kernel = calibration.kernel
    if not kernel.is_ou:
        return None
    sensors = np.asarray(calibration.included, dtype=np.intp)
    if sensors.size > MAX_SENSORS:
        return None
    per_sensor = None
    if kernel.n_terms == 1 and kernel.is_shared:
        rates, scales, noise = kernel.arrays(1)
        if not noise[0] > 0:  # sigma = 0 takes the sufficient-statistics path
            return None
    else:
        per_sensor = _per_sensor_terms(calibration, sensors)
        if per_sensor is None:
            return None
        rates, scales, noise = np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1)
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
        reference_rate=kernel.select(sensors).reference_rate(sensors.size),
        log_windows=log_windows,
        kappa=kappa,
        per_sensor=per_sensor,
    )


@dataclass(frozen=True)
class _PerSensorTerms:
    """The per-sensor OU terms of every source, padded to one table: ``n_terms`` [S],
    ``rates``/``scale2`` [S, J_max, m_max], ``noise2`` [S, m_max] (zeros where a source
    has none)."""

    n_terms: IntArray
    rates: FloatArray
    scale2: FloatArray
    noise2: FloatArray

    @classmethod
    def of(cls, compiled: Sequence[_Compiled | None]) -> _PerSensorTerms:
        terms = [c.per_sensor if c is not None else None for c in compiled]
        n_j = max((t[0].shape[0] for t in terms if t is not None), default=1)
        n_m = max((t[0].shape[1] for t in terms if t is not None), default=1)
        out = cls(
            np.ones(len(terms), dtype=np.intp),
            np.zeros((len(terms), n_j, n_m)),
            np.zeros((len(terms), n_j, n_m)),
            np.zeros((len(terms), n_m)),
        )
        for k, t in enumerate(terms):
            if t is not None:
                j, m = t[0].shape
                out.n_terms[k] = j
                out.rates[k, :j, :m], out.scale2[k, :j, :m], out.noise2[k, :m] = t
        return out

    def logliks(
        self,
        yc: FloatArray,
        n: IntArray,
        src: IntArray,
        taus: FloatArray,
        keys: Sequence[tuple[int, ...]] | None = None,
        cache: _TermsCache | None = None,
    ) -> FloatArray:
        """Summed log-likelihoods [B, T] of every row at its candidates ``taus`` [B, T];
        rows of sources with several terms take ``cache`` where given (``keys[b]``
        names row b's kernel, frames and candidates)."""
        out = np.empty(taus.shape)
        many = np.flatnonzero(self.n_terms[src] > 1)
        if keys is None or cache is None or many.size == 0:
            _per_sensor_logliks(
                yc, n, src, self.n_terms, self.rates, self.scale2, self.noise2, taus, out
            )
            return out

        def plain(rows: IntArray) -> FloatArray:
            return self.logliks(yc[rows], n[rows], src[rows], taus[rows])

        m = yc.shape[2]

        def terms(row: int) -> tuple[FloatArray, ...]:
            s = int(src[many[row]])
            j = int(self.n_terms[s])
            return self.rates[s, :j, :m], self.scale2[s, :j, :m], self.noise2[s, :m]

        out[many] = cache.logliks(
            yc[many],
            n[many],
            [keys[b] for b in many.tolist()],
            terms,
            taus[many],
            lambda rows: plain(many[rows]),
        )
        few = np.flatnonzero(self.n_terms[src] <= 1)
        if few.size:
            out[few] = plain(few)
        return out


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
        # one calibration object given for many sources (agents) is compiled once
        compiled: dict[int, _Compiled | None] = {}
        self._compiled = [
            compiled[id(c)] if id(c) in compiled else compiled.setdefault(id(c), _compile(c))
            for c in cals
        ]
        # sources that share a sensor set and a kind of kernel are estimated together
        keys: dict[tuple[bool, tuple[int, ...]], int] = {}
        self._group = np.array(
            [
                -1
                if c is None
                else keys.setdefault(
                    (c.per_sensor is not None, tuple(c.sensors.tolist())), len(keys)
                )
                for c in self._compiled
            ],
            dtype=np.intp,
        )
        self._group_sensors = [np.array(k[1], dtype=np.intp) for k in keys]
        self._group_per_sensor = [k[0] for k in keys]
        self._terms = _PerSensorTerms.of(self._compiled)
        n_levels = max((c.kappa.size for c in self._compiled if c is not None), default=0)
        # padded per-source tables: an absent level is infinitely far from any duration
        self._log_windows = np.full((len(cals), max(n_levels, 1)), np.inf)
        self._kappa = np.ones((len(cals), max(n_levels, 1)))
        self._n_sensors = np.array([c.n_sensors for c in cals], dtype=np.intp)
        self._mean = np.zeros((len(cals), int(self._n_sensors.max())))
        self._kernel = np.zeros((len(cals), 4))  # rate, scale2, noise2, reference rate
        for k, c in enumerate(self._compiled):
            if c is None:
                continue
            self._log_windows[k, : c.kappa.size] = c.log_windows
            self._kappa[k, : c.kappa.size] = c.kappa
            self._mean[k, c.sensors] = c.mean
            self._kernel[k] = (c.rate, c.scale2, c.noise2, c.reference_rate)
        # sources with one kernel share its cached variance recursions
        self._kernel_id = np.unique(self._kernel, axis=0, return_inverse=True)[1].ravel()
        self._coarse = _VarianceCache(_COARSE)
        self._fine = _VarianceCache(_FINE)
        # and so do sources with one kernel of per-sensor terms
        t = self._terms
        table = np.column_stack(
            [
                self._kernel,
                t.n_terms,
                t.rates.reshape(len(cals), -1),
                t.scale2.reshape(len(cals), -1),
                t.noise2,
            ]
        )
        self._terms_id = np.unique(table, axis=0, return_inverse=True)[1].ravel()
        self._terms_cache = _TermsCache()
        self._uneven = next(
            (
                c.frame_spacing
                for c in cals
                if c.frame_spacing is not None and not c.frame_spacing.even
            ),
            None,
        )

    def map(
        self, frames: ArrayLike, sources: ArrayLike, lengths: ArrayLike | None = None
    ) -> FloatArray:
        """MAP elapsed times (s) of ``frames`` [B, N, M], recording b by ``sources[b]``.

        Parameters
        ----------
        frames : array [B, N, M]
            B recordings (the frames an estimate uses, e.g. :func:`.nearest_frames` of
            each recording), NaN = missing.
        sources : array of int [B]
            Index into ``calibrations`` of each recording.
        lengths : array of int [B], optional
            Frames of each recording: row b's first ``lengths[b]`` (>= 3); default N.

        Returns
        -------
        ndarray [B]
            ``estimate_elapsed_time(frames[b, :lengths[b]], calibrations[sources[b]]).map``.

        Warns
        -----
        UnevenSpacingWarning
            Once per call, when a calibration log's frames were not evenly spaced.
        """
        y = np.asarray(frames, dtype=np.float64)
        if y.ndim != 3:
            raise ValueError(f"'frames' must be [B, N, M], got {y.shape}")
        every = np.broadcast_to(np.arange(y.shape[1], dtype=np.intp), y.shape[:2])
        return self.map_picked(y, np.arange(y.shape[0]), every, sources, lengths)

    def map_picked(
        self,
        frames: ArrayLike,
        rows: ArrayLike,
        picks: ArrayLike,
        sources: ArrayLike,
        lengths: ArrayLike | None = None,
    ) -> FloatArray:
        """:meth:`map` of the recordings ``frames[rows[b], picks[b]]``, without gathering
        them first (e.g. each agent's frames chosen from a trainer's recording buffer).

        Parameters
        ----------
        frames : array [R, F, M]
            Frames to pick from, NaN = missing.
        rows : array of int [B]
            The row of ``frames`` each recording is taken from.
        picks : array of int [B, N]
            The frames of row ``rows[b]`` that recording b uses, in order.
        sources, lengths
            As in :meth:`map` (recording b uses its first ``lengths[b]`` picks).
        """
        y = np.asarray(frames, dtype=np.float64)
        at = np.asarray(rows, dtype=np.intp)
        chosen = np.asarray(picks, dtype=np.intp)
        src = np.asarray(sources, dtype=np.intp)
        if y.ndim != 3 or src.shape != at.shape or chosen.shape[:1] != at.shape:
            raise ValueError(
                f"'frames' must be [R, F, M], 'rows' and 'sources' [B] and 'picks' [B, N], got "
                f"{y.shape}, {at.shape}, {src.shape} and {chosen.shape}"
            )
        if src.size and (src.min() < 0 or src.max() >= len(self.calibrations)):
            raise ValueError(f"'sources' must be indices in 0..{len(self.calibrations) - 1}")
        n = np.full(src.shape[0], chosen.shape[1], dtype=np.intp)
        if lengths is not None:
            n = np.asarray(lengths, dtype=np.intp)
            if n.shape != src.shape or (n.size and n.max() > chosen.shape[1]):
                raise ValueError(f"'lengths' must be [B] with values <= {chosen.shape[1]}")
        if n.size and n.min() < 3:
            raise ValueError(f"'frames' needs at least 3 frames, got {int(n.min())}")
        wrong = self._n_sensors[src] != y.shape[2]
        if wrong.any():
            raise ValueError(
                f"frames have {y.shape[2]} sensors but the calibration is for "
                f"{self._n_sensors[src[np.argmax(wrong)]]}; use a calibration made from the "
                "same sensors"
            )
        out = np.empty(src.shape[0])
        general = self._group[src] < 0
        for g, sensors in enumerate(self._group_sensors):
            sel = np.flatnonzero(self._group[src] == g)
            if sel.size == 0:
                continue
            # frames past a row's length are not read; any non-finite one it reads sends
            # the row to the reference (which says why, or handles missing frames)
            yc, complete = _centred(y, at[sel], chosen[sel], n[sel], sensors, self._mean, src[sel])
            if not complete.all():
                general[sel[~complete]] = True
                sel, yc = sel[complete], yc[complete]
            if sel.size:
                maps_of = self._per_sensor_ou if self._group_per_sensor[g] else self._shared_ou
                maps = maps_of(yc, n[sel], src[sel])
                general[sel[np.isnan(maps)]] = True
                out[sel] = maps
        for b in np.flatnonzero(general):
            cal = self.calibrations[src[b]]
            recording = y[at[b], chosen[b, : n[b]]]
            out[b] = _estimate(recording, cal, "uniform", None, None, "auto").map
        warn_if_uneven(self._uneven, "the calibration log's frames")
        return out

    def _shared_ou(self, yc: FloatArray, n: IntArray, src: IntArray) -> FloatArray:
        """MAPs of complete centred frames yc [B, N, m] (row b's first n[b]) under shared
        OU kernels (NaN: a recording the general path must take)."""
        kernels = self._kernel[src]
        ref = kernels[:, 3]
        lo, hi = (n - 1) * _U_MIN / ref, (n - 1) * _U_MAX / ref
        kid = self._kernel_id[src].tolist()
        frames = n.tolist()
        # the coarse candidates depend on the kernel and the frames only
        coarse_slot = self._coarse.slots_of(
            [(k, f, -1, -1) for k, f in zip(kid, frames, strict=True)],
            kernels,
            n,
            lambda r: _row_grids(lo[r], hi[r], _COARSE),
        )
        coarse = self._coarse.grids[coarse_slot]
        kappa, i0, i1, usable = _refinement(
            self._coarse.logliks(yc, n, coarse_slot),
            coarse,
            self._log_windows[src],
            self._kappa[src],
            _REFINE_NATS,
        )
        # the fine ones on the kernel, the frames and the coarse span chosen
        fine_slot = self._fine.slots_of(
            list(zip(kid, frames, i0.tolist(), i1.tolist(), strict=True)),
            kernels,
            n,
            lambda r: _row_grids(coarse[r, i0[r]], coarse[r, i1[r]], _FINE),
        )
        fine = self._fine.grids[fine_slot]
        llf = self._fine.logliks(yc, n, fine_slot)
        return self._posterior_modes(fine, llf, kappa, usable, lo, hi)

    def _per_sensor_ou(self, yc: FloatArray, n: IntArray, src: IntArray) -> FloatArray:
        """:meth:`_shared_ou` for kernels of per-sensor OU terms: the likelihoods from the
        reference's own filters (:func:`.batch_likelihood._per_sensor_logliks`)."""
        ref = self._kernel[src, 3]
        lo, hi = (n - 1) * _U_MIN / ref, (n - 1) * _U_MAX / ref
        coarse = _row_grids(lo, hi, _COARSE)
        # the data-free half cached per (kernel, frames, candidates), as _shared_ou's
        tid, frames, cache = self._terms_id[src].tolist(), n.tolist(), self._terms_cache
        keys = [(k, f, -1, -1) for k, f in zip(tid, frames, strict=True)]
        kappa, i0, i1, usable = _refinement(
            self._terms.logliks(yc, n, src, coarse, keys, cache),
            coarse,
            self._log_windows[src],
            self._kappa[src],
            _REFINE_NATS,
        )
        rows = np.arange(yc.shape[0])
        fine = _row_grids(coarse[rows, i0], coarse[rows, i1], _FINE)
        keys = list(zip(tid, frames, i0.tolist(), i1.tolist(), strict=True))
        llf = self._terms.logliks(yc, n, src, fine, keys, cache)
        return self._posterior_modes(fine, llf, kappa, usable, lo, hi)

    def _posterior_modes(
        self,
        fine: FloatArray,
        llf: FloatArray,
        kappa: FloatArray,
        usable: NDArray[np.bool_],
        lo: FloatArray,
        hi: FloatArray,
    ) -> FloatArray:
        """The modes of the fine pass (NaN: a recording the general path must take)."""
        maps = np.full(fine.shape[0], np.nan)
        plain = np.flatnonzero(usable & (kappa == 1.0) & np.isfinite(llf).any(axis=1))
        if plain.size:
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
        x = np.log(grid[rows[:, None], at])  # the reference's log(grid) at these points
        curvature, vertex = _parabolas(x, loglik[rows[:, None], at], 2.0)
        curvature = np.where(inner, curvature, 0.0)
        ok = curvature > 0
        out = np.full(grid.shape[0], np.nan)
        if not ok.any():
            return out
        sel = np.flatnonzero(ok)
        mode_ml = np.exp(vertex[sel])
        s_log = np.sqrt(kappa[sel] / curvature[sel])
        low, high, log_mode = _sandwich_range(mode_ml, s_log, lo[sel], hi[sel])
        new_grid = _row_grids(low, high, n)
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

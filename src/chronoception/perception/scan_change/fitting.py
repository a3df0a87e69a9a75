"""Calibration of the scan-change model: maximum likelihood of the motion and change
models on gaps of known length, and the leave-one-run-out spread (package docstring, 4)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from ...arrays import FloatArray, IntArray
from ..estimation import parse_prior
from ..motion import as_commands
from ..sampling import nearest_frames
from ..scan_matching import (
    DEFAULT_CHANGE_THRESHOLD_M,
    DEFAULT_SCALE_M,
    BeamGeometry,
    prepare_scans,
)
from ..spacing import recording_starts
from ..threads import map_threads, n_threads
from .likelihood import (
    _change_loglik,
    _change_terms,
    _gap_arrays,
    _motion_constant,
    _motion_constant_slope,
    _motion_loglik,
    _motion_loglik_grad,
)
from .model import (
    MAX_FIT_GAPS,
    MIN_KAPPA,
    MIN_WINDOWS_TO_NARROW,
    TRIM,
    WINDOW_LENGTHS_S,
    ChangeModel,
    MotionNoise,
    ScanChangeCalibration,
    ScanFeatures,
    movement_regime,
    prepared_scan_features,
)
from .posterior import _density_log_sd, _estimate

__all__ = ["ScanChangeCalibrator", "calibrate_scan_change", "fit_efference_copy"]


# ----------------------------------------------------------------------------- fitting
#: the motion model's fits use the analytic gradient (False: L-BFGS-B's forward
#: differences, 15 evaluations per gradient, as before it; ``bench`` times both)
ANALYTIC_GRADIENT = True
#: a recording's scans prepared once for all its calibration windows (False: every
#: window prepares its own, as before; the same features; ``bench`` times both)
PREPARE_ONCE = True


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
    measured = _gap_arrays(f)
    out = np.empty((f.n_gaps, 1))
    grad = np.empty(14)

    def nll(p: FloatArray) -> tuple[float, FloatArray]:
        # a line-search trial far out (exp overflows) is rejected by its value, silently
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            noise = MotionNoise.from_vector(p)
            # one candidate per gap: its true length, with the analytic gradient
            _motion_loglik_grad(measured, g, noise.arrays(), out, grad)
            val = -(float(out.sum()) + f.n_gaps * _motion_constant(noise.nu))
            slope = -grad
            slope[9] -= f.n_gaps * _motion_constant_slope(noise.nu)
        if not (math.isfinite(val) and np.all(np.isfinite(slope))):
            return 1e300, np.zeros(14)
        return val, slope

    def value(p: FloatArray) -> float:
        with np.errstate(over="ignore", invalid="ignore"):
            noise = MotionNoise.from_vector(p)
            _motion_loglik(measured, g, noise.arrays(), True, 0.0, out)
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
        if ANALYTIC_GRADIENT:
            res = minimize(nll, x0, jac=True, method="L-BFGS-B", options={"maxiter": 1000})
        else:  # as before the analytic gradient: forward differences of the value
            res = minimize(value, x0, method="L-BFGS-B", options={"maxiter": 1000})
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    return MotionNoise.from_vector(best.x)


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
    """Calibration of the scan-change model (scikit-learn style; package docstring).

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
    n_jobs : int, optional
        Threads for the scan matching and the held-out estimates of the windows (None:
        every core available); the result does not depend on it.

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
        scale_m: float = DEFAULT_SCALE_M,
        change_threshold_m: float = DEFAULT_CHANGE_THRESHOLD_M,
        max_windows: int = 30,
        seed: int = 0,
        n_jobs: int | None = None,
    ) -> None:
        self.use_change = use_change
        self.jitter_sd = jitter_sd
        self.n_frames = n_frames
        self.window_lengths_s = window_lengths_s
        self.scale_m = scale_m
        self.change_threshold_m = change_threshold_m
        self.max_windows = max_windows
        self.seed = seed
        self.n_jobs = n_jobs

    def _windows(
        self,
        recordings: Sequence[tuple[FloatArray, FloatArray, FloatArray]],
        geometry: BeamGeometry,
    ) -> _GapData:
        where, true_gaps, runs, lengths = [], [], [], []
        for r, (_, t, _) in enumerate(recordings):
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
                    where.append((r, idx))
                    true_gaps.append(np.diff(t[idx]))
                    runs.append(r)
                    lengths.append(length)
        if not where:
            raise ValueError("the recordings are too short for any calibration window")

        feats: list[ScanFeatures] = []
        for r, recording in enumerate(recordings):
            feats += self._features(recording, geometry, [idx for run, idx in where if run == r])
        return _GapData(feats, true_gaps, np.array(runs, dtype=np.intp), np.array(lengths))

    def _features(
        self,
        recording: tuple[FloatArray, FloatArray, FloatArray],
        geometry: BeamGeometry,
        windows: list[IntArray],
    ) -> list[ScanFeatures]:
        """The features of a recording's ``windows`` (frame numbers): a scan's points and
        surfaces prepared once for all the windows it is in, the windows matched
        independently (compiled, without the GIL): in threads."""
        if not windows:
            return []
        frames, _, commands = recording
        needed = np.zeros(frames.shape[0], dtype=bool)
        needed[np.concatenate(windows)] = True
        prepared = prepare_scans(frames, geometry, needed) if PREPARE_ONCE else None

        def features(idx: IntArray) -> ScanFeatures:
            scans = prepare_scans(frames[idx], geometry) if prepared is None else prepared
            return prepared_scan_features(
                scans, idx if prepared is not None else np.arange(idx.size), commands[idx],
                scale_m=self.scale_m, change_threshold_m=self.change_threshold_m,
            )  # fmt: skip

        return map_threads(features, windows, n_threads(self.n_jobs))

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
        # L-BFGS-B calls BLAS on vectors of 14 numbers: a multi-threaded BLAS spends
        # milliseconds per call waking its threads (as in .calibration)
        with threadpool_limits(limits=1, user_api="blas"):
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
        err, sds = self._held_out_errors(data, cal)
        self._summarise_spread(data, err, sds, cal)
        return cal

    def _held_out_errors(
        self, data: _GapData, cal: ScanChangeCalibration
    ) -> tuple[FloatArray, FloatArray]:
        """Leave one run out: each window estimated by models fitted without its run.

        Returns its log error ``log(tau_hat / tau)`` and the posterior sd of log tau."""
        held: dict[int, ScanChangeCalibration] = {}
        for r in np.unique(data.runs):
            others = data.runs != r
            if not others.any():
                held[int(r)] = cal
                continue
            n_r, c_r = self._fit_models(data, others, start=cal.motion_noise)
            held[int(r)] = replace(cal, motion_noise=n_r, change=c_r)
        err = np.full(data.runs.size, np.nan)
        sds = np.full(data.runs.size, np.nan)

        def held_out(i: int) -> tuple[float, float]:
            est = _estimate(
                data.features[i], held[int(data.runs[i])], parse_prior("uniform"), kappa=1.0
            )
            log_err = math.log(est.map) - math.log(float(data.true_gaps[i].sum()))
            return log_err, _density_log_sd(est.grid, est.posterior)

        # independent windows (their likelihoods compiled, without the GIL): in threads
        pairs = map_threads(held_out, range(data.runs.size), n_threads(self.n_jobs))
        for i, (log_err, sd_log) in enumerate(pairs):
            err[i], sds[i] = log_err, sd_log
        return err, sds

    def _summarise_spread(
        self, data: _GapData, err: FloatArray, sds: FloatArray, cal: ScanChangeCalibration
    ) -> None:
        """kappa, the bias, its standard error and the movement ranges at each window
        length, from the held-out errors (written into ``cal``)."""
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
    *,
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.0),
    **params: Any,
) -> ScanChangeCalibration:
    """The scan-change model of one LIDAR log with its velocity commands.

    The log's runs (:func:`_log_runs`: its recordings, or up to ``MAX_PARTS`` parts of
    one recording) are the runs of :class:`ScanChangeCalibrator`, so that its spread
    (kappa) and bias are measured on runs no fit saw; a log shorter than two parts is
    measured in-sample (too narrow in new runs: calibrate on longer logs).

    Parameters
    ----------
    frames : array [N, M]
        Ranges (m) of the M beams, NaN = missing.
    timestamps : array [N]
    commands : array [N, 2]
        Linear (m/s) and angular (rad/s) command at each frame.
    lidar : (float, float, float)
        (angle_min, angle_max, range_max) of the beams.
    lidar_mount : (float, float, float)
        Where the LIDAR sits on the base: (x forward, y left) in metres from its centre
        of rotation and its yaw in radians (ROS: the transform base_link -> the scans'
        frame).  Default: at the centre, facing forward.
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
        raise ValueError(
            "the efference-copy model needs >= 3 beams and angle_max > angle_min (a "
            "scanner whose angles decrease: its beams in reverse order and the two angles "
            "swapped)"
        )
    geometry = BeamGeometry(
        a_min, (a_max - a_min) / (y.shape[1] - 1), y.shape[1], r_max, lidar_mount
    )
    runs = [(y[a:b], t[a:b], c[a:b]) for a, b in itertools.pairwise(_log_runs(t))]
    return ScanChangeCalibrator(**params).fit(runs, geometry).calibration_


def _log_runs(timestamps: FloatArray) -> list[int]:
    """Where a calibration log's runs begin and end (frame numbers, first 0, last N).

    A log that breaks (:func:`~chronoception.perception.spacing.recording_starts`:
    recordings joined by ``concatenate_recordings``, or a recording that paused) has one
    run per recording: each is held out in turn, and no window spans a break.
    One unbroken recording is cut into up to ``MAX_PARTS`` consecutive parts of at least
    ``MIN_PART_S`` seconds.
    """
    t = timestamps
    starts = recording_starts(t) if t.size > 2 else np.zeros(0, dtype=np.intp)
    if starts.size:
        return [0, *starts.tolist(), t.size]
    duration = float(t[-1] - t[0])
    parts = int(max(1, min(MAX_PARTS, duration // MIN_PART_S)))
    edges = np.searchsorted(t, t[0] + duration * np.arange(parts + 1) / parts)
    edges[-1] = t.size
    return [int(v) for v in edges]

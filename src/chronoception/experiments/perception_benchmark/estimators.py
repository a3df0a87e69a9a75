"""The estimators under test, side by side: the paper's independent-beam model, the
library's GP recipe, the scan-change model with efference copy and the counting clock."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ...arrays import FloatArray, IntArray
from ...io import atomic_write_text
from ...perception import (
    Calibration,
    calibrate,
    concatenate_recordings,
    estimate_elapsed_time,
)
from ...perception.scan_change import (
    WINDOW_LENGTHS_S,
    ScanChangeCalibration,
    ScanChangeCalibrator,
    estimate_from_features,
    estimates_from_features,
    frames_geometry,
    scan_features,
)
from ...perception.scan_matching import BeamGeometry
from .suite import (
    Recording,
    Window,
)

__all__ = [
    "DEFAULT_ESTIMATORS",
    "QUICK_ESTIMATORS",
    "CountingEstimator",
    "EstimateValues",
    "Estimator",
    "OUWorldEstimator",
    "ScanChangeEstimator",
]


# ----------------------------------------------------------------------------- estimators
class Estimator(Protocol):
    """An elapsed-time estimator under test.

    ``fit`` learns from calibration recordings (with timestamps and commands);
    ``estimate`` returns (MAP or point estimate, 95 % low, 95 % high, posterior sd,
    Cramer-Rao sd, inflation) for one window (seconds; NaN where a model has none).  Estimators with the same ``fit_key`` share one fit per calibration variant.
    """

    @property
    def name(self) -> str: ...

    @property
    def fit_key(self) -> str: ...

    def fit(self, recordings: Sequence[Recording], cache: Path | None) -> Any: ...

    def estimate(self, fitted: Any, window: Window) -> EstimateValues: ...


#: What an estimator returns for one window: (MAP, 95 % low, 95 % high, posterior sd,
#: Cramer-Rao sd, inflation, outside calibration (1.0 / 0.0)).
EstimateValues = tuple[float, float, float, float, float, float, float]


def _values(est: Any) -> EstimateValues:
    """The :data:`EstimateValues` of an :class:`~chronoception.perception.ElapsedTimeEstimate`."""
    return (
        float(est.map),
        float(est.interval95[0]),
        float(est.interval95[1]),
        float(est.sd),
        float(est.crb_sd),
        float(est.inflation),
        float(est.outside_calibration),
    )


def _beams(n_sensors: int, beam_angles: FloatArray | None, beam_step: int) -> IntArray:
    """Every ``beam_step``-th beam of a LIDAR; every sensor of anything else."""
    if beam_angles is None:
        return np.arange(n_sensors)
    return np.arange(0, n_sensors, beam_step)


@dataclass(frozen=True)
class OUWorldEstimator:
    """The OU model of the library: REML per beam (``n_terms`` OU terms, several runs
    joined by ``concatenate_recordings``), every ``beam_step``-th beam, as ``robot-study``.

    ``dependence="independent"`` is the paper's independent-beam model; ``"auto"`` the
    library's default (the sandwich-corrected posterior).
    """

    name: str
    dependence: str = "auto"
    n_terms: int | str = 2
    beam_step: int = 8

    @property
    def fit_key(self) -> str:
        return f"ou-{self.n_terms}-step{self.beam_step}"

    def fit(self, recordings: Sequence[Recording], cache: Path | None) -> Calibration:
        if cache is not None and cache.exists():
            return Calibration.from_json(cache.read_text())
        beams = _beams(recordings[0].frames.shape[1], recordings[0].beam_angles, self.beam_step)
        y, t = concatenate_recordings([(r.frames[:, beams], r.timestamps) for r in recordings])
        text = calibrate(y, t, n_terms=self.n_terms).to_json(indent=None)
        if cache is not None:
            atomic_write_text(cache, text)
        # the model is what its file holds (score windows are stored to 6 digits), so
        # that a cached run gives the same rows
        return Calibration.from_json(text)

    def estimate(self, fitted: Calibration, window: Window) -> EstimateValues:
        beams = _beams(window.frames.shape[1], window.beam_angles, self.beam_step)
        est = estimate_elapsed_time(window.frames[:, beams], fitted, dependence=self.dependence)
        return _values(est)


@dataclass(frozen=True)
class CountingEstimator:
    """The counting clock: frames recorded x the calibration log's mean frame spacing.

    It reads the number of frames in the window - a clock - and is the reference that
    perception is compared against, not a perception method.  Its 95 % interval is
    +-half a frame spacing.
    """

    name: str = "counting"
    fit_key: str = "counting"

    def fit(self, recordings: Sequence[Recording], cache: Path | None) -> float:
        gaps = np.concatenate([np.diff(r.timestamps) for r in recordings])
        return float(gaps.mean())

    def estimate(self, fitted: float, window: Window) -> EstimateValues:
        tau = (window.n_recorded - 1) * fitted
        return tau, tau - 0.5 * fitted, tau + 0.5 * fitted, math.nan, math.nan, math.nan, 0.0


@dataclass
class ScanChangeEstimator:
    """The scan-change model with efference copy (:mod:`chronoception.perception.scan_change`).

    Worlds without commands or beam geometry (the OU world) fall back to ``fallback``.
    The scan-matching features of a window do not depend on the calibration, so they are
    computed once per window (``Window.key``) and kept (``_features``: estimators that
    share the dict share them).  ``narrow``: the estimate's ``narrow=True``.  A pair made
    by :func:`_with_narrowed` also shares ``_narrowed``: the default then computes each
    window's posterior once for both intervals and leaves the narrowed one there for its
    twin, which runs after it on the same windows and calibration.
    """

    name: str = "scan-change"
    use_change: bool = True
    narrow: bool = False
    #: calibration windows (:class:`~chronoception.perception.ScanChangeCalibrator`)
    window_lengths_s: tuple[float, ...] = WINDOW_LENGTHS_S
    max_windows: int = 30
    fallback: OUWorldEstimator = field(
        default_factory=lambda: OUWorldEstimator("gp-default", dependence="auto")
    )
    _features: dict[tuple[str, float, int], Any] = field(default_factory=dict, repr=False)
    _narrowed: dict[tuple[str, float, int], Any] | None = field(default=None, repr=False)

    @property
    def fit_key(self) -> str:
        lengths = "-".join(f"{v:g}" for v in self.window_lengths_s)
        # v3: overlapping calibration windows, kappa (< 1 recorded, used only with
        # narrow=True), the bias's standard error, movement ranges (outside_calibration)
        return f"scan-change-v3-{int(self.use_change)}-w{lengths}-n{self.max_windows}"

    def fit(self, recordings: Sequence[Recording], cache: Path | None) -> Any:
        first = recordings[0]
        if first.commands is None or first.beam_angles is None:
            return self.fallback.fit(recordings, cache)
        if cache is not None and cache.exists():
            return ScanChangeCalibration.from_json(cache.read_text())
        geometry = BeamGeometry.from_angles(
            first.beam_angles, range_max=first.range_max, mount=first.lidar_mount
        )
        runs = [(r.frames, r.timestamps, r.commands) for r in recordings]
        calibrator = ScanChangeCalibrator(
            use_change=self.use_change,
            window_lengths_s=self.window_lengths_s,
            max_windows=self.max_windows,
        )
        cal = calibrator.fit(runs, geometry).calibration_  # type: ignore[arg-type]
        text = cal.to_json(indent=None)
        if cache is not None:
            atomic_write_text(cache, text)
        return ScanChangeCalibration.from_json(text)

    def estimate(self, fitted: Any, window: Window) -> EstimateValues:
        if not isinstance(fitted, ScanChangeCalibration):
            return self.fallback.estimate(fitted, window)
        if window.commands is None:
            raise ValueError("the scan-change model needs the robot's commands")
        feats = self._features.get(window.key) if window.key[0] else None
        if feats is None:
            # the test LIDAR's own range limit (a LaserScan says it): its misses are misses
            feats = scan_features(
                window.frames,
                window.commands,
                frames_geometry(
                    fitted, window.range_max if math.isfinite(window.range_max) else None
                ),
                scale_m=fitted.scale_m,
                change_threshold_m=fitted.change_threshold_m,
            )
            if window.key[0]:
                self._features[window.key] = feats
        shared = self._narrowed if window.key[0] else None
        if shared is not None and self.narrow:
            # the default's posterior of this window with this calibration, narrowed
            left = shared.pop(window.key, None)
            if left is not None and left[0] is fitted:
                return left[1]  # type: ignore[no-any-return]
        if shared is not None and not self.narrow:
            est, narrowed = estimates_from_features(feats, fitted, narrow=(False, True))
            shared[window.key] = (fitted, _values(narrowed))
        else:
            est = estimate_from_features(feats, fitted, narrow=self.narrow)
        return _values(est)


def _with_narrowed(default: ScanChangeEstimator) -> tuple[ScanChangeEstimator, ...]:
    """``default`` and its ``narrow=True`` twin (``scan-change-narrow``): the same
    calibration (fit key), the same windows' features and posteriors; only the interval
    differs."""
    # replace() passes the dicts themselves on: the pair shares _features and _narrowed
    first = replace(default, _narrowed={})
    return first, replace(first, name=f"{default.name}-narrow", narrow=True)


#: The estimators side by side: the paper's independent-beam model, the library's GP
#: recipe (the sandwich-corrected posterior, the default without commands), the
#: scan-change model with efference copy (the default with commands), the same with
#: ``narrow=True`` (``estimate --narrow``) and the clock.
DEFAULT_ESTIMATORS: tuple[Estimator, ...] = (
    OUWorldEstimator("paper-independent", dependence="independent"),
    OUWorldEstimator("gp-default", dependence="auto"),
    *_with_narrowed(ScanChangeEstimator("scan-change")),
    CountingEstimator(),
)

#: The same estimators for :meth:`BenchmarkConfig.quick`: the scan-change model
#: calibrated on fewer, shorter windows (the quick run's intervals).
QUICK_ESTIMATORS: tuple[Estimator, ...] = (
    *DEFAULT_ESTIMATORS[:2],
    *_with_narrowed(
        ScanChangeEstimator("scan-change", window_lengths_s=(2.0, 10.0), max_windows=8)
    ),
    CountingEstimator(),
)

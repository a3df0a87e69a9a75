"""A perception benchmark over many worlds: does perceived time hold where it was not tuned?

The robot study (:mod:`.worlds_study`) measures the estimator in the one world it was
tuned in.  This benchmark measures it where users' robots differ: room size and
clutter, number and speed of the moving obstacles, the robot's behaviour (wandering,
turning in place, stop-and-go, wall-following), its speed, beam noise and dropouts -
plus the synthetic OU world, the paper's own model of the data.

Protocol, the same for every variant and estimator:

* **Calibration**: ``calibration_runs`` recordings of ``calibration_s`` each, after a
  warm-up of ``warmup_s`` (a world just reset changes faster than one that has been
  running), with timestamps and, for the robot, its velocity commands.
* **Test**: ``test_runs`` *new* recordings (seeds no calibration used; variants whose
  layout is drawn per run get new rooms too), ``test_run_s`` each after the warm-up.
  From each, windows of every interval (2-30 s) are cut, evenly spread (as few
  overlaps as the recording allows), ``windows // test_runs`` per run; an estimator sees
  the N = ``n_frames`` real frames nearest an even grid of the window (and the commands
  at those frames), never timestamps or the number of frames recorded (only the
  counting clock, the reference that *is* a clock, reads that).
* **Matched**: each variant is calibrated on its own recordings and tested on its own
  new runs.  **Held-out** (``transfers``): calibrated on one variant, tested on the new
  runs of another that no calibration saw - the same windows as that variant's matched
  rows, so the two sit side by side.
* **Statistics** per (test variant, calibration, estimator, interval): mean and median
  relative error, CV, 95 % coverage and the mean relative width of the interval, each
  with a standard error from a bootstrap over *runs* (the windows of one run are
  dependent: they share its room, paths and how busy it is).

Everything is seeded (one ``seed``; every recording's seed derives from it, the
variant's name, its role and index) and deterministic.  ``cache_dir`` keeps the
recordings (npz) and fitted models, so that estimators can be compared without
simulating again; a cached and an uncached run give identical rows.

:func:`run_perception_benchmark` returns data only (:class:`BenchmarkResult`: summary
rows, the estimate of every window); :func:`benchmark_figure` draws it.
"""

from __future__ import annotations

import csv
import hashlib
import io as _io
import json
import math
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..arrays import FloatArray, IntArray
from ..executor import map_unordered
from ..io import atomic_write_bytes, atomic_write_text, json_ready
from ..perception import (
    Calibration,
    calibrate,
    concatenate_recordings,
    estimate_elapsed_time,
    nearest_frames,
)
from ..perception.scan_change import (
    WINDOW_LENGTHS_S,
    ScanChangeCalibration,
    ScanChangeCalibrator,
    estimate_from_features,
    scan_features,
)
from ..perception.scan_matching import BeamGeometry
from ..worlds import OUWorld, OUWorldConfig, RobotWorld, RobotWorldConfig
from .time_study import ROW_FIELDS as TIME_ROW_FIELDS
from .time_study import WindowEstimates, time_estimation_row

__all__ = [
    "CELL_FIELDS",
    "DEFAULT_ESTIMATORS",
    "DEFAULT_SUITE",
    "DEFAULT_TRANSFERS",
    "HELDOUT_SUITE",
    "HELDOUT_TRANSFERS",
    "QUICK_ESTIMATORS",
    "ROW_FIELDS",
    "TABLE_FIELDS",
    "BenchmarkConfig",
    "BenchmarkResult",
    "CountingEstimator",
    "Estimator",
    "OUWorldEstimator",
    "Recording",
    "ScanChangeEstimator",
    "Variant",
    "Window",
    "benchmark_figure",
    "benchmark_table",
    "cut_windows",
    "record_variant",
    "run_perception_benchmark",
    "summarise",
    "write_benchmark",
]


# ----------------------------------------------------------------------------- worlds
@dataclass(frozen=True)
class Variant:
    """One world of the suite: a name, what it stands for, and its configuration."""

    name: str
    description: str
    world: RobotWorldConfig | OUWorldConfig


def _robot(**changes: Any) -> RobotWorldConfig:
    return replace(RobotWorldConfig(), **changes)


#: The suite.  The default robot world and eleven variants of it that differ in one or
#: two things users' robots differ in, and the OU world.  Fixed before any estimator was
#: run on it (``docs``: never tune the world to the method).
DEFAULT_SUITE: tuple[Variant, ...] = (
    Variant("default", "the default robot world: one furnished 8 x 6 m room", _robot()),
    Variant(
        "layouts",
        "the default room kind, a new furniture layout in every run",
        _robot(layout_seed=None),
    ),
    Variant(
        "large-room",
        "a 14 x 10 m room, 16 pieces of furniture, 5 moving obstacles, new layouts",
        _robot(
            room_size_m=(14.0, 10.0), n_static_obstacles=16, n_moving_obstacles=5, layout_seed=None
        ),
    ),
    Variant(
        "cluttered",
        "the 8 x 6 m room with 18 small pieces of furniture (0.1-0.3 m), new layouts",
        _robot(n_static_obstacles=18, static_obstacle_size_m=(0.1, 0.3), layout_seed=None),
    ),
    Variant(
        "crowd",
        "6 moving obstacles at 1.2 m/s (the default: 3 at 0.8 m/s)",
        _robot(n_moving_obstacles=6, obstacle_speed_m_s=1.2),
    ),
    Variant("static", "no moving obstacles: only the robot moves", _robot(n_moving_obstacles=0)),
    Variant(
        "turn",
        "the robot turns in place (0.6 rad/s plus its random steering)",
        _robot(robot_behaviour="turn", robot_turn_rate_rad_s=0.6),
    ),
    Variant(
        "stop-and-go",
        "the robot wanders and stands still (drives 4 s, stands 2 s on average)",
        _robot(robot_behaviour="stop-and-go"),
    ),
    Variant(
        "wall-follow",
        "the robot follows the walls 0.4 m from them",
        _robot(robot_behaviour="wall-follow"),
    ),
    Variant(
        "slow",
        "the robot at 0.5x speed (0.3 m/s), obstacles as default",
        _robot(robot_speed_m_s=0.3),
    ),
    Variant(
        "fast", "the robot at 2x speed (1.2 m/s), obstacles as default", _robot(robot_speed_m_s=1.2)
    ),
    Variant(
        "noisy",
        "range noise 5 cm (default 1 cm) and 10 % of the beams drop out on each scan",
        _robot(noise_sd_m=0.05, dropout_prob=0.1),
    ),
    Variant(
        "ou",
        "the synthetic OU world: 15 independent OU sensors (the paper's model)",
        OUWorldConfig(),
    ),
)

#: Held-out pairs (calibration variant, test variant): a robot calibrated once in the
#: default world, then used where the world or its behaviour differ.  default -> slow /
#: fast is the robot's speed at 0.5x / 2x its calibration speed, obstacles unchanged.
DEFAULT_TRANSFERS: tuple[tuple[str, str], ...] = tuple(
    ("default", v.name) for v in DEFAULT_SUITE if v.name not in ("default", "ou")
)


#: Held-out worlds, tested only from the default calibration and never calibrated on.
#: Defined (2026-12-15, 15:30 UTC) after the scan-change model's settings were chosen and
#: before it or any other estimator was run on them: none of these worlds informed a
#: setting.  Each differs from the default in one or two things users' robots differ
#: in that the suite above does not vary.
HELDOUT_SUITE: tuple[Variant, ...] = (
    Variant(
        "small-room",
        "a 5 x 4 m room with 3 pieces of furniture and 2 moving obstacles, new layouts",
        _robot(
            room_size_m=(5.0, 4.0), n_static_obstacles=3, n_moving_obstacles=2, layout_seed=None
        ),
    ),
    Variant("scan-10hz", "the LIDAR scans at 10 Hz (the default: 20 Hz)", _robot(rate_hz=10.0)),
    Variant(
        "worn-wheels",
        "the base executes 90 % of its commanded speeds (worn wheels; commands unchanged)",
        _robot(actuation_scale=0.9),
    ),
    Variant(
        "busy-wall-follow",
        "wall-following among 6 moving obstacles at 1.2 m/s",
        _robot(robot_behaviour="wall-follow", n_moving_obstacles=6, obstacle_speed_m_s=1.2),
    ),
    Variant(
        "circling",
        "the robot wanders with a steady 0.4 rad/s turn added (it drives in loops)",
        _robot(robot_turn_rate_rad_s=0.4),
    ),
    Variant(
        "jerky-steering",
        "steering noise 1.0 rad/s with a 0.2 s correlation time (default 0.5 rad/s, 0.5 s)",
        _robot(steering_sd_rad_s=1.0, steering_time_s=0.2),
    ),
    Variant(
        "large-stop-and-go",
        "stop-and-go (drives 6 s, stands 3 s) at 0.4 m/s in a 14 x 10 m room, new layouts",
        _robot(
            robot_behaviour="stop-and-go",
            stop_and_go_mean_s=(6.0, 3.0),
            robot_speed_m_s=0.4,
            room_size_m=(14.0, 10.0),
            n_static_obstacles=16,
            layout_seed=None,
        ),
    ),
    Variant(
        "dusty-lidar",
        "range noise 3 cm and 30 % of the beams drop out on each scan",
        _robot(noise_sd_m=0.03, dropout_prob=0.3),
    ),
)

#: Every held-out world is tested from the default calibration.
HELDOUT_TRANSFERS: tuple[tuple[str, str], ...] = tuple(("default", v.name) for v in HELDOUT_SUITE)


# ----------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Recording:
    """One recorded run: timestamps [n] (s), frames [n, M], and for the robot its velocity
    commands [n, 2] (``COMMAND_NAMES``), the beam angles [M] (rad, robot frame) and the
    LIDAR's range limit (m; readings there are misses)."""

    timestamps: FloatArray
    frames: FloatArray
    commands: FloatArray | None = None
    beam_angles: FloatArray | None = None
    range_max: float = math.inf


@dataclass(frozen=True)
class Window:
    """What an estimator sees of one test interval.

    ``frames`` [N, M] are the N real frames nearest an even grid of the window and
    ``commands`` [N, 2] the robot's commands at those frames (None without commands).
    ``true_s`` is the time between the first and the last of them.  ``n_recorded``,
    the number of frames the window holds, is a clock: only the counting baseline reads it.
    """

    frames: FloatArray
    commands: FloatArray | None
    beam_angles: FloatArray | None
    true_s: float
    run: int
    n_recorded: int
    range_max: float = math.inf
    key: tuple[str, float, int] = ("", 0.0, 0)
    """(test variant, interval, index): the same window whatever the calibration, so that
    estimators may keep what they compute from it once."""


def _seed(seed: int, name: str, role: int, index: int) -> int:
    """A 32-bit seed for recording ``index`` of ``role`` (0 calibration, 1 test) of a variant."""
    ss = np.random.SeedSequence([seed, zlib.crc32(name.encode()), role, index])
    return int(ss.generate_state(1)[0])


def _world_key(variant: Variant) -> str:
    return hashlib.sha256(repr(variant.world).encode()).hexdigest()[:12]


def _range_max(world: RobotWorldConfig | OUWorldConfig) -> float:
    return float(world.range_max_m) if isinstance(world, RobotWorldConfig) else math.inf


def record_variant(
    variant: Variant,
    seeds: Sequence[int],
    duration_s: float,
    warmup_s: float,
    cache_dir: Path | None = None,
) -> list[Recording]:
    """One recording per seed (reset, warm-up dropped, ``duration_s`` recorded).

    With ``cache_dir`` the recordings are read from / written to
    ``cache_dir/recordings`` (npz, float64: a cached recording is the same bits).
    """
    world_cfg = variant.world
    out: list[Recording] = []
    robot: RobotWorld | None = None
    synthetic: OUWorld | None = None
    for seed in seeds:
        path = None
        if cache_dir is not None:
            key = f"{variant.name}-{_world_key(variant)}-{seed}-{duration_s:g}-{warmup_s:g}.npz"
            path = Path(cache_dir) / "recordings" / key
            if path.exists():
                with np.load(path) as data:
                    out.append(
                        Recording(
                            data["t"],
                            data["frames"],
                            data["commands"] if "commands" in data else None,
                            data["beam_angles"] if "beam_angles" in data else None,
                            _range_max(world_cfg),
                        )
                    )
                continue
        if isinstance(world_cfg, RobotWorldConfig):
            robot = robot or RobotWorld(world_cfg)
            robot.reset(seed)
            if warmup_s > 0:
                robot.advance(warmup_s)
            t, frames, commands = robot.advance_with_commands(duration_s)
            rec = Recording(t, frames, commands, robot.beam_angles.copy(), robot.range_max)
        else:
            synthetic = synthetic or world_cfg.build()
            synthetic.reset(seed)
            if warmup_s > 0:
                synthetic.advance(warmup_s)
            t, frames = synthetic.advance(duration_s)
            rec = Recording(t, frames)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            arrays: dict[str, FloatArray] = {"t": rec.timestamps, "frames": rec.frames}
            if rec.commands is not None:
                arrays["commands"] = rec.commands
            if rec.beam_angles is not None:
                arrays["beam_angles"] = rec.beam_angles
            buf = _io.BytesIO()
            np.savez(buf, **arrays)  # type: ignore[arg-type]
            atomic_write_bytes(path, buf.getvalue())
        out.append(rec)
    return out


def cut_windows(
    runs: Sequence[Recording], tau_s: float, count: int, n_frames: int, name: str = ""
) -> list[Window]:
    """``count`` windows of ``tau_s`` seconds spread evenly over the runs (the same number
    from each, up to one), starting and ending on recorded frames, each reduced to the
    ``n_frames`` real frames nearest an even grid."""
    per_run = [count // len(runs) + (i < count % len(runs)) for i in range(len(runs))]
    out: list[Window] = []
    for r, (rec, k) in enumerate(zip(runs, per_run, strict=True)):
        t = rec.timestamps
        dt = float(np.median(np.diff(t)))
        span = round(tau_s / dt)  # frames gaps in the window
        last_start = t.size - 1 - span
        if last_start < 0:
            raise ValueError(f"test recordings of {t[-1] - t[0]:g} s are too short for {tau_s:g} s")
        for lo in (int(v) for v in np.rint(np.linspace(0, last_start, k))):
            hi = lo + span + 1
            idx = lo + nearest_frames(hi - lo, n_frames)
            out.append(
                Window(
                    frames=rec.frames[idx],
                    commands=None if rec.commands is None else rec.commands[idx],
                    beam_angles=rec.beam_angles,
                    true_s=float(t[idx[-1]] - t[idx[0]]),
                    run=r,
                    n_recorded=hi - lo,
                    range_max=rec.range_max,
                    key=(name, float(tau_s), len(out)),
                )
            )
    return out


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
    computed once per window (``Window.key``) and kept.
    """

    name: str = "scan-change"
    use_change: bool = True
    #: calibration windows (:class:`~chronoception.perception.ScanChangeCalibrator`)
    window_lengths_s: tuple[float, ...] = WINDOW_LENGTHS_S
    max_windows: int = 30
    fallback: OUWorldEstimator = field(
        default_factory=lambda: OUWorldEstimator("gp-default", dependence="auto")
    )
    _features: dict[tuple[str, float, int], Any] = field(default_factory=dict, repr=False)

    @property
    def fit_key(self) -> str:
        lengths = "-".join(f"{v:g}" for v in self.window_lengths_s)
        # v3: overlapping calibration windows, kappa may narrow, the bias's standard
        # error (not the bias) in the variance, movement ranges (outside_calibration)
        return f"scan-change-v3-{int(self.use_change)}-w{lengths}-n{self.max_windows}"

    def fit(self, recordings: Sequence[Recording], cache: Path | None) -> Any:
        first = recordings[0]
        if first.commands is None or first.beam_angles is None:
            return self.fallback.fit(recordings, cache)
        if cache is not None and cache.exists():
            return ScanChangeCalibration.from_json(cache.read_text())
        geometry = BeamGeometry.from_angles(first.beam_angles, range_max=first.range_max)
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
            feats = scan_features(
                window.frames,
                window.commands,
                fitted.geometry,
                scale_m=fitted.scale_m,
                change_threshold_m=fitted.change_threshold_m,
            )
            if window.key[0]:
                self._features[window.key] = feats
        est = estimate_from_features(feats, fitted)
        return _values(est)


#: The estimators side by side: the paper's independent-beam model, the library's GP
#: recipe (the sandwich-corrected posterior, the default without commands), the
#: scan-change model with efference copy (the default with commands) and the clock.
DEFAULT_ESTIMATORS: tuple[Estimator, ...] = (
    OUWorldEstimator("paper-independent", dependence="independent"),
    OUWorldEstimator("gp-default", dependence="auto"),
    ScanChangeEstimator("scan-change"),
    CountingEstimator(),
)

#: The same estimators for :meth:`BenchmarkConfig.quick`: the scan-change model
#: calibrated on fewer, shorter windows (the quick run's intervals).
QUICK_ESTIMATORS: tuple[Estimator, ...] = (
    *DEFAULT_ESTIMATORS[:2],
    ScanChangeEstimator("scan-change", window_lengths_s=(2.0, 10.0), max_windows=8),
    CountingEstimator(),
)


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class BenchmarkConfig:
    """Sizes of the benchmark (defaults: the full run)."""

    seed: int = 0
    calibration_runs: int = 4
    calibration_s: float = 300.0
    warmup_s: float = 60.0
    test_runs: int = 20
    test_run_s: float = 100.0
    n_frames: int = 60
    windows: int = 60
    intervals_s: tuple[float, ...] = (2.0, 5.0, 10.0, 20.0, 30.0)
    variants: tuple[Variant, ...] = DEFAULT_SUITE
    #: worlds that are only tested (never calibrated on, no matched row)
    heldout: tuple[Variant, ...] = HELDOUT_SUITE
    transfers: tuple[tuple[str, str], ...] = DEFAULT_TRANSFERS + HELDOUT_TRANSFERS
    bootstrap: int = 1000
    #: fits of estimators (calibrations) and recordings are kept here when given
    cache_dir: Path | None = None

    def __post_init__(self) -> None:
        names = [v.name for v in self.variants]
        tested = names + [v.name for v in self.heldout]
        if len(set(tested)) != len(tested):
            raise ValueError("variant names must be unique")
        for cal, test in self.transfers:
            if cal not in names or test not in tested:
                raise ValueError(f"transfer {cal!r} -> {test!r} names a variant not in the suite")
        if self.test_runs < 1 or self.calibration_runs < 1 or self.windows < 1:
            raise ValueError("'test_runs', 'calibration_runs' and 'windows' must be >= 1")
        if max(self.intervals_s) > self.test_run_s:
            raise ValueError("test runs are shorter than the longest interval")

    @classmethod
    def quick(cls, seed: int = 0, cache_dir: Path | None = None) -> BenchmarkConfig:
        """A small run for tests: two robot variants and the OU world, one transfer."""
        small = RobotWorldConfig(n_beams=48)
        suite = (
            Variant("default", "default robot world, 48 beams", small),
            Variant(
                "turn",
                "turning in place, 48 beams",
                replace(small, robot_behaviour="turn", robot_turn_rate_rad_s=0.6),
            ),
            Variant("ou", "synthetic OU world, 6 sensors", OUWorldConfig(n_sensors=6)),
        )
        return cls(
            seed=seed,
            calibration_runs=2,
            calibration_s=60.0,
            warmup_s=5.0,
            test_runs=3,
            test_run_s=25.0,
            windows=6,
            intervals_s=(2.0, 10.0),
            variants=suite,
            heldout=(),
            transfers=(("default", "turn"),),
            bootstrap=100,
            cache_dir=cache_dir,
        )


# ----------------------------------------------------------------------------- statistics
#: The fields of a summary row, in order: the cell (test variant, calibration variant,
#: estimator) and then the one time-estimation row schema of the package
#: (:data:`.time_study.ROW_FIELDS`: ``true_s``, ``n_trials``, ``rel_error``, ``cv``,
#: ``coverage95`` ... and their ``*_boot_se``, bootstrap over runs).
CELL_FIELDS: tuple[str, ...] = ("variant", "calibrated_on", "matched", "estimator")
#: ``outside_calibration_share``: the share of the windows whose own movement lies outside
#: what the calibration saw (``ElapsedTimeEstimate.outside_calibration``).
ROW_FIELDS: tuple[str, ...] = CELL_FIELDS + TIME_ROW_FIELDS + ("outside_calibration_share",)

#: Columns of the CSV table (``perception_benchmark.csv``): the cell and the statistics
#: a reader compares.
TABLE_FIELDS: tuple[str, ...] = (
    *CELL_FIELDS,
    "true_s",
    "n_trials",
    "n_failed",
    "n_runs",
    "mean_s",
    "rel_error",
    "rel_error_boot_se",
    "median_rel_error",
    "median_rel_error_boot_se",
    "cv",
    "cv_boot_se",
    "coverage95",
    "coverage95_boot_se",
    "rel_width95",
    "rel_width95_boot_se",
    "outside_calibration_share",
)


def summarise(
    values: FloatArray,
    windows: Sequence[Window],
    tau_s: float,
    rate_hz: float,
    n_boot: int,
    rng: np.random.Generator,
) -> dict[str, float]:
    """One :data:`.time_study.ROW_FIELDS` row of the windows of one interval.

    ``values`` [n, 6 or 7]: (MAP, 95 % low, 95 % high, posterior sd, Cramer-Rao sd,
    inflation) per window, NaN where the estimate failed (dropped, counted in
    ``n_failed``).  A window spans ``true_s`` between its first and last frame, which
    is ``tau_s`` up to rounding; every estimate is scaled by ``tau_s / true_s`` so that
    its relative error is the window's own.  The bootstrap resamples whole runs.
    """
    true = np.array([w.true_s for w in windows], dtype=np.float64)
    scale = tau_s / true
    est = WindowEstimates(
        map_s=values[:, 0] * scale,
        low95_s=values[:, 1] * scale,
        high95_s=values[:, 2] * scale,
        crb_sd_s=values[:, 4] * scale,
        posterior_sd_s=values[:, 3] * scale,
        inflation=values[:, 5].copy(),
        counting_clock_s=np.array([(w.n_recorded - 1) / rate_hz for w in windows]) * scale,
        run=np.array([w.run for w in windows], dtype=np.intp),
    )
    ok = np.isfinite(est.map_s) & np.isfinite(est.low95_s) & np.isfinite(est.high95_s)
    est = replace(est, map_s=np.where(ok, est.map_s, np.nan))
    return time_estimation_row(float(tau_s), est, n_boot, rng)


# ----------------------------------------------------------------------------- run
@dataclass
class BenchmarkResult:
    """What :func:`run_perception_benchmark` measured.

    ``rows``: one dict per (test variant, calibration variant, estimator, interval) with
    the fields :data:`ROW_FIELDS` (``matched`` True when the test variant is the
    calibration variant; the statistics as :func:`.time_study.time_estimation_row`:
    ``rel_error`` = mean / true - 1, ``median_rel_error``, ``cv`` = sd / mean,
    ``coverage95``, ``rel_width95``, each with ``*_boot_se``, a bootstrap over runs).
    ``estimates``: one dict per window (``variant``, ``calibrated_on``, ``estimator``,
    ``interval_s``, ``run``, ``true_s``, ``estimate_s``, ``low_s``, ``high_s``,
    ``wall_s``).  ``fit_s``: wall time of each fit, by ``calibration variant /
    fit_key``; ``task_s``: wall time of each task (``fit/<variant>``, ``test/<variant>``).
    """

    rows: list[dict[str, Any]]
    estimates: list[dict[str, Any]]
    fit_s: dict[str, float] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    run_time_s: float = 0.0
    task_s: dict[str, float] = field(default_factory=dict)


def _fit_path(cfg: BenchmarkConfig, variant: Variant, fit_key: str) -> Path | None:
    if cfg.cache_dir is None:
        return None
    path = (
        Path(cfg.cache_dir)
        / "fits"
        / f"{variant.name}-{_world_key(variant)}-{_cal_key(cfg)}-{fit_key}.json"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _fit_task(
    item: tuple[BenchmarkConfig, str, Sequence[Estimator]],
) -> tuple[dict[str, Any], dict[str, float]]:
    """Record one variant's calibration runs once and fit every estimator on them."""
    cfg, name, estimators = item
    variant = next(v for v in cfg.variants if v.name == name)
    cache = None if cfg.cache_dir is None else Path(cfg.cache_dir)
    seeds = [_seed(cfg.seed, name, 0, r) for r in range(cfg.calibration_runs)]
    recordings = record_variant(variant, seeds, cfg.calibration_s, cfg.warmup_s, cache)
    models: dict[str, Any] = {}
    times: dict[str, float] = {}
    for est in estimators:
        if est.fit_key in models:
            continue
        fallback = getattr(est, "fallback", None)
        if recordings[0].commands is None and getattr(fallback, "fit_key", None) in models:
            # a model that falls back where the world has no commands: the fallback's fit
            models[est.fit_key] = models[fallback.fit_key]  # type: ignore[union-attr]
            continue
        t0 = time.perf_counter()
        models[est.fit_key] = est.fit(recordings, _fit_path(cfg, variant, est.fit_key))
        times[f"{name}/{est.fit_key}"] = time.perf_counter() - t0
    return models, times


def _test_task(
    item: tuple[BenchmarkConfig, str, list[tuple[str, dict[str, Any]]], Sequence[Estimator]],
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Record one variant's test runs once and estimate every window with every
    estimator, for each calibration that is tested on it (matched first)."""
    cfg, test_name, targets, estimators = item
    variant = next(v for v in cfg.variants + cfg.heldout if v.name == test_name)
    cache = None if cfg.cache_dir is None else Path(cfg.cache_dir)
    seeds = [_seed(cfg.seed, test_name, 1, r) for r in range(cfg.test_runs)]
    runs = record_variant(variant, seeds, cfg.test_run_s, cfg.warmup_s, cache)
    rate_hz = 1.0 / float(np.median(np.diff(runs[0].timestamps)))
    rows: list[dict[str, Any]] = []
    estimates: list[dict[str, Any]] = []
    for tau in cfg.intervals_s:
        windows = cut_windows(runs, tau, cfg.windows, cfg.n_frames, test_name)
        for cal_name, models in targets:
            for est in estimators:
                model = models[est.fit_key]
                vals = np.full((len(windows), 7), np.nan)
                for w, win in enumerate(windows):
                    t0 = time.perf_counter()
                    try:
                        vals[w] = est.estimate(model, win)
                    except ValueError:
                        pass  # counted as failed
                    estimates.append(
                        {
                            "variant": test_name,
                            "calibrated_on": cal_name,
                            "estimator": est.name,
                            "interval_s": tau,
                            "run": win.run,
                            "true_s": win.true_s,
                            "estimate_s": float(vals[w, 0]),
                            "low_s": float(vals[w, 1]),
                            "high_s": float(vals[w, 2]),
                            "outside_calibration": bool(vals[w, 6] == 1.0),
                            "wall_s": time.perf_counter() - t0,
                        }
                    )
                rng = np.random.default_rng(
                    _seed(cfg.seed, f"{test_name}|{cal_name}|{est.name}", 2, int(tau * 1000))
                )
                stats = summarise(vals, windows, tau, rate_hz, cfg.bootstrap, rng)
                done = np.isfinite(vals[:, 6])
                stats["outside_calibration_share"] = (
                    float(np.mean(vals[done, 6])) if done.any() else math.nan
                )
                cell = {
                    "variant": test_name,
                    "calibrated_on": cal_name,
                    "matched": cal_name == test_name,
                    "estimator": est.name,
                }
                rows.append({k: (cell | stats)[k] for k in ROW_FIELDS})
    return rows, estimates


def run_perception_benchmark(
    cfg: BenchmarkConfig,
    estimators: Sequence[Estimator] = DEFAULT_ESTIMATORS,
    progress: Callable[[str], None] | None = None,
    *,
    workers: int = 1,
    engine: str = "local",
) -> BenchmarkResult:
    """Run every estimator on every variant (matched) and every transfer (held-out).

    Two stages, each parallel over variants (:func:`chronoception.executor.map_unordered`,
    ``workers`` processes): every calibration variant's runs are recorded once and every
    estimator fitted on them; then every test variant's runs are recorded once and all
    its windows estimated by every calibration tested on it.  The rows do not depend on
    ``workers`` or the engine (each task is seeded by its variant alone; rows are put in
    suite order).
    """
    start = time.perf_counter()
    say = progress or (lambda _msg: None)
    order = [v.name for v in cfg.variants + cfg.heldout]
    matched = [v.name for v in cfg.variants]
    pairs = [(n, n) for n in matched] + [(c, t) for c, t in cfg.transfers if c != t]
    cal_variants = sorted({c for c, _ in pairs}, key=order.index)

    models: dict[str, dict[str, Any]] = {}
    fit_s: dict[str, float] = {}
    task_s: dict[str, float] = {}
    fit_items = [(cfg, name, tuple(estimators)) for name in cal_variants]
    t0 = time.perf_counter()
    for i, ((fitted, times), seconds) in map_unordered(_Timed(_fit_task), fit_items, engine=engine, workers=workers):  # fmt: skip
        name = cal_variants[i]
        models[name] = fitted
        fit_s.update(times)
        task_s[f"fit/{name}"] = seconds
        say(f"fitted {name} ({seconds:.0f} s; {time.perf_counter() - t0:.0f} s so far)")

    test_names = [n for n in order if any(t == n for _, t in pairs)]
    test_items = [
        (cfg, n, [(c, models[c]) for c, t in pairs if t == n], tuple(estimators))
        for n in test_names
    ]
    by_test: dict[str, tuple[list[dict[str, Any]], list[dict[str, Any]]]] = {}
    for i, (result, seconds) in map_unordered(_Timed(_test_task), test_items, engine=engine, workers=workers):  # fmt: skip
        by_test[test_names[i]] = result
        task_s[f"test/{test_names[i]}"] = seconds
        say(f"tested {test_names[i]} ({seconds:.0f} s; {time.perf_counter() - t0:.0f} s so far)")
    rows = [r for n in test_names for r in by_test[n][0]]
    estimates = [e for n in test_names for e in by_test[n][1]]
    config = asdict(cfg)
    config["cache_dir"] = None if cfg.cache_dir is None else str(cfg.cache_dir)
    config["estimators"] = [repr(e) for e in estimators]
    config["workers"] = workers
    return BenchmarkResult(rows, estimates, fit_s, config, time.perf_counter() - start, task_s)


class _Timed:
    """``fn`` whose result comes with its wall time (picklable for the process pool)."""

    def __init__(self, fn: Callable[[Any], Any]) -> None:
        self.fn = fn

    def __call__(self, item: Any) -> tuple[Any, float]:
        t0 = time.perf_counter()
        out = self.fn(item)
        return out, time.perf_counter() - t0


def _cal_key(cfg: BenchmarkConfig) -> str:
    text = f"{cfg.seed}-{cfg.calibration_runs}-{cfg.calibration_s:g}-{cfg.warmup_s:g}"
    return hashlib.sha256(text.encode()).hexdigest()[:8]


# ----------------------------------------------------------------------------- figure
def benchmark_figure(rows: Sequence[dict[str, Any]]) -> bytes:
    """PNG: per estimator, mean relative error and 95 % coverage against the interval for
    every variant (matched: solid; held-out: dashed), with their bootstrap standard errors."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["estimator"] for r in rows if r["estimator"] != "counting"))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    # a held-out-only world (HELDOUT_SUITE) has no matched line to carry its label
    labelled = {r["variant"] for r in rows if r["matched"]}
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, max(len(variants), 2)))
    fig, axes = plt.subplots(
        2, max(len(names), 1), figsize=(4.2 * max(len(names), 1), 7.0), squeeze=False
    )
    for col, name in enumerate(names):
        for key, row_ax, label in (
            ("rel_error", axes[0, col], "mean relative error"),
            ("coverage95", axes[1, col], "95 % coverage"),
        ):
            for v, colour in zip(variants, colours, strict=False):
                for matched, style in ((True, "-"), (False, "--")):
                    cell = [
                        r
                        for r in rows
                        if r["estimator"] == name and r["variant"] == v and r["matched"] == matched
                    ]
                    if not cell:
                        continue
                    x = np.array([r["true_s"] for r in cell], dtype=np.float64)
                    y = np.array([r[key] for r in cell], dtype=np.float64)
                    e = np.array([r[f"{key}_boot_se"] for r in cell], dtype=np.float64)
                    row_ax.errorbar(
                        x * (1.0 + 0.02 * variants.index(v)),
                        y,
                        yerr=np.where(np.isfinite(e), e, 0.0),
                        fmt="o" + style,
                        ms=3,
                        lw=1,
                        color=colour,
                        label=v if matched or v not in labelled else None,
                    )
            row_ax.set_xscale("log")
            ticks = sorted({float(r["true_s"]) for r in rows})
            row_ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
            row_ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
            row_ax.set_xlabel("interval [s]")
            row_ax.set_ylabel(label)
            if key == "rel_error":
                row_ax.axhspan(-0.1, 0.1, color="0.9", zorder=0)
                row_ax.axhline(0, color="0.5", lw=0.8)
                # a robot that stood through a short window it was never calibrated to
                # stand in is judged several times too long: keep the scale readable
                row_ax.set_ylim(-0.5, 0.5)
                row_ax.set_title(f"{name} (error axis clipped at +-50 %)")
            else:
                row_ax.axhspan(0.90, 0.97, color="0.9", zorder=0)
                row_ax.set_ylim(0, 1.02)
    axes[0, 0].legend(fontsize=6, ncol=2)
    fig.suptitle("Perception benchmark: matched (solid) and held-out (dashed) calibrations")
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def benchmark_table(rows: Sequence[dict[str, Any]]) -> str:
    """CSV text of the rows, columns :data:`TABLE_FIELDS` (NaN as an empty cell)."""
    buf = _io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(TABLE_FIELDS)
    for row in rows:
        cells = []
        for k in TABLE_FIELDS:
            v = row[k]
            if isinstance(v, float):
                cells.append("" if not math.isfinite(v) else f"{v:.6g}")
            else:
                cells.append(str(v))
        writer.writerow(cells)
    return buf.getvalue()


def write_benchmark(result: BenchmarkResult, out_dir: Path) -> None:
    """``perception_benchmark.json`` (rows, estimates, fit times, config; strict JSON, NaN
    as null), ``perception_benchmark.csv`` (the table) and ``perception_benchmark.png``,
    each written atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / "perception_benchmark.png", benchmark_figure(result.rows))
    atomic_write_text(out_dir / "perception_benchmark.csv", benchmark_table(result.rows))
    payload = {
        "row_fields": list(ROW_FIELDS),
        "rows": result.rows,
        "estimates": result.estimates,
        "fit_s": result.fit_s,
        "task_s": result.task_s,
        "config": result.config,
        "run_time_s": result.run_time_s,
    }
    text = json.dumps(json_ready(payload), indent=1, default=str, allow_nan=False)
    atomic_write_text(out_dir / "perception_benchmark.json", text)

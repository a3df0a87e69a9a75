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
from numpy.typing import NDArray

from ..io import atomic_write_bytes, atomic_write_text
from ..perception import (
    Calibration,
    calibrate,
    concatenate_recordings,
    estimate_elapsed_time,
    nearest_frames,
)
from ..perception.scan_change import (
    ScanChangeCalibration,
    ScanChangeCalibrator,
    estimate_from_features,
    scan_features,
)
from ..perception.scan_matching import BeamGeometry
from ..worlds import OUWorld, OUWorldConfig, RobotWorld, RobotWorldConfig

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

__all__ = [
    "DEFAULT_ESTIMATORS",
    "DEFAULT_SUITE",
    "DEFAULT_TRANSFERS",
    "ROW_FIELDS",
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
    "cut_windows",
    "record_variant",
    "run_perception_benchmark",
    "summarise",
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
    ``estimate`` returns (MAP or point estimate, 95 % low, 95 % high) in seconds for one
    window.  Estimators with the same ``fit_key`` share one fit per calibration variant.
    """

    @property
    def name(self) -> str: ...

    @property
    def fit_key(self) -> str: ...

    def fit(self, recordings: Sequence[Recording], cache: Path | None) -> Any: ...

    def estimate(self, fitted: Any, window: Window) -> tuple[float, float, float]: ...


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

    def estimate(self, fitted: Calibration, window: Window) -> tuple[float, float, float]:
        beams = _beams(window.frames.shape[1], window.beam_angles, self.beam_step)
        est = estimate_elapsed_time(window.frames[:, beams], fitted, dependence=self.dependence)
        return est.map, est.interval95[0], est.interval95[1]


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

    def estimate(self, fitted: float, window: Window) -> tuple[float, float, float]:
        tau = (window.n_recorded - 1) * fitted
        return tau, tau - 0.5 * fitted, tau + 0.5 * fitted


@dataclass
class ScanChangeEstimator:
    """The scan-change model with efference copy (:mod:`chronoception.perception.scan_change`).

    Worlds without commands or beam geometry (the OU world) fall back to ``fallback``.
    The scan-matching features of a window do not depend on the calibration, so they are
    computed once per window (``Window.key``) and kept.
    """

    name: str = "scan-change"
    use_change: bool = True
    fallback: OUWorldEstimator = field(
        default_factory=lambda: OUWorldEstimator("sandwich-default", dependence="auto")
    )
    _features: dict[tuple[str, float, int], Any] = field(default_factory=dict, repr=False)

    @property
    def fit_key(self) -> str:
        return f"scan-change-{int(self.use_change)}"

    def fit(self, recordings: Sequence[Recording], cache: Path | None) -> Any:
        first = recordings[0]
        if first.commands is None or first.beam_angles is None:
            return self.fallback.fit(recordings, cache)
        if cache is not None and cache.exists():
            return ScanChangeCalibration.from_json(cache.read_text())
        geometry = BeamGeometry.from_angles(first.beam_angles, range_max=first.range_max)
        runs = [(r.frames, r.timestamps, r.commands) for r in recordings]
        cal = ScanChangeCalibrator(use_change=self.use_change).fit(runs, geometry).calibration_  # type: ignore[arg-type]
        text = cal.to_json(indent=None)
        if cache is not None:
            atomic_write_text(cache, text)
        return ScanChangeCalibration.from_json(text)

    def estimate(self, fitted: Any, window: Window) -> tuple[float, float, float]:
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
        return est.map, est.interval95[0], est.interval95[1]


#: The estimators of the baseline run: the paper's model, today's default, the clock.
DEFAULT_ESTIMATORS: tuple[Estimator, ...] = (
    OUWorldEstimator("paper-independent", dependence="independent"),
    OUWorldEstimator("sandwich-default", dependence="auto"),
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
    transfers: tuple[tuple[str, str], ...] = DEFAULT_TRANSFERS
    bootstrap: int = 1000
    #: fits of estimators (calibrations) and recordings are kept here when given
    cache_dir: Path | None = None

    def __post_init__(self) -> None:
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise ValueError("variant names must be unique")
        for cal, test in self.transfers:
            if cal not in names or test not in names:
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
            transfers=(("default", "turn"),),
            bootstrap=100,
            cache_dir=cache_dir,
        )


# ----------------------------------------------------------------------------- statistics
#: The fields of a summary row, in order (see :func:`summarise`).
ROW_FIELDS = (
    "variant",
    "calibrated_on",
    "matched",
    "estimator",
    "interval_s",
    "n_windows",
    "n_runs",
    "n_failed",
    "mean_s",
    "median_s",
    "sd_s",
    "mean_rel_error",
    "mean_rel_error_se",
    "median_rel_error",
    "median_rel_error_se",
    "cv",
    "cv_se",
    "coverage95",
    "coverage95_se",
    "rel_width95",
    "rel_width95_se",
)


def _stats(est: FloatArray, lo: FloatArray, hi: FloatArray, true: FloatArray) -> FloatArray:
    """[mean rel error, median rel error, cv, coverage, mean relative width] of windows."""
    ratio = est / true
    mean = float(np.mean(est))
    sd = float(np.std(est, ddof=1)) if est.size > 1 else math.nan
    return np.array(
        [
            float(np.mean(ratio)) - 1.0,
            float(np.median(ratio)) - 1.0,
            sd / mean if mean != 0 else math.nan,
            float(np.mean((lo <= true) & (true <= hi))),
            float(np.mean((hi - lo) / true)),
        ]
    )


def summarise(
    est: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    true: FloatArray,
    runs: IntArray,
    n_boot: int,
    rng: np.random.Generator,
) -> dict[str, float]:
    """Statistics of one cell and their bootstrap standard errors over runs.

    Windows whose estimate failed (NaN) are dropped (counted in ``n_failed``).  The
    bootstrap resamples whole runs with replacement (their windows go together), so the
    standard errors carry the run-to-run variation that windows of one run share.
    """
    ok = np.isfinite(est) & np.isfinite(lo) & np.isfinite(hi)
    est, lo, hi, true, runs = est[ok], lo[ok], hi[ok], true[ok], runs[ok]
    out: dict[str, float] = {"n_windows": int(est.size), "n_failed": int((~ok).sum())}
    unique = np.unique(runs)
    out["n_runs"] = int(unique.size)
    names = ["mean_rel_error", "median_rel_error", "cv", "coverage95", "rel_width95"]
    if est.size == 0:
        return out | {k: math.nan for k in names} | {f"{k}_se": math.nan for k in names}
    point = _stats(est, lo, hi, true)
    members = [np.flatnonzero(runs == u) for u in unique]
    boots = np.empty((n_boot, point.size))
    for b in range(n_boot):
        pick = np.concatenate([members[i] for i in rng.integers(0, unique.size, unique.size)])
        boots[b] = _stats(est[pick], lo[pick], hi[pick], true[pick])
    se = np.nanstd(boots, axis=0, ddof=1) if n_boot > 1 else np.full(point.size, math.nan)
    out["mean_s"] = float(np.mean(est))
    out["median_s"] = float(np.median(est))
    out["sd_s"] = float(np.std(est, ddof=1)) if est.size > 1 else math.nan
    for k, v, s in zip(names, point, se, strict=True):
        out[k] = float(v)
        out[f"{k}_se"] = float(s)
    return out


# ----------------------------------------------------------------------------- run
@dataclass
class BenchmarkResult:
    """What :func:`run_perception_benchmark` measured.

    ``rows``: one dict per (test variant, calibration variant, estimator, interval) with
    the fields ``ROW_FIELDS``: ``mean_rel_error`` = mean(tau_hat / tau) - 1,
    ``median_rel_error`` = median(tau_hat / tau) - 1, ``cv`` = sd / mean of tau_hat,
    ``coverage95`` = share of windows whose 95 % interval holds tau, ``rel_width95`` =
    mean (high - low) / tau, each with ``*_se`` (bootstrap over runs); ``matched`` is
    True when the test variant is the calibration variant.  ``estimates``: one dict per
    window (``variant``, ``calibrated_on``, ``estimator``, ``interval_s``, ``run``,
    ``true_s``, ``estimate_s``, ``low_s``, ``high_s``, ``wall_s``).  ``fit_s``: wall time
    of each fit, by ``calibration variant / fit_key``.
    """

    rows: list[dict[str, Any]]
    estimates: list[dict[str, Any]]
    fit_s: dict[str, float] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    run_time_s: float = 0.0


def run_perception_benchmark(
    cfg: BenchmarkConfig,
    estimators: Sequence[Estimator] = DEFAULT_ESTIMATORS,
    progress: Callable[[str], None] | None = None,
) -> BenchmarkResult:
    """Run every estimator on every variant (matched) and every transfer (held-out)."""
    start = time.perf_counter()
    say = progress or (lambda _msg: None)
    by_name = {v.name: v for v in cfg.variants}
    cache = None if cfg.cache_dir is None else Path(cfg.cache_dir)
    pairs = [(v.name, v.name) for v in cfg.variants] + [(c, t) for c, t in cfg.transfers if c != t]
    cal_variants = sorted({c for c, _ in pairs}, key=[v.name for v in cfg.variants].index)

    fitted: dict[tuple[str, str], Any] = {}
    fit_s: dict[str, float] = {}
    for name in cal_variants:
        variant = by_name[name]
        seeds = [_seed(cfg.seed, name, 0, r) for r in range(cfg.calibration_runs)]
        recordings = record_variant(variant, seeds, cfg.calibration_s, cfg.warmup_s, cache)
        for est in estimators:
            key = (name, est.fit_key)
            if key in fitted:
                continue
            path = None
            if cache is not None:
                path = (
                    cache
                    / "fits"
                    / f"{name}-{_world_key(variant)}-{_cal_key(cfg)}-{est.fit_key}.json"
                )
                path.parent.mkdir(parents=True, exist_ok=True)
            say(f"fit {est.fit_key} on {name}")
            t0 = time.perf_counter()
            fitted[key] = est.fit(recordings, path)
            fit_s[f"{name}/{est.fit_key}"] = time.perf_counter() - t0

    rows: list[dict[str, Any]] = []
    estimates: list[dict[str, Any]] = []
    for test_name in [v.name for v in cfg.variants]:
        targets = [c for c, t in pairs if t == test_name]
        if not targets:
            continue
        variant = by_name[test_name]
        seeds = [_seed(cfg.seed, test_name, 1, r) for r in range(cfg.test_runs)]
        runs = record_variant(variant, seeds, cfg.test_run_s, cfg.warmup_s, cache)
        for tau in cfg.intervals_s:
            windows = cut_windows(runs, tau, cfg.windows, cfg.n_frames, test_name)
            for cal_name in targets:
                for est in estimators:
                    say(f"{est.name}: {cal_name} -> {test_name}, {tau:g} s")
                    model = fitted[(cal_name, est.fit_key)]
                    vals = np.full((len(windows), 3), np.nan)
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
                                "wall_s": time.perf_counter() - t0,
                            }
                        )
                    rng = np.random.default_rng(
                        _seed(cfg.seed, f"{test_name}|{cal_name}|{est.name}", 2, int(tau * 1000))
                    )
                    stats = summarise(
                        vals[:, 0],
                        vals[:, 1],
                        vals[:, 2],
                        np.array([w.true_s for w in windows]),
                        np.array([w.run for w in windows], dtype=np.intp),
                        cfg.bootstrap,
                        rng,
                    )
                    row = {
                        "variant": test_name,
                        "calibrated_on": cal_name,
                        "matched": cal_name == test_name,
                        "estimator": est.name,
                        "interval_s": tau,
                    } | stats
                    rows.append({k: row.get(k, math.nan) for k in ROW_FIELDS})
    config = asdict(cfg)
    config["cache_dir"] = None if cfg.cache_dir is None else str(cfg.cache_dir)
    config["estimators"] = [repr(e) for e in estimators]
    return BenchmarkResult(rows, estimates, fit_s, config, time.perf_counter() - start)


def _cal_key(cfg: BenchmarkConfig) -> str:
    text = f"{cfg.seed}-{cfg.calibration_runs}-{cfg.calibration_s:g}-{cfg.warmup_s:g}"
    return hashlib.sha256(text.encode()).hexdigest()[:8]


# ----------------------------------------------------------------------------- figure
def benchmark_figure(rows: Sequence[dict[str, Any]]) -> bytes:
    """PNG: per estimator, mean relative error and 95 % coverage against the interval for
    every variant (matched: solid; held-out: dashed), with their standard errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["estimator"] for r in rows if r["estimator"] != "counting"))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, max(len(variants), 2)))
    fig, axes = plt.subplots(
        2, max(len(names), 1), figsize=(4.2 * max(len(names), 1), 7.0), squeeze=False
    )
    for col, name in enumerate(names):
        for key, row_ax, label in (
            ("mean_rel_error", axes[0, col], "mean relative error"),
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
                    x = np.array([r["interval_s"] for r in cell])
                    y = np.array([r[key] for r in cell])
                    e = np.array([r[f"{key}_se"] for r in cell])
                    row_ax.errorbar(
                        x * (1.0 + 0.02 * variants.index(v)),
                        y,
                        yerr=e,
                        fmt="o" + style,
                        ms=3,
                        lw=1,
                        color=colour,
                        label=v if matched else None,
                    )
            row_ax.set_xscale("log")
            row_ax.set_xlabel("interval [s]")
            row_ax.set_ylabel(label)
            if key == "mean_rel_error":
                row_ax.axhspan(-0.1, 0.1, color="0.9", zorder=0)
                row_ax.axhline(0, color="0.5", lw=0.8)
                row_ax.set_title(name)
            else:
                row_ax.axhspan(0.90, 0.97, color="0.9", zorder=0)
                row_ax.set_ylim(0, 1.02)
    axes[0, 0].legend(fontsize=6, ncol=2)
    fig.suptitle(
        "Perception benchmark: matched (solid) and held-out (dashed, calibrated on 'default')"
    )
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def write_benchmark(result: BenchmarkResult, out_dir: Path) -> None:
    """``perception_benchmark.json`` (rows, estimates, fit times, config) and the figure."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / "perception_benchmark.png", benchmark_figure(result.rows))
    payload = {
        "rows": result.rows,
        "estimates": result.estimates,
        "fit_s": result.fit_s,
        "config": result.config,
        "run_time_s": result.run_time_s,
    }
    text = json.dumps(payload, indent=1, default=str, allow_nan=True)
    atomic_write_text(out_dir / "perception_benchmark.json", text)


def _main() -> None:  # pragma: no cover - a developer's entry point
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--cache", type=Path, default=None)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    cfg = (
        BenchmarkConfig.quick(args.seed, args.cache)
        if args.quick
        else BenchmarkConfig(seed=args.seed, cache_dir=args.cache)
    )
    result = run_perception_benchmark(cfg, progress=lambda m: print(m, flush=True))
    write_benchmark(result, args.out)
    print(f"wrote {args.out} in {result.run_time_s:.0f} s")


if __name__ == "__main__":  # pragma: no cover
    _main()

"""The benchmark's sizes, its statistics (one row per cell and interval) and the run:
record and fit every calibration world, then estimate every test world's windows."""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ...arrays import FloatArray
from ...executor import map_unordered
from ...perception.scan_change import ScanChangeCalibration
from ...worlds import OUWorldConfig, RobotWorldConfig
from ..time_study import ROW_FIELDS as TIME_ROW_FIELDS
from ..time_study import WindowEstimates, time_estimation_row
from .estimators import (
    DEFAULT_ESTIMATORS,
    Estimator,
)
from .suite import (
    DEFAULT_SUITE,
    DEFAULT_TRANSFERS,
    FOV_SUITE,
    HELDOUT_TRANSFERS,
    HELDOUT_WORLDS,
    MOUNTED_SUITE,
    Variant,
    Window,
    _seed,
    _world_key,
    cut_windows,
    record_variant,
)

__all__ = [
    "CELL_FIELDS",
    "ROW_FIELDS",
    "TABLE_FIELDS",
    "BenchmarkConfig",
    "BenchmarkResult",
    "between_world_bias_spread",
    "run_perception_benchmark",
    "summarise",
]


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
    variants: tuple[Variant, ...] = DEFAULT_SUITE + MOUNTED_SUITE + FOV_SUITE
    #: worlds that are only tested (never calibrated on, no matched row)
    heldout: tuple[Variant, ...] = HELDOUT_WORLDS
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
    ``between_world_log_bias_sd``: per scan-change estimator, the window lengths and the
    standard deviation across the calibration variants (at least 3) of their calibrations'
    held-out mean log errors there (what
    :data:`~chronoception.perception.scan_change.BETWEEN_WORLD_LOG_BIAS_SD` was measured as).
    """

    rows: list[dict[str, Any]]
    estimates: list[dict[str, Any]]
    fit_s: dict[str, float] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    run_time_s: float = 0.0
    task_s: dict[str, float] = field(default_factory=dict)
    between_world_log_bias_sd: dict[str, dict[str, Any]] = field(default_factory=dict)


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
    return BenchmarkResult(
        rows,
        estimates,
        fit_s,
        config,
        time.perf_counter() - start,
        task_s,
        between_world_bias_spread(models),
    )


def between_world_bias_spread(
    models: dict[str, dict[str, Any]],
) -> dict[str, dict[str, Any]]:
    """Per fit key of scan-change calibrations fitted on at least 3 variants with the same
    window lengths: those lengths and the sd (ddof 1) of the calibrations' ``log_bias``."""
    by_key: dict[str, list[ScanChangeCalibration]] = {}
    for fitted in models.values():
        for key, model in fitted.items():
            if isinstance(model, ScanChangeCalibration) and model.log_bias:
                by_key.setdefault(key, []).append(model)
    out: dict[str, dict[str, Any]] = {}
    for key, cals in by_key.items():
        lengths = cals[0].kappa_window_s
        same = [c for c in cals if c.kappa_window_s == lengths]
        if len(same) >= 3:
            biases = np.array([c.log_bias for c in same], dtype=np.float64)
            out[key] = {
                "window_s": [float(v) for v in lengths],
                "sd": [float(v) for v in np.std(biases, axis=0, ddof=1)],
                "n_variants": len(same),
            }
    return out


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

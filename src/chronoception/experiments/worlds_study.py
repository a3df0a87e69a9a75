"""Perception on the simulated robot: accuracy, the environment's effect, and beam selection.

Three studies of the issue "Worlds" (and of the paper's first conclusion, that the
environment shapes perceived time), each calibrating on one recording of the robot
world and estimating on other recordings (N real frames nearest an even grid):

* :func:`robot_time_estimation` - mean and sd of the estimate for intervals of 2-30 s,
  the relative error and the coverage of the reported 95 % intervals;
* :func:`environment_speed_effect` - calibrate in one world, then judge a fixed interval
  in worlds whose robot and obstacles move faster or slower;
* :func:`beam_selection_curve` - the error as a function of the number of beams used,
  chosen with redundancy in mind (the sandwich-greedy choice), by the independent-sensor
  Fisher ranking, or at random.

``chronoception robot-study --out DIR`` runs all three and writes ``robot_study.json``
and a figure.  Test intervals are windows of new recordings (other seeds than the
calibration's), taken after a warm-up: a world that was just reset changes faster than
one that has been running.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..io import atomic_write_bytes, atomic_write_text, json_ready
from ..perception import Calibration, estimate_elapsed_time
from ..report.robot_study import robot_study_figure
from ..worlds import RobotWorldConfig, SensorSubsetConfig, SensorSubsetWorld, record_runs
from .time_study import Window, calibrate_on_runs, run_time_study, spread_windows

__all__ = [
    "RobotStudyConfig",
    "beam_selection_curve",
    "calibrate_robot",
    "environment_speed_effect",
    "robot_time_estimation",
    "run_robot_study",
]


@dataclass(frozen=True)
class RobotStudyConfig:
    """Parameters of the robot studies (defaults: the full run)."""

    seed: int = 0
    #: calibration: this many recordings of ``calibration_s`` each (after the warm-up),
    #: joined with ``concatenate_recordings`` (runs differ in how busy they are), and the
    #: kernel family ("auto", 1 or 2 OU terms)
    calibration_runs: int = 4
    calibration_s: float = 300.0
    n_terms: int | str = 2
    #: every ``beam_step``-th of the 365 beams is used (calibration cost grows with beams)
    beam_step: int = 8
    #: frames per estimate and trials (windows) per interval
    n_frames: int = 60
    trials: int = 60
    #: test recordings: their number and length (s), after a warm-up (s) that is dropped:
    #: a world just reset (robot and obstacles placed at random) changes faster than one
    #: that has been running, and the calibration log is mostly the latter
    test_runs: int = 20
    test_run_s: float = 100.0
    warmup_s: float = 60.0
    intervals_s: tuple[float, ...] = (2.0, 5.0, 10.0, 20.0, 30.0)
    #: the environment study: speed factors of robot and obstacles, and the interval judged
    speed_factors: tuple[float, ...] = (0.5, 0.75, 1.0, 1.5, 2.0)
    speed_interval_s: float = 10.0
    #: the beam-selection study: numbers of beams and the interval
    beam_counts: tuple[int, ...] = (1, 2, 4, 8, 15, 23, 46)
    selection_interval_s: float = 10.0
    world: RobotWorldConfig = field(default_factory=RobotWorldConfig)

    @classmethod
    def quick(cls, seed: int = 0) -> RobotStudyConfig:
        return cls(
            seed=seed,
            calibration_runs=1,
            calibration_s=120.0,
            n_terms=1,
            beam_step=24,
            trials=6,
            test_runs=1,
            test_run_s=100.0,
            warmup_s=10.0,
            intervals_s=(5.0, 15.0),
            speed_factors=(0.5, 1.0, 2.0),
            beam_counts=(1, 4, 16),
        )


def _world(cfg: RobotStudyConfig, world: RobotWorldConfig | None = None) -> SensorSubsetWorld:
    """The robot world (default: ``cfg.world``) read through every ``beam_step``-th beam."""
    return SensorSubsetConfig(world or cfg.world, sensor_step=cfg.beam_step).build()


def calibrate_robot(cfg: RobotStudyConfig, world: RobotWorldConfig | None = None) -> Calibration:
    """Calibrate on ``cfg.calibration_runs`` recordings of the (base) robot world."""
    seeds = [cfg.seed * 1009 + r for r in range(cfg.calibration_runs)]
    return calibrate_on_runs(
        _world(cfg, world), seeds, cfg.calibration_s, cfg.warmup_s, n_terms=cfg.n_terms
    )


def _recordings(
    cfg: RobotStudyConfig, world: SensorSubsetWorld, salt: int
) -> list[tuple[FloatArray, FloatArray]]:
    """``cfg.test_runs`` new recordings (seeds unlike the calibration's), warm-up dropped."""
    seeds = [1_000_003 * (cfg.seed + 1) + 1000 * salt + r for r in range(cfg.test_runs)]
    return record_runs(world, seeds, cfg.test_run_s, cfg.warmup_s)


def _boot_rng(cfg: RobotStudyConfig, salt: int) -> np.random.Generator:
    """The bootstrap's own stream for the recordings of ``salt`` (no other number uses it)."""
    return np.random.default_rng(np.random.SeedSequence((cfg.seed, 7, salt)))


def _study(
    cfg: RobotStudyConfig,
    cal: Calibration,
    world: RobotWorldConfig,
    salt: int,
    intervals_s: tuple[float, ...],
) -> list[dict[str, float]]:
    """The time-estimation study on new recordings of ``world`` (windows spread evenly)."""
    robot = _world(cfg, world)
    runs = _recordings(cfg, robot, salt)

    def windows(tau: float) -> list[Window]:
        return spread_windows(runs, tau, cfg.trials, cfg.n_frames)

    return run_time_study(cal, windows, intervals_s, robot.rate_hz, _boot_rng(cfg, salt))


def robot_time_estimation(cfg: RobotStudyConfig, cal: Calibration) -> list[dict[str, float]]:
    """One row per interval of ``cfg.intervals_s`` (:data:`.time_study.ROW_FIELDS`)."""
    return _study(cfg, cal, cfg.world, 1, cfg.intervals_s)


def environment_speed_effect(cfg: RobotStudyConfig, cal: Calibration) -> list[dict[str, float]]:
    """Judge the same interval in worlds that move faster or slower than the calibration's:
    ``speed_factor`` and the study's row (:data:`.time_study.ROW_FIELDS`) for each."""
    rows = []
    for j, factor in enumerate(cfg.speed_factors):
        wcfg = replace(
            cfg.world,
            robot_speed_m_s=cfg.world.robot_speed_m_s * factor,
            obstacle_speed_m_s=cfg.world.obstacle_speed_m_s * factor,
        )
        (row,) = _study(cfg, cal, wcfg, 10 + j, (cfg.speed_interval_s,))
        rows.append({"speed_factor": factor, **row})
    return rows


def beam_selection_curve(cfg: RobotStudyConfig, cal: Calibration) -> list[dict[str, Any]]:
    """Relative RMSE of the estimate against the number of beams, by selection rule."""
    tau = cfg.selection_interval_s
    robot = _world(cfg)
    windows = spread_windows(_recordings(cfg, robot, salt=2), tau, cfg.trials, cfg.n_frames)
    trials = [w.frames for w in windows]
    rng = np.random.default_rng(cfg.seed)
    rows = []
    for count in cfg.beam_counts:
        k = min(count, robot.n_sensors)
        errs: dict[str, list[float]] = {"redundancy_aware": [], "fisher": [], "random": []}
        for frames in trials:
            errs["redundancy_aware"].append(estimate_elapsed_time(frames, cal, sensors=k).map)
            errs["fisher"].append(
                estimate_elapsed_time(frames, cal, sensors=k, dependence="independent").map
            )
            pick = np.sort(rng.choice(cal.included, size=min(k, cal.included.size), replace=False))
            errs["random"].append(estimate_elapsed_time(frames, cal, sensors=pick).map)
        row: dict[str, Any] = {"n_beams": k, "true_s": tau, "n_trials": len(trials)}
        for rule, maps in errs.items():
            m = np.array(maps)
            row[f"{rule}_rel_rmse"] = float(np.sqrt(np.mean((m - tau) ** 2)) / tau)
            row[f"{rule}_rel_error"] = float(m.mean() / tau - 1.0)
        rows.append(row)
    return rows


def run_robot_study(cfg: RobotStudyConfig, out_dir: Path) -> dict[str, Any]:
    """Run the three studies; write ``robot_study.json`` and ``robot_study.png``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    cal = calibrate_robot(cfg)
    results: dict[str, Any] = {
        "config": asdict(cfg),
        "calibration": {
            "kernel_family": cal.kernel_family,
            "n_beams": int(cal.included.size),
            "acf_check": cal.acf_check,
            "duration_s": cal.duration_s,
        },
        "time_estimation": robot_time_estimation(cfg, cal),
        "speed_effect": environment_speed_effect(cfg, cal),
        "beam_selection": beam_selection_curve(cfg, cal),
    }
    results["run_time_s"] = time.perf_counter() - start
    atomic_write_bytes(out_dir / "robot_study.png", robot_study_figure(results))
    # NaN (a standard error from a single run) as null: strict JSON
    text = json.dumps(json_ready(results), indent=2, default=str, allow_nan=False)
    atomic_write_text(out_dir / "robot_study.json", text)
    return results

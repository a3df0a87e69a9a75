"""Result 2 -- elapsed-time estimation (paper figure fig:time_estimate), as ``reproduce``
runs it: the study of :mod:`.time_study` with reproduce's worlds, seeds and windows.

Calibrate once on a recording with timestamps, then estimate intervals of 2-30 s from
the N = 60 real frames nearest an even grid of *other* recordings, with the calibration
held fixed and no timestamps used (rows: :data:`.time_study.ROW_FIELDS`).

* OU world: each trial is a fresh recording (the stage's stream) of M independent OU
  sensors (:func:`.time_study.fresh_windows`).
* Robot world: the calibration is a few runs of the robot in its room (two OU terms
  per beam, as ``chronoception robot-study``); the estimated windows are disjoint
  pieces of other runs (new start poses and obstacle paths), beams every
  ``robot_beam_step``-th, every run after a warm-up (:func:`.time_study.disjoint_windows`).
  Beside the paper's model, the library's default on a robot that knows its velocity
  commands (the scan-change model with efference copy,
  :mod:`chronoception.perception.scan_change`) on the same protocol with all beams
  (``efference_copy``: its own recordings and stream, so the paper's rows do not move).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..perception import BeamGeometry, Calibration, ScanChangeCalibrator
from ..worlds import (
    OUWorldConfig,
    RobotWorldConfig,
    SensorSubsetConfig,
    World,
    WorldConfig,
    record_runs,
)
from .config import ReproduceConfig, stage_rng

if TYPE_CHECKING:
    pass
from .time_study import (
    PAPER_TIME_TABLE,
    Window,
    Windowing,
    calibrate_on_runs,
    disjoint_windows,
    fresh_windows,
    run_time_study,
)

__all__ = [
    "PAPER_TIME_TABLE",
    "RECIPES",
    "TimeEstimationSetup",
    "WorldRecipe",
    "calibrate_robot",
    "ou_world",
    "robot_world",
    "run_efference_time_estimation",
    "run_time_estimation",
    "task_robot_world",
]


def ou_world(cfg: ReproduceConfig) -> OUWorldConfig:
    """The OU world of the learning agents and of the OU time estimation (M sensors)."""
    return OUWorldConfig(n_sensors=cfg.ou_sensors)


def robot_world(cfg: ReproduceConfig) -> SensorSubsetConfig:
    """The wandering robot of the time-estimation result (2-30 s)."""
    return SensorSubsetConfig(RobotWorldConfig(), sensor_step=cfg.robot_beam_step)


def task_robot_world(cfg: ReproduceConfig) -> SensorSubsetConfig:
    """The learning agents' robot: it stands and scans by turning in place while it waits."""
    world = replace(
        RobotWorldConfig(),
        robot_speed_m_s=0.0,
        robot_turn_rate_rad_s=cfg.task_robot_turn_rate_rad_s,
    )
    return SensorSubsetConfig(world, sensor_step=cfg.task_robot_beam_step)


def calibrate_robot(
    cfg: ReproduceConfig, rng: np.random.Generator, world: SensorSubsetConfig | None = None
) -> tuple[Calibration, dict[str, Any]]:
    """Calibrate (REML, a kernel of ``robot_kernel_terms`` OU terms per beam) on
    ``robot_calibration_runs`` recordings of the robot world ``world`` (default: the
    wandering robot, :func:`robot_world`), each after the warm-up."""
    world = robot_world(cfg) if world is None else world
    if not isinstance(world.world, RobotWorldConfig):
        raise ValueError("calibrate_robot needs a robot world (a RobotWorldConfig's beams)")
    built = world.build()
    cal = calibrate_on_runs(
        built,
        [rng] * cfg.robot_calibration_runs,
        cfg.robot_calibration_s,
        cfg.robot_warmup_s,
        n_terms=cfg.robot_kernel_terms,
    )
    return cal, {
        "duration_s": cfg.robot_calibration_s * cfg.robot_calibration_runs,
        "runs": cfg.robot_calibration_runs,
        "warmup_s": cfg.robot_warmup_s,
        "robot_speed_m_s": world.world.robot_speed_m_s,
        "robot_turn_rate_rad_s": world.world.robot_turn_rate_rad_s,
        "n_beams_read": built.n_sensors,
        "beam_step": world.sensor_step,
        "n_beams_used": len(cal.included),
        "n_beams_excluded": len(cal.excluded),
        "kernel_family": cal.kernel_family,
        "kernel": cal.kernel.to_dict(),
        "acf_check": cal.acf_check,
    }


@dataclass(frozen=True)
class TimeEstimationSetup:
    """What the study needs from a world: its calibration, the world, its windowing."""

    calibration: Calibration
    calibration_info: dict[str, Any]
    """A summary of the calibration (results.json ``calibration``)."""
    world: World
    windows: Windowing


def _ou_setup(
    cfg: ReproduceConfig,
    rng: np.random.Generator,
    robot_calibration: tuple[Calibration, dict[str, Any]] | None,
) -> TimeEstimationSetup:
    """Calibrate on one recording, estimate on fresh recordings (new seeds) of M sensors."""
    spec = ou_world(cfg)
    ou = spec.build()
    cal = calibrate_on_runs(ou, [rng], cfg.time_calibration_s, shared=True, n_terms=1)
    info = {
        "duration_s": cfg.time_calibration_s,
        "kernel": cal.kernel.to_dict(),
        "true_kernel": spec.kernel.to_dict(),
    }

    def windows(tau: float) -> list[Window]:
        return fresh_windows(ou, itertools.repeat(rng), tau, cfg.time_trials, cfg.time_n_frames)

    return TimeEstimationSetup(cal, info, ou, windows)


def _robot_setup(
    cfg: ReproduceConfig,
    rng: np.random.Generator,
    robot_calibration: tuple[Calibration, dict[str, Any]] | None,
) -> TimeEstimationSetup:
    """Calibrate on warmed-up runs (or take ``robot_calibration``), estimate on disjoint
    windows of other runs of the wandering robot."""
    cal, info = robot_calibration if robot_calibration else calibrate_robot(cfg, rng)
    robot = robot_world(cfg).build()
    runs = record_runs(robot, [rng] * cfg.robot_runs, cfg.robot_run_s, cfg.robot_warmup_s)
    frames = [f for _, f in runs]

    def windows(tau: float) -> list[Window]:
        return disjoint_windows(frames, tau, cfg.time_trials, robot.rate_hz, cfg.time_n_frames)

    return TimeEstimationSetup(cal, info, robot, windows)


@dataclass(frozen=True)
class WorldRecipe:
    """How ``reproduce`` uses one world (the worlds of ``ReproduceConfig.world``)."""

    learning_world: Callable[[ReproduceConfig], WorldConfig]
    """The world the learning agents sense."""
    shared_calibration: bool
    """True: the agents' GP timers share one calibration recorded beforehand in their
    world (the robot's room), instead of each calibrating on its own world."""
    time_estimation: Callable[
        [ReproduceConfig, np.random.Generator, tuple[Calibration, dict[str, Any]] | None],
        TimeEstimationSetup,
    ]
    """Result 2 in this world, from (config, the stage's generator, the robot's calibration
    if made already): calibration, world and windowing of :mod:`.time_study`."""


#: reproduce's recipe for each of its worlds (registry names, see ``WORLDS``)
RECIPES: dict[str, WorldRecipe] = {
    "ou": WorldRecipe(ou_world, False, _ou_setup),
    "robot": WorldRecipe(task_robot_world, True, _robot_setup),
}


def run_time_estimation(
    cfg: ReproduceConfig,
    world: str,
    rng: np.random.Generator,
    robot_calibration: tuple[Calibration, dict[str, Any]] | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Estimate every interval of ``cfg.time_intervals_s`` in ``world`` ("ou" or "robot";
    the robot also with efference copy, :func:`run_efference_time_estimation`: progress
    then counts every interval twice).

    The standard errors' bootstrap draws from its own stage stream
    (``time_estimation_<world>_bootstrap``), so it changes no other number.

    Returns
    -------
    dict
        ``world``, ``rows`` (one per interval, fields :data:`.time_study.ROW_FIELDS`),
        ``n_frames``, ``n_sensors`` and ``calibration`` (a summary).
    """
    if world not in RECIPES:
        raise ValueError(f"unknown world {world!r} (available: {', '.join(RECIPES)})")
    setup = RECIPES[world].time_estimation(cfg, rng, robot_calibration)
    rows = run_time_study(
        setup.calibration,
        setup.windows,
        cfg.time_intervals_s,
        setup.world.rate_hz,
        stage_rng(cfg.seed, f"time_estimation_{world}_bootstrap"),
        progress=progress,
    )
    out = {
        "world": world,
        "rows": rows,
        "n_frames": cfg.time_n_frames,
        "n_sensors": setup.world.n_sensors,
        "calibration": setup.calibration_info,
    }
    if world == "robot":
        out["efference_copy"] = run_efference_time_estimation(
            cfg, stage_rng(cfg.seed, "time_estimation_robot_efference"), progress
        )
    return out


def run_efference_time_estimation(
    cfg: ReproduceConfig, rng: np.random.Generator, progress: Callable[[int], None] | None = None
) -> dict[str, Any]:
    """Result 2 on the wandering robot with the library's default for a robot whose
    velocity commands are known: the scan-change model with efference copy, calibrated
    on ``robot_efference_calibration_runs`` runs (all beams), estimated on disjoint windows of
    ``robot_runs`` other runs, as the paper's rows (:func:`run_time_estimation`).

    Returns
    -------
    dict
        ``model``, ``rows`` (:data:`.time_study.ROW_FIELDS`), ``n_frames``,
        ``n_sensors`` and ``calibration`` (a summary).
    """
    from ..worlds import RobotWorld  # MuJoCo: only when the robot runs

    world = RobotWorld(RobotWorldConfig())
    cal_runs = world.record_with_commands(
        [rng] * cfg.robot_efference_calibration_runs, cfg.robot_calibration_s, cfg.robot_warmup_s
    )
    geometry = BeamGeometry.from_angles(world.beam_angles, range_max=world.range_max)
    # --quick: fewer calibration windows per length (the spread is measured coarser)
    calibrator = ScanChangeCalibrator(
        n_frames=cfg.time_n_frames, max_windows=8 if cfg.quick else 30
    )
    cal = calibrator.fit([(y, t, c) for t, y, c in cal_runs], geometry).calibration_
    test = world.record_with_commands([rng] * cfg.robot_runs, cfg.robot_run_s, cfg.robot_warmup_s)
    frames, commands = [y for _, y, _ in test], [c for _, _, c in test]

    def windows(tau: float) -> list[Window]:
        return disjoint_windows(
            frames, tau, cfg.time_trials, world.rate_hz, cfg.time_n_frames, commands
        )

    rows = run_time_study(
        cal,
        windows,
        cfg.time_intervals_s,
        world.rate_hz,
        stage_rng(cfg.seed, "time_estimation_robot_efference_bootstrap"),
        progress=progress,
    )
    return {
        "model": "scan-change (efference copy)",
        "rows": rows,
        "n_frames": cfg.time_n_frames,
        "n_sensors": world.n_sensors,
        "calibration": {
            "duration_s": cfg.robot_calibration_s * cfg.robot_efference_calibration_runs,
            "runs": cfg.robot_efference_calibration_runs,
            "warmup_s": cfg.robot_warmup_s,
            "gain_v": cal.motion_noise.gain_v,
            "gain_w": cal.motion_noise.gain_w,
            "world_change": cal.change is not None,
            "kappa": dict(zip((f"{v:g}" for v in cal.kappa_window_s), cal.kappa, strict=True)),
            "log_bias": dict(
                zip((f"{v:g}" for v in cal.kappa_window_s), cal.log_bias, strict=True)
            ),
        },
    }

"""Parameters of ``chronoception reproduce``: one frozen dataclass, a full and a quick size.

Every random number of a run descends from its ``seed``: training agents own
``SeedSequence(seed, spawn_key=(k,))`` (as ``chronoception train --seed``), every other
stage ``SeedSequence((seed, tag))`` with its own tag, so no two stages share a stream.
"""

from __future__ import annotations

import typing
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from ..worlds import WORLDS

__all__ = ["REPRODUCIBLE_WORLDS", "ReproduceConfig", "reproducible_world", "stage_rng"]

ReproducibleWorld = Literal["ou", "robot"]
#: the worlds ``reproduce`` has a recipe for (``time_estimation.RECIPES``), by their
#: ``WORLDS`` names: the paper's OU model and its simulated robot
REPRODUCIBLE_WORLDS: tuple[str, ...] = typing.get_args(ReproducibleWorld)


def reproducible_world(name: str) -> ReproducibleWorld:
    """``name`` validated once: a registered world (``WORLDS``) that reproduce has a
    recipe for, or a one-line ``ValueError``."""
    key = WORLDS.canonical(name)
    if key in REPRODUCIBLE_WORLDS:
        return typing.cast(ReproducibleWorld, key)
    raise ValueError(
        f"reproduce has no recipe for world {key!r} (the paper's results exist for: "
        f"{', '.join(REPRODUCIBLE_WORLDS)})"
    )


#: stage tags of :func:`stage_rng` (never change one: it would change every result)
_STAGE_TAGS = {
    "hyperparameters": 101,
    "time_estimation_ou": 102,
    "time_estimation_robot": 103,
    "robot_calibration": 104,
    "task_robot_calibration": 105,
    "time_estimation_ou_bootstrap": 106,
    "time_estimation_robot_bootstrap": 107,
    "time_estimation_robot_efference": 108,
    "time_estimation_robot_efference_bootstrap": 109,
}


def stage_rng(seed: int, stage: str) -> np.random.Generator:
    """The generator of one stage of a run seeded ``seed``."""
    return np.random.default_rng(np.random.SeedSequence((seed, _STAGE_TAGS[stage])))


@dataclass(frozen=True)
class ReproduceConfig:
    """Everything a reproduction run depends on (recorded in results.json and the report)."""

    seed: int = 0
    """Run seed: same seed, bit-identical results.json (except run time and versions)."""
    world: ReproducibleWorld = "ou"
    """World behind the learning experiments (3-6) and the headline time estimation."""
    quick: bool = False
    """Small sizes (for tests and a first look), under a minute."""

    # 1. hyperparameter recovery (paper tab:hypEst): synthetic OU data
    hyper_settings: tuple[tuple[float, float], ...] = ((0.65, 0.45), (0.65, 0.2), (0.3, 0.45))
    """(lambda, sigma) settings of the paper's table."""
    hyper_durations_s: tuple[float, ...] = (20.0, 10.0)
    """Recording lengths of the table's rows."""
    hyper_sensors: int = 365
    """Sensors per fit (the paper's 365 LIDAR angles)."""
    hyper_rate_hz: float = 10.0
    """Sampling rate of the simulated recordings."""

    # 2. elapsed-time estimation (paper fig:time_estimate)
    time_intervals_s: tuple[float, ...] = (2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 25.0, 30.0)
    """Intervals estimated (the paper's range: 2-30 s)."""
    time_trials: int = 100
    """Estimates per interval."""
    time_n_frames: int = 60
    """N: real frames per estimate, nearest an even grid (the paper's code: 60)."""
    time_calibration_s: float = 300.0
    """OU world: length of the calibration recording (with timestamps)."""
    robot_calibration_s: float = 300.0
    """Robot world: length of each calibration recording (with timestamps)."""
    robot_calibration_runs: int = 2
    """Robot world: calibration recordings (new start poses), joined with
    ``concatenate_recordings``: stretches of the world differ in how busy they are."""
    robot_efference_calibration_runs: int = 4
    """Robot world, the efference-copy rows: calibration recordings of the scan-change
    model, which measures its interval's spread on each run held out in turn (the
    perception benchmark's recipe: 4 x 300 s; with 2 runs each spread is measured on one
    run, and seed 0's intervals covered 0.79-0.88 at 2-15 s)."""
    robot_kernel_terms: int = 2
    """Robot world: OU terms of each beam's kernel (REML per beam; 2 follows the slow tail
    of the range autocorrelation, see ``chronoception robot-study``)."""
    robot_warmup_s: float = 60.0
    """Robot world: seconds dropped after every reset (a world just reset, robot and
    obstacles placed at random, changes faster than one that has been running)."""
    robot_runs: int = 3
    """Robot world: independent runs (new start poses) cut into the estimated windows."""
    robot_run_s: float = 600.0
    """Robot world: length of each run (after the warm-up)."""

    # perception of the learning agents (see docs in the report: "Perception parameters")
    ou_sensors: int = 5
    """M of the OU world read by the agents and in the OU time estimation: the number of
    independent OU sensors whose perceptual CV at 1.5 s (about 0.2) matches the Weber
    fraction of the paper's robot curve (0.21); see the report, "Perception parameters"."""
    robot_beam_step: int = 15
    """Robot world: every beam_step-th of the 365 beams is read (15 -> 25 beams)."""
    task_robot_turn_rate_rad_s: float = 0.5
    """The learning agents' robot: while it waits it stands and scans its room by turning
    in place at this rate (the wandering robot's busy-ness varies too much from one
    short interval to the next for sub-3 s timing; see the report)."""
    task_robot_beam_step: int = 45
    """The learning agents' robot: every beam_step-th beam is read (45 -> 9 beams; with 13
    beams its agents' curves were steeper than the mice's, Weber fraction 0.21-0.24)."""
    boundary_interval: Literal["both", "long", "short"] = "short"
    """Category of the 1.5 s interval, set here on purpose rather than taken from the
    library's default (``TaskConfig.boundary_interval = "both"``, either answer
    rewarded): "short" (long means longer than 1.5 s) is the only treatment under which
    the paper's error histogram peaks at 1.5 and 1.8 s (see the report)."""

    # 3-6. learning (paper appendix: 7000 episodes; learning parameters are the paper's)
    n_episodes: int = 7000
    """Episodes per agent."""
    n_agents: int = 12
    """Agents of the main run (microstimuli, GP perception)."""
    comparison_agents: int = 6
    """Agents 0..comparison_agents-1 of the same seed for the comparisons."""
    robot_agents: int = 2
    """Agents trained on the robot world (the robot turning in place while it waits)
    beside an OU main run, for side-by-side evidence; 0 skips it."""
    first_episode: int = 1000
    """Psychometric curves and error counts use episodes from here on (after
    exploration: epsilon < 0.01 from about episode 650)."""
    td_stages: tuple[tuple[int, int], ...] = (
        (0, 200),
        (200, 400),
        (400, 600),
        (1000, 1200),
        (6800, 7000),
    )
    """Episode windows of the within-episode TD-error traces."""
    n_jobs: int = 2
    """Worker processes for the independent training runs (results do not depend on it)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if reproducible_world(self.world) != self.world:
            raise ValueError(f"world must be one of {', '.join(REPRODUCIBLE_WORLDS)}")
        if self.first_episode >= self.n_episodes:
            raise ValueError(
                f"first_episode ({self.first_episode}) must be below n_episodes ({self.n_episodes})"
            )
        if self.comparison_agents > self.n_agents or self.comparison_agents < 1:
            raise ValueError("comparison_agents must be in [1, n_agents]")
        if any(not 0 <= a < b <= self.n_episodes for a, b in self.td_stages):
            raise ValueError(f"td_stages must be windows within 0..{self.n_episodes}")
        if self.n_jobs < 1:
            raise ValueError(f"n_jobs must be >= 1, got {self.n_jobs}")
        if min(self.robot_calibration_runs, self.robot_efference_calibration_runs) < 1:
            raise ValueError(
                "robot_calibration_runs and robot_efference_calibration_runs must be >= 1"
            )
        if self.robot_kernel_terms < 1:
            raise ValueError("robot_kernel_terms must be >= 1")
        if not (self.robot_warmup_s >= 0 and self.robot_calibration_s > 0):
            raise ValueError("robot_warmup_s must be >= 0 and robot_calibration_s > 0")

    @classmethod
    def make(cls, seed: int = 0, world: str = "ou", quick: bool = False) -> ReproduceConfig:
        """The full run, or the quick one (``quick=True``)."""
        w = reproducible_world(world)
        if not quick:
            return cls(seed=seed, world=w)
        return cls(
            seed=seed,
            world=w,
            quick=True,
            hyper_sensors=40,
            time_intervals_s=(2.0, 10.0, 30.0),
            time_trials=20,
            time_calibration_s=120.0,
            robot_calibration_s=120.0,
            robot_calibration_runs=1,
            robot_efference_calibration_runs=1,
            robot_kernel_terms=1,
            robot_warmup_s=10.0,
            robot_runs=1,
            robot_run_s=300.0,
            n_episodes=1500,
            n_agents=2 if w == "robot" else 3,
            comparison_agents=2,
            robot_agents=0,
            first_episode=1000,
            td_stages=((0, 200), (400, 600), (1300, 1500)),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready parameters."""
        return asdict(self)

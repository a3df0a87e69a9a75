"""The training runs behind results 3-6 and the comparisons, spread over worker processes.

Each (variant, block of agents) pair is one task: the batched trainer
(:func:`~chronoception.learning.batched.train_batched_many`, its worlds stepped and its
intervals perceived together) trains the block's agents, each with its own streams,
run by :func:`chronoception.executor.map_unordered` (the executor of the sweeps and
fits too); a run's agents are split into as many blocks as there are workers. The
merged tables equal one :func:`~chronoception.learning.train` run of the same agents,
and each agent's :func:`~chronoception.learning.train_one_agent`, bit for bit, whatever
the number of workers or the order the tasks finish in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..executor import map_unordered
from ..learning import (
    GPTimerConfig,
    IdealTimerConfig,
    TrainingConfig,
    TrainingResult,
)
from ..learning.batched import train_batched_many
from ..perception import Calibration
from ..representation import CSCConfig, MicrostimuliConfig, PresenceConfig
from ..tasks.interval_timing import TaskConfig
from ..worlds import OUWorldConfig
from .config import ReproduceConfig
from .time_estimation import RECIPES

__all__ = ["TrainingJob", "merge_results", "plan_runs", "run_all", "subset_agents"]


@dataclass(frozen=True)
class TrainingJob:
    """One named training run: ``config`` trained for agents ``0 .. n_agents - 1``."""

    name: str
    config: TrainingConfig
    description: str


def plan_runs(cfg: ReproduceConfig, robot_calibration: Calibration | None) -> list[TrainingJob]:
    """The runs of a reproduction: the main one, the comparisons, the robot side run."""
    task = TaskConfig(boundary_interval=cfg.boundary_interval)  # reproduce's own choice
    recipe = RECIPES[cfg.world]
    robot_side_run = cfg.world != "robot" and cfg.robot_agents > 0
    shared_timer = GPTimerConfig()
    if recipe.shared_calibration or robot_side_run:
        if robot_calibration is None:
            raise ValueError("the robot runs need the robot world's calibration")
        shared_timer = GPTimerConfig(calibration=robot_calibration)
    main_world = recipe.learning_world(cfg)
    main_timer = shared_timer if recipe.shared_calibration else GPTimerConfig()

    def make(n_agents: int, **changes: object) -> TrainingConfig:
        base: dict[str, object] = {
            "n_episodes": cfg.n_episodes,
            "n_agents": n_agents,
            "seed": cfg.seed,
            "representation": MicrostimuliConfig(),
            "timer": main_timer,
            "world": main_world,
            "task": task,
        }
        base.update(changes)
        return TrainingConfig(**base)  # type: ignore[arg-type]

    k = cfg.comparison_agents
    jobs = [
        TrainingJob("main", make(cfg.n_agents), f"Microstimuli, GP perception ({cfg.world})"),
        TrainingJob(
            "csc",
            make(k, representation=CSCConfig(), record_td_errors=False),
            f"Complete serial compound, GP perception ({cfg.world})",
        ),
        TrainingJob(
            "presence",
            make(k, representation=PresenceConfig(), record_td_errors=False),
            f"Presence (no timing features), GP perception ({cfg.world})",
        ),
        TrainingJob(
            "ideal",
            make(k, timer=IdealTimerConfig(), record_td_errors=False),
            "Microstimuli, ideal clock (tau_hat = tau)",
        ),
    ]
    if robot_side_run:
        jobs.append(
            TrainingJob(
                "robot",
                make(
                    cfg.robot_agents,
                    world=RECIPES["robot"].learning_world(cfg),
                    timer=shared_timer,
                    record_td_errors=False,
                ),
                "Microstimuli, GP perception (robot turning in place, shared calibration)",
            )
        )
    return jobs


def _concat(tables: Sequence[dict[str, NDArray[np.generic]]]) -> dict[str, NDArray[np.generic]]:
    return {key: np.concatenate([t[key] for t in tables]) for key in tables[0]}


def merge_results(parts: Sequence[TrainingResult]) -> TrainingResult:
    """One result from the results of agents 0, 1, ... (one agent or a block of
    consecutive agents each, in that order)."""
    return TrainingResult(
        episodes=_concat([p.episodes for p in parts]),
        td_errors=_concat([p.td_errors for p in parts]),
        weights=np.concatenate([p.weights for p in parts]),
    )


def subset_agents(result: TrainingResult, n_agents: int) -> TrainingResult:
    """Agents ``0 .. n_agents - 1`` of ``result`` (the same agents as a run of that size)."""
    ep = result.episodes
    keep = np.asarray(ep["agent"]) < n_agents
    td = result.td_errors
    keep_td = np.asarray(td["agent"]) < n_agents
    return TrainingResult(
        episodes={k: v[keep] for k, v in ep.items()},
        td_errors={k: v[keep_td] for k, v in td.items()},
        weights=result.weights[:n_agents],
    )


def _train_agents(task: tuple[TrainingConfig, tuple[int, ...]]) -> TrainingResult:
    config, agents = task
    return train_batched_many([config], agents=agents)[0]


def _blocks(n_agents: int, n_jobs: int) -> list[tuple[int, ...]]:
    """Agents ``0 .. n_agents - 1`` in at most ``n_jobs`` blocks of consecutive agents."""
    size = max(1, math.ceil(n_agents / max(n_jobs, 1)))
    return [tuple(range(a, min(a + size, n_agents))) for a in range(0, n_agents, size)]


def _cost(job: TrainingJob) -> float:
    """Rough relative cost of one agent (longest first balances the workers)."""
    if isinstance(job.config.world, OUWorldConfig):
        return 1.0 if isinstance(job.config.timer, GPTimerConfig) else 0.1
    return 4.0


def run_all(
    jobs: Sequence[TrainingJob],
    n_jobs: int,
    progress: Callable[[int], None] | None = None,
) -> dict[str, TrainingResult]:
    """Train every job's agents on ``n_jobs`` worker processes; results by job name.

    ``progress`` is called with the number of episodes of each agent that finishes.
    """
    blocks = {job.name: _blocks(job.config.n_agents, n_jobs) for job in jobs}
    tasks = [(j, b) for j in jobs for b in blocks[j.name]]
    tasks.sort(key=lambda t: -_cost(t[0]) * len(t[1]))
    parts: dict[tuple[str, int], TrainingResult] = {}
    finished = map_unordered(_train_agents, [(job.config, b) for job, b in tasks], workers=n_jobs)
    for index, result in finished:
        job, block = tasks[index]
        parts[(job.name, block[0])] = result
        if progress is not None:
            progress(job.config.n_episodes * len(block))
    return {
        job.name: merge_results([parts[(job.name, b[0])] for b in blocks[job.name]]) for job in jobs
    }

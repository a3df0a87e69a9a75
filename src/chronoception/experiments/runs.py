"""The training runs behind results 3-6 and the comparisons, spread over worker processes.

The GP-timer runs of one world (the main run and the CSC and Presence comparisons) train
together: agent k of each reads the same world (its seed is the agent's), so one batch of
the batched trainer (:func:`~chronoception.learning.batched.train_batched_many`) steps
that world once for all of them and perceives their intervals in one call. Their agents
are split into as many blocks as there are workers, of about equal cost (agent k of every
run in one block); every other run (the ideal clock's, which reads no world) is one task.
The tasks run on :func:`chronoception.executor.map_unordered` (the executor of the sweeps
and fits too). The merged tables equal one :func:`~chronoception.learning.train` run of
each job, and each agent's :func:`~chronoception.learning.train_one_agent`, bit for bit,
whatever the number of workers or the order the tasks finish in.
"""

from __future__ import annotations

import threading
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
from ..learning.config import same_config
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


def _by_agent(table: dict[str, NDArray[np.generic]]) -> dict[str, NDArray[np.generic]]:
    """The rows of ``table`` by agent, each agent's rows in their order (stable)."""
    order = np.argsort(np.asarray(table["agent"]), kind="stable")
    return {key: value[order] for key, value in table.items()}


def merge_results(parts: Sequence[TrainingResult]) -> TrainingResult:
    """One result from the results of disjoint sets of agents (each part's agents in
    increasing order, as a run of them gives): the tables of one run of all of them."""
    agents = [np.unique(np.asarray(p.episodes["agent"])) for p in parts]
    order = np.argsort(np.concatenate(agents), kind="stable")
    return TrainingResult(
        episodes=_by_agent(_concat([p.episodes for p in parts])),
        td_errors=_by_agent(_concat([p.td_errors for p in parts])),
        weights=np.concatenate([p.weights for p in parts])[order],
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


#: one task: runs trained together in one batch, and the agents of each
_Task = tuple[tuple[TrainingConfig, ...], tuple[tuple[int, ...], ...]]


def _train_agents(task: _Task) -> list[TrainingResult]:
    configs, agents = task
    return train_batched_many(configs, agents=agents)


def _groups(jobs: Sequence[TrainingJob]) -> list[list[TrainingJob]]:
    """The jobs trained together: GP-timer runs of one world (agent k of each senses
    the same world, stepped once for all of them), every other job alone."""
    groups: list[list[TrainingJob]] = []
    for job in jobs:
        for group in groups:
            first = group[0].config
            if (
                isinstance(job.config.timer, GPTimerConfig)
                and isinstance(first.timer, GPTimerConfig)
                and same_config(job.config.world, first.world)
            ):
                group.append(job)
                break
        else:
            groups.append([job])
    return groups


def _world_cost(job: TrainingJob) -> float:
    """Rough relative cost of one agent's world (steps of a robot world cast a MuJoCo
    room's LIDAR; an ideal timer reads no world)."""
    if not job.config.timer.needs_frames:
        return 0.0
    return 0.5 if isinstance(job.config.world, OUWorldConfig) else 2.0


def _agent_cost(job: TrainingJob) -> float:
    """Rough relative cost of one agent's perception and learning."""
    return 0.5 if isinstance(job.config.timer, GPTimerConfig) else 0.05


def _split_group(group: Sequence[TrainingJob], n_jobs: int) -> list[tuple[tuple[int, ...], ...]]:
    """The agents of ``group``'s jobs in at most ``n_jobs`` blocks of about equal cost:
    agent k of every job of the group is in the same block (they share k's world);
    largest first, each to the cheapest block so far. Each block: the agents of every
    job, in increasing order."""
    n_agents = max(j.config.n_agents for j in group)
    cost = [
        max(_world_cost(j) for j in group if k < j.config.n_agents)
        + sum(_agent_cost(j) for j in group if k < j.config.n_agents)
        for k in range(n_agents)
    ]
    n_blocks = max(1, min(n_jobs, n_agents))
    blocks: list[list[int]] = [[] for _ in range(n_blocks)]
    load = [0.0] * n_blocks
    for k in sorted(range(n_agents), key=lambda a: -cost[a]):  # stable: ties by index
        b = load.index(min(load))
        blocks[b].append(k)
        load[b] += cost[k]
    return [
        tuple(tuple(k for k in sorted(block) if k < j.config.n_agents) for j in group)
        for block in blocks
        if block
    ]


def _cost(jobs: Sequence[TrainingJob], block: Sequence[Sequence[int]]) -> float:
    """Rough relative cost of one task: ``block[i]`` agents of ``jobs[i]``, agent k of
    every job sharing k's world."""
    perceive = sum(_agent_cost(j) * len(ks) for j, ks in zip(jobs, block, strict=True))
    worlds = len(set().union(*block)) * max(_world_cost(j) for j in jobs)
    return perceive + worlds


def run_all(
    jobs: Sequence[TrainingJob],
    n_jobs: int,
    progress: Callable[[int], None] | None = None,
    stop: threading.Event | None = None,
) -> dict[str, TrainingResult]:
    """Train every job's agents on ``n_jobs`` worker processes; results by job name.

    GP-timer jobs of one world train together (:func:`_groups`), each group's agents
    split into ``n_jobs`` blocks of about equal cost; every other job is one task. The
    tables equal those of one run per job, bit for bit, whatever the split.
    ``progress`` is called with the episodes of each task that finishes. Setting
    ``stop`` (from another thread) kills the training's worker processes and raises
    :class:`~chronoception.executor.Cancelled` (see
    :func:`~chronoception.executor.map_unordered`).
    """
    tasks: list[tuple[list[TrainingJob], tuple[tuple[int, ...], ...]]] = []
    for group in _groups(jobs):
        # a job alone that reads no world (the ideal timer's) is one task: it is cheap
        # and every block costs a loop of its own
        n_blocks = n_jobs if len(group) > 1 or _world_cost(group[0]) > 0 else 1
        for split in _split_group(group, n_blocks):
            # the jobs with agents in this block (a small job may have none)
            kept = [(j, ks) for j, ks in zip(group, split, strict=True) if ks]
            tasks.append(([j for j, _ in kept], tuple(ks for _, ks in kept)))
    tasks.sort(key=lambda t: -_cost(*t))
    items = [(tuple(j.config for j in group), block) for group, block in tasks]
    parts: dict[str, list[TrainingResult]] = {job.name: [] for job in jobs}
    for index, results in map_unordered(_train_agents, items, workers=n_jobs, stop=stop):
        group, block = tasks[index]
        for job, result in zip(group, results, strict=True):
            parts[job.name].append(result)
        if progress is not None:
            progress(sum(j.config.n_episodes * len(ks) for j, ks in zip(group, block, strict=True)))
    return {job.name: merge_results(parts[job.name]) for job in jobs}

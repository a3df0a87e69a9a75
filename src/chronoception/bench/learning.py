"""Benchmark section ``learning``: training throughput, batched vs the one-agent
reference loop, the paper's experiment (7000 episodes, GP timer), and GP-timer training
beside ideal-timer training.

``gp_training`` (:func:`benchmark_gp_training`): batched training of K = 100 and
K = 1000 agents that perceive time with the GP timer, on the synthetic OU world (each
agent calibrated on its own world, as ``chronoception train --timer gp`` does) and on
the learning agents' robot of ``chronoception reproduce --world robot`` (turning in place,
every 45th beam, one calibration shared by every agent, reproduce's kernel recipe),
each beside ideal-timer agents (no world) of the same K and episodes in the same run.
Every GP run shares one calibration among its agents, fitted once before the timing
(timed apart): on the OU world by the recipe of ``GPTimerConfig()`` (REML on 30 s of
agent 0's world), on the robot by reproduce's (``calibrate_robot``, on 60 s). So the
throughput is that of training - perception, learning, the worlds - in agent-steps per
second of wall time; what ``train``'s default, each agent calibrating on its own world,
adds per agent is measured beside it on 10 agents (``own_calibration_s_per_agent``;
K = 1000 such calibrations would take minutes). Every run is a fresh process, so its
peak RSS is its own (target for K = 1000 GP: under 2 GB).
"""

from __future__ import annotations

import dataclasses
import json
import resource
import subprocess
import sys
import time
from typing import Any

import numpy as np

from ..learning.agent import train_one_agent
from ..learning.batched import train_batched
from ..learning.config import TrainingConfig
from ..learning.timers import GPTimerConfig, IdealTimerConfig

__all__ = ["KEYS", "benchmark_gp_training", "benchmark_training", "format_lines", "run"]

#: the section's keys in ``bench.json``
KEYS: tuple[str, ...] = ("training", "gp_training")

#: peak RSS the K = 1000 GP-timer training must stay under (bytes)
TARGET_RSS_BYTES = 2 * 1024**3


def _timed(run: Any) -> tuple[float, int]:
    start = time.perf_counter()
    result = run()
    seconds = time.perf_counter() - start
    return seconds, int(result.episodes["n_steps"].sum())


def benchmark_training(
    n_agents: int = 1000,
    n_episodes: int = 1000,
    reference_episodes: int = 1000,
    paper_episodes: int = 7000,
    record_td_errors: bool = False,
    include_paper_experiment: bool = True,
    seed: int = 0,
    quick: bool = False,
) -> dict[str, Any]:
    """Measure training throughput in agent-steps per second (wall clock, this process).

    Parameters
    ----------
    n_agents, n_episodes
        The batched run (ideal timer, the paper's hyperparameters).
    reference_episodes
        Episodes of the one-agent reference loop (ideal timer).
    paper_episodes
        Episodes of the paper's experiment: one agent, GP timer (calibrated on its
        world), synthetic OU world.
    record_td_errors
        Whether the batched run keeps every TD error (costs time and memory).
    include_paper_experiment
        Skip the GP run if False.
    seed
        Run seed.
    quick
        Small sizes for a smoke run (K = 100, 100 episodes, reference 100, paper 700).

    Returns
    -------
    dict
        ``batched_agent_steps_per_s``, ``reference_agent_steps_per_s``, ``speedup``,
        ``paper_experiment_s`` (and the sizes and wall times of each run).
    """
    if quick:
        n_agents, n_episodes = min(n_agents, 100), min(n_episodes, 100)
        reference_episodes, paper_episodes = min(reference_episodes, 100), min(paper_episodes, 700)
    # Compile the numba kernels (and load their cache) outside the timings.
    train_batched(TrainingConfig(n_episodes=2, n_agents=2, seed=seed, timer=IdealTimerConfig()))
    batched_cfg = TrainingConfig(
        n_episodes=n_episodes,
        n_agents=n_agents,
        seed=seed,
        timer=IdealTimerConfig(),
        record_td_errors=record_td_errors,
    )
    batched_s, batched_steps = _timed(lambda: train_batched(batched_cfg))
    reference_cfg = TrainingConfig(
        n_episodes=reference_episodes, seed=seed, timer=IdealTimerConfig()
    )
    reference_s, reference_steps = _timed(lambda: train_one_agent(reference_cfg, 0))
    out: dict[str, Any] = {
        "batched_agents": n_agents,
        "batched_episodes": n_episodes,
        "batched_record_td_errors": record_td_errors,
        "batched_s": batched_s,
        "batched_agent_steps": batched_steps,
        "batched_agent_steps_per_s": batched_steps / batched_s,
        "reference_episodes": reference_episodes,
        "reference_s": reference_s,
        "reference_agent_steps": reference_steps,
        "reference_agent_steps_per_s": reference_steps / reference_s,
    }
    out["speedup"] = out["batched_agent_steps_per_s"] / out["reference_agent_steps_per_s"]
    if include_paper_experiment:
        paper_cfg = TrainingConfig(n_episodes=paper_episodes, seed=seed, timer=GPTimerConfig())
        train_batched(
            TrainingConfig(n_episodes=2, seed=seed, timer=GPTimerConfig(calibration="known"))
        )
        paper_s, paper_steps = _timed(lambda: train_batched(paper_cfg))
        out["paper_experiment_episodes"] = paper_episodes
        out["paper_experiment_s"] = paper_s
        out["paper_experiment_agent_steps_per_s"] = paper_steps / paper_s
    return out


def _own_calibration(world_cfg: Any, seed: int, agent: int) -> Any:
    """Agent ``agent``'s calibration as ``GPTimerConfig()`` fits it on its own world."""
    from ..learning.rng import agent_streams

    streams = agent_streams(seed, agent)
    world = world_cfg.build()
    world.reset(seed=streams.world)
    return GPTimerConfig().build(world, streams.timer).calibration  # type: ignore[attr-defined]


def _training_case(world: str, timer: str, agents: int, episodes: int, seed: int) -> dict[str, Any]:
    """One timed training run (call it in a fresh process: the peak RSS is the process's)."""
    from ..experiments.config import ReproduceConfig
    from ..experiments.time_estimation import calibrate_robot, task_robot_world

    out: dict[str, Any] = {}
    chosen: Any = IdealTimerConfig()
    if world == "ou":
        world_cfg: Any = TrainingConfig().world
        if timer == "gp":
            # train's own recipe (GPTimerConfig "fit") on one world, shared by every agent
            start = time.perf_counter()
            calibration = _own_calibration(world_cfg, seed, 0)
            out["shared_calibration_s"] = time.perf_counter() - start
            chosen = GPTimerConfig(calibration=calibration)
            # what each agent's own calibration (train's default) would add, on 10 agents
            start = time.perf_counter()
            for k in range(1, 11):
                _own_calibration(world_cfg, seed, k)
            out["own_calibration_s_per_agent"] = (time.perf_counter() - start) / 10
    else:
        cfg = ReproduceConfig()
        world_cfg = task_robot_world(cfg)  # the ideal timer reads no world
        if timer == "gp":
            start = time.perf_counter()
            short = dataclasses.replace(cfg, robot_calibration_s=60.0, robot_calibration_runs=1)
            calibration, _ = calibrate_robot(short, np.random.default_rng(seed), world_cfg)
            out["shared_calibration_s"] = time.perf_counter() - start
            chosen = GPTimerConfig(calibration=calibration)
    config = TrainingConfig(
        n_episodes=episodes,
        n_agents=agents,
        seed=seed,
        timer=chosen,
        world=world_cfg,
        record_td_errors=False,
    )
    # compile the numba kernels (and load their cache) outside the timing: the same run,
    # small, but long enough to perceive intervals (2 agents x 2 episodes perceived none,
    # and the GP timer's kernels then loaded inside the timed run: ~7 % of robot K = 100)
    train_batched(dataclasses.replace(config, n_episodes=10, n_agents=min(agents, 8)))
    seconds, steps = _timed(lambda: train_batched(config))
    out.update(
        {
            "world": world,
            "timer": timer,
            "agents": agents,
            "episodes": episodes,
            "s": seconds,
            "agent_steps": steps,
            "agent_steps_per_s": steps / seconds,
            "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        }
    )
    return out


def _in_fresh_process(
    world: str, timer: str, agents: int, episodes: int, seed: int
) -> dict[str, Any]:
    code = (
        "import json, sys; from chronoception.bench.learning import _training_case; "
        f"print(json.dumps(_training_case({world!r}, {timer!r}, {agents}, {episodes}, {seed})))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"bench training case {world}/{timer}/K={agents} failed: {tail[0]}")
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def benchmark_gp_training(
    agents: tuple[int, ...] = (100, 1000),
    ou_episodes: int = 300,
    robot_episodes: int = 30,
    seed: int = 0,
    quick: bool = False,
) -> dict[str, Any]:
    """GP-timer vs ideal-timer batched training, OU and robot worlds (module docstring).

    Parameters
    ----------
    agents
        The K of each pair of runs.
    ou_episodes, robot_episodes
        Episodes per agent on each world (the robot casts a MuJoCo room's LIDAR per
        agent, :class:`~chronoception.worlds.robot.batch.RobotWorldBatch`: fewer).
    seed
        Run seed.
    quick
        K = 100 only, 60 OU and 10 robot episodes.

    Returns
    -------
    dict
        ``rows``: one per world and K with ``gp`` and ``ideal`` (each ``agent_steps_per_s``,
        ``s``, ``agent_steps``, ``peak_rss_bytes``; GP also ``shared_calibration_s`` and,
        OU, ``own_calibration_s_per_agent``) and
        ``gp_over_ideal`` (throughput ratio); ``target_rss_bytes``.
    """
    if quick:
        agents, ou_episodes, robot_episodes = (100,), 60, 10
    rows = []
    for world, episodes in (("ou", ou_episodes), ("robot", robot_episodes)):
        for k in agents:
            gp = _in_fresh_process(world, "gp", k, episodes, seed)
            ideal = _in_fresh_process(world, "ideal", k, episodes, seed)
            rows.append(
                {
                    "world": world,
                    "agents": k,
                    "episodes": episodes,
                    "gp": gp,
                    "ideal": ideal,
                    "gp_over_ideal": gp["agent_steps_per_s"] / ideal["agent_steps_per_s"],
                }
            )
    return {"rows": rows, "target_rss_bytes": TARGET_RSS_BYTES}


def run(quick: bool) -> dict[str, Any]:
    """The section's results, by their keys in ``bench.json``."""
    return {
        "training": benchmark_training(quick=quick),
        "gp_training": benchmark_gp_training(quick=quick),
    }


def format_lines(results: dict[str, Any]) -> list[str]:
    """The section's lines of the bench table."""
    tr = results["training"]
    line = "training (ideal timer): batched {:.3g} agent-steps/s vs one-agent loop {:.3g} ({:.0f}x)".format(
        tr["batched_agent_steps_per_s"], tr["reference_agent_steps_per_s"], tr["speedup"]
    )
    if "paper_experiment_s" in tr:
        line += (
            f"; paper experiment ({tr['paper_experiment_episodes']} episodes, GP timer) "
            f"{tr['paper_experiment_s']:.1f} s"
        )
    lines = [line]
    for row in results["gp_training"]["rows"]:
        gp, ideal = row["gp"], row["ideal"]
        shared = f", shared calibration {gp['shared_calibration_s']:.1f} s apart"
        if "own_calibration_s_per_agent" in gp:
            shared += (
                f"; own calibrations would add {gp['own_calibration_s_per_agent']:.2f} s/agent"
            )
        rss = gp["peak_rss_bytes"] / 1024**3
        target = results["gp_training"]["target_rss_bytes"] / 1024**3
        lines.append(
            f"training, GP timer ({row['world']} world), K = {row['agents']} x "
            f"{row['episodes']} episodes: {gp['agent_steps_per_s']:.3g} agent-steps/s "
            f"({gp['s']:.1f} s{shared}) vs ideal timer {ideal['agent_steps_per_s']:.3g} "
            f"({row['gp_over_ideal']:.1%} of it); peak RSS {rss:.2f} GB (target < {target:g} GB)"
        )
    return lines

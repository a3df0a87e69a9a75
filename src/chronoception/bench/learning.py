"""Benchmark section ``learning``: training throughput, batched vs the one-agent
reference loop, and the paper's experiment (7000 episodes, GP timer)."""

from __future__ import annotations

import time
from typing import Any

from ..learning.agent import train_one_agent
from ..learning.batched import train_batched
from ..learning.config import TrainingConfig
from ..learning.timers import GPTimerConfig, IdealTimerConfig

__all__ = ["KEYS", "benchmark_training", "format_lines", "run"]

#: the section's keys in ``bench.json``
KEYS: tuple[str, ...] = ("training",)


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


def run(quick: bool) -> dict[str, Any]:
    """The section's results, by their keys in ``bench.json``."""
    return {"training": benchmark_training(quick=quick)}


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
    return [line]

"""The baseline table: reference and off-the-shelf agents on the paper's task and the hidden clock.

``chronoception baselines --out DIR`` (:func:`run_baselines`) trains each agent on each
variant through the Gymnasium API and evaluates it with
:func:`~chronoception.benchmark.evaluate_agent` (probe trials: the variant's own eight
intervals on the paper's task, which has no 1.0, 1.35, 1.65 or 2.0 s; the mice's eight on
the hidden clock), writing ``DIR/baselines.json`` (one row per variant and agent, each
with the full evaluation) and ``DIR/baselines.md`` (the table). Rows are merged into an
existing ``baselines.json``, so agents can be run separately (``--agents``).

Agents (:data:`AGENTS`):

* ``gp`` -- the project's TD agent (Microstimuli, the paper's hyperparameters) with GP
  perception of the frames it observes, calibrated like ``train``'s agents;
* ``ideal`` -- the same agent with an ideal clock (the true interval, an oracle);
* ``step-counter`` -- tabular Q-learning on the cue history (a perfect step memory);
* ``dqn-cue-stack`` -- Stable-Baselines3 DQN on the last 10 cues (needs the ``sb3`` extra);
* ``recurrent-ppo-cue`` -- sb3-contrib RecurrentPPO (LSTM) on the cue alone;
* ``dqn-flat`` -- DQN on everything shown: cue and frames.

The TD agents learn with a constant step size (alpha = 0.2), so their decision boundary
keeps moving; they are evaluated at checkpoints through training (every 1000 episodes
from episode 1000, as ``reproduce`` reads its curves from episode 1000 on), the
checkpoints pooled, and the final weights alone reported beside (``final_only``).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import fit_cumulative_gaussian
from ..environments import HIDDEN_CLOCK_ENV_ID, HIDDEN_CLOCK_ROBOT_ENV_ID, PAPER_ENV_ID
from ..io import atomic_write_text
from ..tasks.interval_timing import MOUSE_INTERVALS_S, TaskConfig
from ..tasks.wrappers import OracleIntervalObservation
from .agents import OraclePerception, StepCounterAgent, TDAgent, gp_perception
from .evaluation import _nan_to_none, evaluate_agent, make_env, undetermined

__all__ = [
    "AGENTS",
    "VARIANTS",
    "BaselineSizes",
    "format_table",
    "missing_sb3_modules",
    "refresh_headlines",
    "run_baselines",
]

#: variant name -> (env id, probe intervals)
VARIANTS: dict[str, tuple[str, tuple[float, ...]]] = {
    "paper": (
        PAPER_ENV_ID,
        tuple(round(k * TaskConfig().step_s, 9) for k in TaskConfig().interval_steps),
    ),
    "hidden": (HIDDEN_CLOCK_ENV_ID, MOUSE_INTERVALS_S),
    "hidden-robot": (HIDDEN_CLOCK_ROBOT_ENV_ID, MOUSE_INTERVALS_S),
}

#: agent name -> what it is
AGENTS: dict[str, str] = {
    "gp": "TD agent (Microstimuli), GP perception of the observed frames",
    "ideal": "TD agent (Microstimuli), ideal clock (the true interval: an oracle)",
    "step-counter": "tabular Q-learning on the cue history (a perfect step memory)",
    "dqn-cue-stack": "SB3 DQN (default hyperparameters) on the last 10 cues",
    "recurrent-ppo-cue": "sb3-contrib RecurrentPPO (LSTM, defaults) on the cue alone",
    "dqn-flat": "SB3 DQN (defaults) on the cue and the frames, flattened",
}
_SB3 = {
    "dqn-cue-stack": ("dqn", "cue-stack:10"),
    "recurrent-ppo-cue": ("recurrent-ppo", "cue"),
    "dqn-flat": ("dqn", "flat"),
}


def missing_sb3_modules(agents: Sequence[str]) -> dict[str, list[str]]:
    """The deep RL agents among ``agents`` whose modules (torch, Stable-Baselines3 or
    sb3-contrib: the ``sb3`` extra) are not installed: agent -> missing modules. Found
    without importing them."""
    import importlib.util

    from .policies import SB3_ALGORITHMS

    missing: dict[str, list[str]] = {}
    for agent in agents:
        if agent in _SB3:
            needed = ("torch", SB3_ALGORITHMS[_SB3[agent][0]][0])
            absent = [m for m in needed if importlib.util.find_spec(m) is None]
            if absent:
                missing[agent] = absent
    return missing


@dataclass(frozen=True)
class BaselineSizes:
    """Training and evaluation budgets (``quick()``: a smoke run of a few seconds)."""

    td_agents: int = 3
    """Independent TD agents (GP and ideal clock)."""
    td_episodes: int = 7000
    """Episodes per TD agent (paper: 7000)."""
    checkpoint_every: int = 1000
    """TD agents are frozen and probed every this many episodes, from this episode on."""
    td_trials: int = 40
    """Probe trials per interval, TD checkpoint and agent."""
    step_counter_episodes: int = 3000
    """Training episodes of the step counter."""
    trials: int = 250
    """Probe trials per interval of single agents (8 x 250 = 2000 episodes)."""
    sb3_timesteps: int = 50_000
    """Training steps of each Stable-Baselines3 DQN (about 15 CPU-minutes on one core)."""
    recurrent_timesteps: int = 8192
    """Training steps of RecurrentPPO (an LSTM: ~20x slower per step than DQN on a CPU)."""

    @classmethod
    def quick(cls) -> BaselineSizes:
        return cls(
            td_agents=1,
            td_episodes=600,
            checkpoint_every=300,
            td_trials=4,
            step_counter_episodes=600,
            trials=20,
            sb3_timesteps=2000,
            recurrent_timesteps=1024,
        )


def _td_policies(
    variant: str, agent: str, sizes: BaselineSizes, seed: int
) -> tuple[list[Callable[[Any], int]], list[Callable[[Any], int]], dict[str, Any]]:
    """Checkpoint policies of every TD agent, the final ones, and the training summary."""
    env_id, _ = VARIANTS[variant]
    checkpoints: list[Callable[[Any], int]] = []
    finals: list[Callable[[Any], int]] = []
    late_points: list[float] = []
    for k in range(sizes.td_agents):
        env = make_env(env_id)
        if agent == "ideal":
            env = OracleIntervalObservation(env)
            perception: Any = OraclePerception()
        else:
            perception = gp_perception(env.unwrapped.world_config, seed=seed * 1000 + 500 + k)  # type: ignore[attr-defined]
        env.reset(seed=seed * 1000 + k)
        td = TDAgent(perception, seed=seed * 1000 + k)
        points: list[int] = []

        def count(info: dict[str, Any], seen: list[int] = points) -> None:
            seen.append(int(info["points"]))

        done = 0
        while done < sizes.td_episodes:
            n = min(sizes.checkpoint_every, sizes.td_episodes - done)
            td.train(env, n, on_episode=count)
            done += n
            checkpoints.append(td.policy())
        finals.append(td.policy())
        late_points.append(float(np.mean(np.array(points[sizes.checkpoint_every :]) == 4)))
        env.close()
    training = {
        "agents": sizes.td_agents,
        "episodes": sizes.td_episodes,
        "checkpoints_per_agent": len(checkpoints) // sizes.td_agents,
        "accuracy_while_learning": float(np.mean(late_points)),
    }
    return checkpoints, finals, training


def _row(variant: str, agent: str, sizes: BaselineSizes, seed: int) -> dict[str, Any]:
    env_id, probes = VARIANTS[variant]
    started = time.perf_counter()
    eval_seed = seed * 1000 + 900
    observation = "dict"
    final: dict[str, Any] | None = None
    if agent in ("gp", "ideal"):
        checkpoints, finals, training = _td_policies(variant, agent, sizes, seed)
        observation = OracleIntervalObservation if agent == "ideal" else "dict"  # type: ignore[assignment]
        result = evaluate_agent(
            checkpoints,
            env_id,
            observation=observation,
            intervals_s=probes,
            n_trials=sizes.td_trials,
            seed=eval_seed,
        )
        final = evaluate_agent(
            finals,
            env_id,
            observation=observation,
            intervals_s=probes,
            n_trials=sizes.td_trials * training["checkpoints_per_agent"],
            seed=eval_seed,
        )
        budget = f"{sizes.td_agents} x {sizes.td_episodes} episodes"
    elif agent == "step-counter":
        env = make_env(env_id)
        env.reset(seed=seed * 1000)
        counter = StepCounterAgent(seed=seed).train(env, sizes.step_counter_episodes)
        result = evaluate_agent(
            counter.policy(), env_id, intervals_s=probes, n_trials=sizes.trials, seed=eval_seed
        )
        training = {"episodes": sizes.step_counter_episodes}
        budget = f"{sizes.step_counter_episodes} episodes"
    elif agent in _SB3:
        from .deep_rl import train_sb3
        from .policies import SB3Policy

        algorithm, observation = _SB3[agent]
        steps = sizes.recurrent_timesteps if algorithm == "recurrent-ppo" else sizes.sb3_timesteps
        model = train_sb3(
            algorithm, env_id, observation=observation, total_timesteps=steps, seed=seed
        )
        result = evaluate_agent(
            SB3Policy(model),
            env_id,
            observation=observation,
            intervals_s=probes,
            n_trials=sizes.trials,
            seed=eval_seed,
        )
        training = {"timesteps": steps, "algorithm": algorithm, "observation": observation}
        budget = f"{steps // 1000} k steps"
    else:
        raise ValueError(f"unknown agent {agent!r}; known: {', '.join(AGENTS)}")
    row = {
        "variant": variant,
        "env_id": env_id,
        "agent": agent,
        "description": AGENTS[agent],
        "budget": budget,
        "training": training,
        "seed": seed,
        "run_time_s": time.perf_counter() - started,
        **_headline(result),
        "result": result,
    }
    if final is not None:
        row["final_only"] = {**_headline(final), "result": final}
    return row


def _headline(result: dict[str, Any]) -> dict[str, Any]:
    """The table's numbers. A curve that does not constrain its fit (flat, a step, or a
    PSE outside the tested intervals: the analysis fit's flags) has no PSE or Weber
    fraction (None)."""
    ps, ev = result["psychometric"], result["evaluation"]
    fit = None
    if len(ps["intervals_s"]) >= 2:
        fit = fit_cumulative_gaussian(
            ps["intervals_s"], ps["p_long"], ps["n_trials"], ci=None, on_unconstrained="ignore"
        ).to_dict()
    reason = undetermined(fit)
    pse = None if reason else float(ps["pse_s"])
    return {
        "accuracy": ev["accuracy"],
        "accuracy_se": ev["accuracy_se"],
        "n_episodes": ev["n_episodes"],
        "pse_s": pse,
        "weber_fraction": None if pse is None else float(ps["weber_fraction"]),
        "rmse_vs_mouse": ps["rmse_vs_mouse"],
        "monotone": ev["monotone"],
        "curve": {"a step": "step", "without a midpoint in the tested range": "no PSE"}.get(
            reason, reason
        ),
    }


def refresh_headlines(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows with their table numbers recomputed from their stored results."""
    out = []
    for row in rows:
        new = {**row, **_headline(row["result"])}
        if "final_only" in row:
            new["final_only"] = {**row["final_only"], **_headline(row["final_only"]["result"])}
        out.append(new)
    return out


def _cell(value: Any, digits: int) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def _curve(row: dict[str, Any]) -> str:
    shape = row.get("curve", "")
    if shape:
        return str(shape)
    return "monotone" if row["monotone"] else "not monotone"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    lines = [
        "| variant | agent | training | accuracy (SE) | PSE s | Weber | RMSE vs mice | curve | eval episodes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['variant']} | {r['agent']} | {r['budget']} | {_cell(r['accuracy'], 3)} "
            f"({_cell(r['accuracy_se'], 3)}) | {_cell(r['pse_s'], 2)} | "
            f"{_cell(r['weber_fraction'], 2)} | {_cell(r['rmse_vs_mouse'], 3)} | "
            f"{_curve(r)} | {r['n_episodes']} |"
        )
    return "\n".join(lines)


def _row_task(task: tuple[str, str, BaselineSizes, int]) -> dict[str, Any]:
    """One (variant, agent) row, in a worker process (a picklable module-level function)."""
    return _row(*task)


def run_baselines(
    out_dir: str | Path,
    *,
    variants: Sequence[str] = ("paper", "hidden"),
    agents: Sequence[str] = ("gp", "ideal", "step-counter", "dqn-cue-stack"),
    sizes: BaselineSizes | None = None,
    seed: int = 0,
    workers: int = 1,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Train and evaluate every agent on every variant; write and return the rows.

    Rows already in ``out_dir/baselines.json`` for other (variant, agent) pairs are kept.
    ``workers`` > 1 runs rows in that many processes (joblib/loky, through
    :func:`~chronoception.executor.map_unordered`); every row has its own seeds,
    so the rows are the same whatever the number of workers (apart from ``run_time_s``).
    """
    for name in variants:
        if name not in VARIANTS:
            raise ValueError(f"unknown variant {name!r}; known: {', '.join(VARIANTS)}")
    for name in agents:
        if name not in AGENTS:
            raise ValueError(f"unknown agent {name!r}; known: {', '.join(AGENTS)}")
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "baselines.json"
    rows: list[dict[str, Any]] = []
    if path.exists():
        rows = refresh_headlines(json.loads(path.read_text()).get("rows", []))
    size = sizes if sizes is not None else BaselineSizes()
    order = {(v, a): i for i, (v, a) in enumerate((v, a) for v in VARIANTS for a in AGENTS)}
    tasks = [(variant, agent, size, seed) for variant in variants for agent in agents]

    def commit(row: dict[str, Any]) -> None:
        nonlocal rows
        key = (row["variant"], row["agent"])
        rows = [r for r in rows if (r["variant"], r["agent"]) != key] + [row]
        rows.sort(key=lambda r: order.get((r["variant"], r["agent"]), len(order)))
        data = {"sizes": asdict(size), "rows": rows}
        atomic_write_text(path, json.dumps(_nan_to_none(data), indent=2, allow_nan=False))
        atomic_write_text(directory / "baselines.md", format_table(rows) + "\n")

    if workers == 1:
        for task in tasks:
            if progress is not None:
                progress(f"{task[0]} / {task[1]}")
            commit(_row(*task))
        return rows
    from ..executor import map_unordered

    if progress is not None:
        progress(f"{len(tasks)} rows on {workers} worker processes")
    for index, row in map_unordered(_row_task, tasks, workers=workers):
        if progress is not None:
            progress(f"done: {tasks[index][0]} / {tasks[index][1]} ({row['run_time_s']:.0f} s)")
        commit(row)
    return rows

"""``chronoception train``: a thin typer layer over :func:`chronoception.learning.train`.

The lead registers it with ``app.command("train")(train_command)``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from chronoception.learning.config import TrainingConfig
from chronoception.learning.metrics import (
    fraction_correct_far_from_boundary,
    point_of_subjective_equality,
    psychometric_curve,
    td_error_ratio,
)
from chronoception.learning.result import write_parquet
from chronoception.learning.timers import CountingTiming, GPTiming, IdealTiming, TimingConfig
from chronoception.learning.training import train
from chronoception.representation import (
    CompleteSerialCompound,
    Microstimuli,
    Presence,
    StimulusRepresentation,
)
from chronoception.tasks.world_config import SyntheticWorld

__all__ = ["train_command"]

REPRESENTATIONS: dict[str, type[StimulusRepresentation]] = {
    "microstimuli": Microstimuli,
    "csc": CompleteSerialCompound,
    "presence": Presence,
}
TIMINGS: dict[str, type[TimingConfig]] = {
    "gp": GPTiming,
    "ideal": IdealTiming,
    "counting": CountingTiming,
}
WORLDS = ("ou",)
DEFAULT_OUT = Path("results/train")


def _choose(value: str, options: tuple[str, ...] | list[str], flag: str) -> str:
    key = value.strip().lower()
    if key not in options:
        raise typer.BadParameter(
            f"unknown {flag} {value!r}; choose one of: {', '.join(options)}", param_hint=flag
        )
    return key


def train_command(
    episodes: Annotated[
        int, typer.Option("--episodes", help="Episodes per agent (paper: 7000).")
    ] = 7000,
    agents: Annotated[int, typer.Option("--agents", help="Independent agents (seeds) K.")] = 1,
    representation: Annotated[
        str, typer.Option("--representation", help="microstimuli | csc | presence")
    ] = "microstimuli",
    timer: Annotated[str, typer.Option("--timer", help="gp | ideal | counting")] = "gp",
    world: Annotated[
        str, typer.Option("--world", help="World behind the frames: ou (synthetic OU).")
    ] = "ou",
    seed: Annotated[int, typer.Option("--seed", help="Run seed (same seed, same results).")] = 0,
    out: Annotated[
        Path, typer.Option("--out", help="Directory for episodes.parquet and td_errors.parquet.")
    ] = DEFAULT_OUT,
    td_errors: Annotated[
        bool, typer.Option("--td-errors/--no-td-errors", help="Record every step's TD error.")
    ] = True,
    json_output: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Train agents on the interval-discrimination task; write DIR/episodes.parquet and
    DIR/td_errors.parquet and print a summary."""
    if episodes <= 0:
        raise typer.BadParameter(
            f"must be a positive integer, got {episodes}", param_hint="--episodes"
        )
    if agents <= 0:
        raise typer.BadParameter(f"must be a positive integer, got {agents}", param_hint="--agents")
    if seed < 0:
        raise typer.BadParameter(f"must be a non-negative integer, got {seed}", param_hint="--seed")
    rep_name = _choose(representation, list(REPRESENTATIONS), "--representation")
    timer_name = _choose(timer, list(TIMINGS), "--timer")
    _choose(world, WORLDS, "--world")
    try:
        config = TrainingConfig(
            n_episodes=episodes,
            n_agents=agents,
            seed=seed,
            representation=REPRESENTATIONS[rep_name](),
            timing=TIMINGS[timer_name](),
            world=SyntheticWorld(),
            record_td_errors=td_errors,
        )
    except ValueError as error:
        raise typer.BadParameter(str(error)) from error

    console = Console(stderr=True)
    with Progress(
        TextColumn("training"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        disable=json_output,
    ) as bar:
        task_id = bar.add_task("episodes", total=episodes * agents)
        result = train(config, progress=lambda n: bar.advance(task_id, n))
    paths = write_parquet(result, out)

    first = min(1000, episodes - 1)
    points = np.asarray(result.episodes["points"], dtype=np.float64)
    curve = psychometric_curve(result, first)
    summary: dict[str, object] = {
        "agents": agents,
        "episodes": episodes,
        "representation": rep_name,
        "timer": timer_name,
        "seed": seed,
        "mean_points_after_episode": {
            "episode": first,
            "points": float(np.mean(points[np.asarray(result.episodes["episode"]) >= first])),
        },
        "correct_far_from_boundary": fraction_correct_far_from_boundary(result, first),
        "psychometric": {
            "interval_s": curve["interval_s"].round(6).tolist(),
            "p_long": curve["p_long"].tolist(),
        },
        "pse_s": point_of_subjective_equality(curve["interval_s"], curve["p_long"]),
        "files": {name: str(path) for name, path in paths.items()},
    }
    if td_errors and episodes >= 1000:
        summary["td_error_ratio_last500_first500"] = td_error_ratio(result)
    if json_output:
        typer.echo(json.dumps(summary, indent=2))
        return
    table = Table(title=f"{agents} agent(s), {episodes} episodes, {rep_name}, {timer_name} timer")
    table.add_column("interval [s]")
    table.add_column("P(Long)")
    for x, p in zip(curve["interval_s"], curve["p_long"], strict=True):
        table.add_row(f"{x:.2f}", f"{p:.3f}")
    out_console = Console()
    out_console.print(table)
    out_console.print(
        f"4-point episodes >= 0.45 s from the boundary (from episode {first}): "
        f"{summary['correct_far_from_boundary']:.3f}; PSE {summary['pse_s']:.3f} s"
    )
    if "td_error_ratio_last500_first500" in summary:
        out_console.print(
            "reward-time |TD error|, last 500 / first 500 episodes: "
            f"{summary['td_error_ratio_last500_first500']:.3f}"
        )
    out_console.print(f"wrote {paths['episodes']} and {paths['td_errors']}")

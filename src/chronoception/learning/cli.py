"""``chronoception train``: a thin typer layer over :func:`chronoception.learning.train`.

Registered by ``chronoception.cli``. Only the configs are imported here (the help's
defaults and choices); the trainer and its tables are imported when the command runs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer

from chronoception.cli_options import component_option, output_dir, seed_option
from chronoception.learning.config import TrainingConfig
from chronoception.learning.timer_base import TIMERS
from chronoception.registry import Registry, config_fields
from chronoception.representation import REPRESENTATIONS
from chronoception.worlds.base import WORLDS

if TYPE_CHECKING:
    from chronoception.learning.result import TrainingResult

__all__ = ["train_command"]

DEFAULT_OUT = Path("results/train")
#: train's defaults and help are TrainingConfig's own (read without making one, so that no
#: component is imported)
_FIELDS = {f.name: f for f in config_fields(TrainingConfig)}
_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(TrainingConfig)}


def _default(registry: Registry[Any], attribute: str) -> str:
    return registry.default_name(TrainingConfig, attribute)


def _help(registry: Registry[Any], what: str) -> str:
    return f"{what}: {registry.describe()}."


def train_command(
    episodes: Annotated[
        int, typer.Option("--episodes", min=1, help=_FIELDS["n_episodes"].help)
    ] = _DEFAULTS["n_episodes"],
    agents: Annotated[
        int, typer.Option("--agents", min=1, help=_FIELDS["n_agents"].help)
    ] = _DEFAULTS["n_agents"],
    representation: Annotated[
        str,
        typer.Option("--representation", help=_help(REPRESENTATIONS, "Stimulus representation")),
    ] = _default(REPRESENTATIONS, "representation"),
    timer: Annotated[
        str, typer.Option("--timer", help=_help(TIMERS, "How the interval is perceived"))
    ] = _default(TIMERS, "timer"),
    world: Annotated[
        str, typer.Option("--world", help=_help(WORLDS, "World behind the frames"))
    ] = _default(WORLDS, "world"),
    representation_option: Annotated[
        list[str] | None, component_option("representation", "-r", "width=0.2")
    ] = None,
    timer_option: Annotated[
        list[str] | None, component_option("timer", "-t", "n_frames=40")
    ] = None,
    world_option: Annotated[
        list[str] | None, component_option("world", "-w", "n_sensors=5, or sensor_step=K")
    ] = None,
    seed: Annotated[int, seed_option()] = 0,
    out: Annotated[
        Path, output_dir("Directory for episodes.parquet and td_errors.parquet.")
    ] = DEFAULT_OUT,
    td_errors: Annotated[
        bool, typer.Option("--td-errors/--no-td-errors", help=_FIELDS["record_td_errors"].help)
    ] = _DEFAULTS["record_td_errors"],
    json_output: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Train agents on the interval-discrimination task; write DIR/episodes.parquet and
    DIR/td_errors.parquet and print a summary."""
    from chronoception.learning.result import write_parquet

    # bad names, options and values: one-line ValueErrors (chronoception.cli.main: exit 2)
    names = {
        "representation": REPRESENTATIONS.canonical(representation),
        "timer": TIMERS.canonical(timer),
        "world": WORLDS.canonical(world),
    }
    config = _training_config(
        episodes,
        agents,
        seed,
        names,
        {"representation": representation_option, "timer": timer_option, "world": world_option},
        td_errors,
    )
    result = _train_with_progress(config, quiet=json_output)
    paths = write_parquet(result, out)
    summary = _summary(config, names, result, paths)
    if json_output:
        typer.echo(json.dumps(summary, indent=2))
    else:
        _print_summary(summary)


def _training_config(
    episodes: int,
    agents: int,
    seed: int,
    names: dict[str, str],
    options: dict[str, list[str] | None],
    td_errors: bool,
) -> TrainingConfig:
    """The run the options ask for: each component by its (canonical) name and its
    ``KEY=VALUE`` options (``--representation-option`` and so on)."""
    from chronoception.registry import parse_assignments
    from chronoception.worlds import make_world_config

    def assignments(kind: str) -> dict[str, str]:
        return parse_assignments(options[kind] or [], f"--{kind}-option")

    return TrainingConfig(
        n_episodes=episodes,
        n_agents=agents,
        seed=seed,
        representation=REPRESENTATIONS.make(
            names["representation"], assignments("representation"), text=True
        ),
        timer=TIMERS.make(names["timer"], assignments("timer"), text=True),
        world=make_world_config(names["world"], assignments("world"), text=True),
        record_td_errors=td_errors,
    )


def _train_with_progress(config: TrainingConfig, quiet: bool) -> TrainingResult:
    """Train, with a progress bar on stderr unless ``quiet``."""
    from chronoception.learning.training import train
    from chronoception.progress import progress_bar

    with progress_bar("training", quiet=quiet) as bar:
        task_id = bar.add_task("episodes", total=config.n_episodes * config.n_agents)
        return train(config, progress=lambda n: bar.advance(task_id, n))


def _summary(
    config: TrainingConfig,
    names: dict[str, str],
    result: TrainingResult,
    paths: dict[str, Path],
) -> dict[str, object]:
    """The run's summary (the ``--json`` output): the psychometric curve, PSE, scores."""
    from chronoception.analysis.psychometric_fit import point_of_subjective_equality
    from chronoception.learning.metrics import (
        fraction_correct_far_from_boundary,
        td_error_ratio,
        training_psychometric_curve,
    )

    episodes = config.n_episodes
    first = min(1000, episodes - 1)
    points = np.asarray(result.episodes["points"], dtype=np.float64)
    curve = training_psychometric_curve(result, first)
    try:
        far = fraction_correct_far_from_boundary(result, first)
    except ValueError:  # no episode that far from the boundary (a short run): as in sweep
        far = math.nan
    summary: dict[str, object] = {
        "agents": config.n_agents,
        "episodes": episodes,
        "representation": names["representation"],
        "timer": names["timer"],
        "world": names["world"],
        "seed": config.seed,
        "mean_points_after_episode": {
            "episode": first,
            "points": float(np.mean(points[np.asarray(result.episodes["episode"]) >= first])),
        },
        "correct_far_from_boundary": far,
        "psychometric": {
            "interval_s": curve.intervals_s.round(6).tolist(),
            "p_long": curve.p_long.tolist(),
        },
        "pse_s": point_of_subjective_equality(curve.intervals_s, curve.p_long, curve.n_trials),
        "files": {name: str(path) for name, path in paths.items()},
    }
    if config.record_td_errors and episodes >= 1000:
        summary["td_error_ratio_last500_first500"] = td_error_ratio(result)
    return summary


def _print_summary(summary: dict[str, Any]) -> None:
    """The summary for a reader: the P(Long) table and the scores."""
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"{summary['agents']} agent(s), {summary['episodes']} episodes, "
        f"{summary['representation']}, {summary['timer']} timer"
    )
    table.add_column("interval [s]")
    table.add_column("P(Long)")
    psychometric = summary["psychometric"]
    for x, p in zip(psychometric["interval_s"], psychometric["p_long"], strict=True):
        table.add_row(f"{x:.2f}", f"{p:.3f}")
    out_console = Console()
    out_console.print(table)
    first = summary["mean_points_after_episode"]["episode"]
    out_console.print(
        f"4-point episodes >= 0.45 s from the boundary (from episode {first}): "
        f"{summary['correct_far_from_boundary']:.3f}; PSE {summary['pse_s']:.3f} s"
    )
    if "td_error_ratio_last500_first500" in summary:
        out_console.print(
            "reward-time |TD error|, last 500 / first 500 episodes: "
            f"{summary['td_error_ratio_last500_first500']:.3f}"
        )
    files = summary["files"]
    out_console.print(f"wrote {files['episodes']} and {files['td_errors']}")

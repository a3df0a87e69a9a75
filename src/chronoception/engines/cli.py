"""``chronoception sweep``, ``fit`` and ``fit-recovery``: thin typer layers over the engines.

Registered by ``chronoception.cli``. The settings' dataclasses give the help's defaults;
the engines run (and are imported) when a command does.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
from pathlib import Path
from statistics import median
from typing import Annotated, Any

import typer

from chronoception.cli_options import input_file, output_dir, seed_option
from chronoception.engines.fit_grid import BOUNDARIES, FitSettings
from chronoception.engines.recovery import recover
from chronoception.executor import ENGINES
from chronoception.progress import progress_bar

__all__ = ["fit_command", "fit_recovery_command", "format_fit", "sweep_command"]


def _engine(engine: str, scheduler: str | None, workers: int) -> str:
    key = engine.strip().lower()
    if key not in ENGINES:
        raise typer.BadParameter(
            f"unknown engine {engine!r}; choose one of: {', '.join(ENGINES)}", param_hint="--engine"
        )
    if scheduler is not None and key != "dask":
        raise typer.BadParameter(
            "a scheduler address needs --engine dask", param_hint="--scheduler"
        )
    return key


# the execution options both commands share
EngineOption = Annotated[str, typer.Option("--engine", help="local (joblib) | dask")]
SchedulerOption = Annotated[
    str | None, typer.Option("--scheduler", help="Dask scheduler address; none: a LocalCluster.")
]
WorkersOption = Annotated[int, typer.Option("--workers", min=1, help="Worker processes.")]


def sweep_command(
    config: Annotated[Path, input_file("Sweep config (TOML): seeds, [fixed], [grid].")],
    out: Annotated[Path, output_dir("Directory for results.parquet (resumable).")] = Path(
        "results/sweep"
    ),
    engine: EngineOption = "local",
    scheduler: SchedulerOption = None,
    workers: WorkersOption = 2,
    json_output: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Run a parameter sweep: every cell of the grid x seeds trains and summarises agents;
    one row per cell in DIR/results.parquet. Run it again to resume."""
    from rich.console import Console

    from chronoception.engines.sweep import load_sweep_config, run_sweep

    key = _engine(engine, scheduler, workers)
    plan = load_sweep_config(config)
    with progress_bar("sweep", quiet=json_output) as bar:
        task = bar.add_task("cells", total=len(plan.cells))

        def report(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        path = run_sweep(
            plan, out, engine=key, workers=workers, scheduler=scheduler, progress=report
        )
    summary = {"cells": len(plan.cells), "varied": list(plan.varied), "results": str(path)}
    if json_output:
        typer.echo(json.dumps(summary, indent=2))
    else:
        Console().print(f"{len(plan.cells)} cells -> {path}")


# Bad grid values are one-line errors, exit code 2 (``chronoception.cli.main``).
def _floats(text: str, flag: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{flag}: expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise ValueError(f"{flag}: give at least one value")
    return values


def _ints(text: str, flag: str) -> tuple[int, ...]:
    values = _floats(text, flag)
    if any(not math.isfinite(v) or v != int(v) for v in values):
        raise ValueError(f"{flag}: expected comma-separated integers, got {text!r}")
    return tuple(int(v) for v in values)


def _choices(text: str, flag: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
    values = tuple(v.strip().lower() for v in text.split(",") if v.strip())
    if not values:
        raise ValueError(f"{flag}: give at least one value")
    for v in values:
        if v not in allowed:
            raise ValueError(f"{flag}: unknown value {v!r}; choose from {', '.join(allowed)}")
    return values


#: ``fit``'s defaults are FitSettings' own
_FIT: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(FitSettings)}


def _csv(values: tuple[Any, ...]) -> str:
    return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values)


def fit_command(
    behaviour: Annotated[Path, input_file("CSV with columns interval_s, p_long[, n_trials].")],
    out: Annotated[
        Path | None,
        output_dir("Directory for fit.json and fit.png [default: BEHAVIOUR's folder/STEM_fit]."),
    ] = None,
    sensors: Annotated[str, typer.Option("--sensors", help="Candidate M (beams).")] = _csv(
        _FIT["sensors"]
    ),
    frames: Annotated[str, typer.Option("--frames", help="Candidate N (frames).")] = _csv(
        _FIT["frames"]
    ),
    beta: Annotated[str, typer.Option("--beta", help="Candidate microstimulus widths.")] = _csv(
        _FIT["beta"]
    ),
    boundary: Annotated[
        str,
        typer.Option(
            "--boundary",
            help=f"Candidate rewards of the 1.5 s boundary interval: {'|'.join(BOUNDARIES)}.",
        ),
    ] = _csv(_FIT["boundary"]),
    lapse: Annotated[
        str, typer.Option("--lapse", help="Candidate lapse rates (share of random choices).")
    ] = _csv(_FIT["lapse"]),
    episodes: Annotated[
        int, typer.Option("--episodes", min=2, help="Training episodes per agent.")
    ] = _FIT["episodes"],
    agents: Annotated[int, typer.Option("--agents", min=1, help="Agents per grid cell.")] = _FIT[
        "agents"
    ],
    probe_trials: Annotated[
        int, typer.Option("--probe-trials", min=1, help="Probe trials per agent and interval.")
    ] = _FIT["probe_trials"],
    bootstrap: Annotated[
        int, typer.Option("--bootstrap", min=0, help="Bootstrap replicates.")
    ] = _FIT["bootstrap"],
    assumed_trials: Annotated[
        int,
        typer.Option(
            "--assumed-trials", min=1, help="Trials per interval when the CSV has no n_trials."
        ),
    ] = 100,
    seed: Annotated[int, seed_option("Run seed of the simulations.")] = _FIT["seed"],
    engine: EngineOption = "local",
    scheduler: SchedulerOption = None,
    workers: WorkersOption = 2,
    json_output: Annotated[bool, typer.Option("--json", help="Print the fit as JSON.")] = False,
) -> None:
    """Fit the model's perception (M beams, N frames), microstimulus width and the reward
    of the boundary interval to an animal's psychometric data by binomial likelihood over
    simulated agents, with bootstrap 95 % intervals; reports what the data identify (the
    effective evidence (N - 1) M, the Weber fraction of perception, the lapse rate: M and
    N alone are confounded); writes fit.json and fit.png (plot of data vs fitted model)."""
    from rich.console import Console

    from chronoception.engines.fit import fit_behaviour, plot_fit, read_behaviour
    from chronoception.io import atomic_write_text

    key = _engine(engine, scheduler, workers)
    data = read_behaviour(behaviour, assumed_trials=assumed_trials)
    settings = FitSettings(
        sensors=_ints(sensors, "--sensors"),
        frames=_ints(frames, "--frames"),
        beta=_floats(beta, "--beta"),
        boundary=_choices(boundary, "--boundary", BOUNDARIES),
        lapse=_floats(lapse, "--lapse"),
        episodes=episodes,
        agents=agents,
        probe_trials=probe_trials,
        seed=seed,
        bootstrap=bootstrap,
    )
    with progress_bar("fit", quiet=json_output) as bar:
        task = bar.add_task("simulations", total=None)

        def report(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        result = fit_behaviour(
            data, settings, engine=key, workers=workers, scheduler=scheduler, progress=report
        )
    summary: dict[str, Any] = result.to_dict()
    directory = out if out is not None else behaviour.parent / f"{behaviour.stem}_fit"
    directory.mkdir(parents=True, exist_ok=True)
    plot = plot_fit(result, directory / "fit.png")
    summary["files"] = {"json": str(directory / "fit.json"), "plot": str(plot)}
    atomic_write_text(directory / "fit.json", json.dumps(summary, indent=2))
    if json_output:
        typer.echo(json.dumps(summary, indent=2))
        return
    console = Console(highlight=False)
    for line in format_fit(summary):
        console.print(line, markup=False)
    console.print(f"RMSE {summary['rmse']:.4f}; wrote {directory / 'fit.json'} and {plot}")


def format_fit(summary: dict[str, Any]) -> list[str]:
    """The printed summary of a fit's JSON: the identifiable combinations with their 95 %
    intervals first, then the grid values (M and N with their confounding)."""
    from chronoception.engines.fit_grid import PARAMETERS

    lines = ["identified (95 % bootstrap interval; width as a share of the grid's range):"]
    for name, c in summary["identifiable"].items():
        lo, hi = c["interval95"]
        share = c["width_fraction"]
        width = "n/a" if share is None else f"{share:.2f}"
        line = f"  {name:18s} {c['estimate']:.4g}   95 % [{lo:.4g}, {hi:.4g}]   width {width}"
        if "perceptual_cv_theory" in c:
            cv = c["perceptual_cv_theory"]
            line += (
                f"   (CV sqrt(2/((N-1)M)) {cv['estimate']:.3f}, "
                f"[{cv['interval95'][0]:.3f}, {cv['interval95'][1]:.3f}])"
            )
        lines.append(line)
    lines.append("grid values of the best point:")
    p, ci = summary["parameters"], summary["interval95"]
    for name in PARAMETERS:
        if isinstance(p[name], str):
            lines.append(f"  {name:8s} {p[name]}   95 % set {{{', '.join(ci[name])}}}")
        else:
            note = "   (confounded, see below)" if name in ("sensors", "frames") else ""
            lines.append(f"  {name:8s} {p[name]:g}   95 % [{ci[name][0]:g}, {ci[name][1]:g}]{note}")
    noise = summary.get("noise")
    if noise:
        lines.append(
            f"noise at the fit: data's binomial SE median {median(noise['data_binomial_se']):.3f}, "
            f"simulated curve's SE median {median(noise['simulation_se']):.3f} "
            f"({noise['agents_per_cell']} agents per cell; simulation's share of the variance "
            f"{noise['simulation_share']:.2f})"
        )
    lines.append(f"note: {summary['confounding']}")
    return lines


#: ``fit-recovery``'s defaults are :func:`~chronoception.engines.recovery.recover`'s own
_RECOVER: dict[str, Any] = {
    name: p.default for name, p in inspect.signature(recover).parameters.items()
}


def fit_recovery_command(
    n_trials: Annotated[
        int,
        typer.Option("--n-trials", min=1, help="Trials per interval of each synthetic animal."),
    ] = _RECOVER["n_trials"],
    seed: Annotated[
        int,
        seed_option("Seed of the first synthetic animal (must differ from the fit's, 0)."),
    ] = _RECOVER["seed"],
    agents: Annotated[
        int,
        typer.Option("--agents", min=1, help="Agents per grid cell and per synthetic animal."),
    ] = _FIT["agents"],
    engine: EngineOption = "local",
    scheduler: SchedulerOption = None,
    workers: WorkersOption = 2,
    json_output: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Parameter recovery of fit: synthetic animals of known parameters (points of the
    default grid) are simulated at the mice's intervals and fitted back; per identifiable
    combination, truth, estimate, 95 % interval, whether it covers the truth and its width
    as a share of the grid's range (recovered: covers, at most a third). Also fits the
    mice (the grid is simulated once)."""
    from chronoception.engines.recovery import format_recovery

    key = _engine(engine, scheduler, workers)
    settings = FitSettings(agents=agents)
    result = recover(
        settings=settings,
        n_trials=n_trials,
        seed=seed,
        engine=key,
        workers=workers,
        scheduler=scheduler,
    )
    typer.echo(json.dumps(result, indent=2) if json_output else format_recovery(result))

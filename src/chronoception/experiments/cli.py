"""``chronoception reproduce`` and ``chronoception perception-benchmark``: thin typer
layers over :func:`.reproduce.reproduce` and :func:`.perception_benchmark.run_perception_benchmark`.

Registered by ``chronoception.cli``; the experiments are imported when the command runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..cli_options import output_dir, quick_option, seed_option
from .config import REPRODUCIBLE_WORLDS, ReproduceConfig, reproducible_world

__all__ = ["perception_benchmark_command", "reproduce_command"]


def reproduce_command(
    out: Annotated[Path, output_dir("Directory for report.html, results.json, *.png.")] = Path(
        "results"
    ),
    quick: Annotated[bool, quick_option("Everything small (tests, a first look): < 60 s.")] = False,
    seed: Annotated[int, seed_option()] = 0,
    world: Annotated[
        str,
        typer.Option(
            "--world",
            help=f"World behind the learning results: {' | '.join(REPRODUCIBLE_WORLDS)}.",
        ),
    ] = ReproduceConfig.world,
) -> None:
    """Reproduce every result of the paper: DIR/report.html and DIR/results.json."""
    from rich.console import Console

    from .reproduce import reproduce

    key = reproducible_world(world)  # one line, exit code 2 (chronoception.cli.main)
    cfg = ReproduceConfig.make(seed=seed, world=key, quick=quick)
    results = reproduce(cfg, out, Console(stderr=True))
    ps = results["psychometric"]
    typer.echo(
        f"psychometric ({ps['world']}): PSE {ps['pse_s']:.3f} s (mice "
        f"{ps['mouse']['pse_s']:.2f}), Weber {ps['weber_fraction']:.3f}, RMSE vs mice "
        f"{ps['rmse_vs_mouse']:.3f}; run time {results['run_time_s']:.0f} s"
    )
    typer.echo(f"wrote {out / 'report.html'} and {out / 'results.json'}")


def perception_benchmark_command(
    out: Annotated[
        Path,
        output_dir("Directory for perception_benchmark.json, .csv, .md (the tables) and .png."),
    ] = Path("results"),
    quick: Annotated[
        bool, quick_option("Two small robot variants and the OU world (tests): < 60 s.")
    ] = False,
    seed: Annotated[int, seed_option("Run seed (same seed, same rows).")] = 0,
    workers: Annotated[
        int, typer.Option("--workers", min=1, help="Worker processes (variants in parallel).")
    ] = 2,
    cache: Annotated[
        Path | None,
        typer.Option(
            "--cache",
            help="An existing directory that keeps recordings and fitted models between "
            "runs (the rows are the same with or without it).",
            exists=True,
            file_okay=False,
            dir_okay=True,
            writable=True,
        ),
    ] = None,
) -> None:
    """Perceived time across worlds: every estimator, matched and held-out, 2-30 s."""
    from rich.console import Console

    from .perception_benchmark import (
        DEFAULT_ESTIMATORS,
        QUICK_ESTIMATORS,
        BenchmarkConfig,
        coverage_summary,
        run_perception_benchmark,
        write_benchmark,
    )

    cfg = (
        BenchmarkConfig.quick(seed, cache) if quick else BenchmarkConfig(seed=seed, cache_dir=cache)
    )
    console = Console(stderr=True)
    result = run_perception_benchmark(
        cfg,
        QUICK_ESTIMATORS if quick else DEFAULT_ESTIMATORS,
        progress=lambda msg: console.print(msg, highlight=False),
        workers=workers,
    )
    write_benchmark(result, out)
    for row in result.rows:
        if row["estimator"] == "counting":
            continue
        typer.echo(
            f"{row['calibrated_on']:>12} -> {row['variant']:<12} {row['estimator']:<18} "
            f"{row['true_s']:4g} s: error {100 * row['rel_error']:+6.1f} %, cv "
            f"{row['cv']:.3f}, coverage {row['coverage95']:.2f}"
        )
    for name, summary in coverage_summary(result.rows).items():
        m, h = summary["matched"], summary["held_out"]
        typer.echo(
            f"{name}: matched coverage in 0.90-0.97 in {m['in_band']} of {m['cells']} cells "
            f"(an exact 95 % interval: {m['in_band_if_exact']:.1f}), outside it beyond "
            f"chance in {len(m['beyond_chance'])} cells and {len(m['worlds_beyond_chance'])} "
            f"of {len(m['worlds'])} worlds pooled; held out >= 0.85 in "
            f"{h['at_least_floor']} of {h['cells']}, below it beyond chance in "
            f"{h['below_beyond_chance']}"
        )
    typer.echo(
        f"wrote {out / 'perception_benchmark.json'}, .csv, .md and .png in "
        f"{result.run_time_s:.0f} s"
    )

"""``chronoception reproduce``: a thin typer layer over :func:`.reproduce.reproduce`.

Registered by ``chronoception.cli``; the experiments are imported when the command runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..cli_options import output_dir, seed_option
from .config import REPRODUCIBLE_WORLDS, ReproduceConfig, reproducible_world

__all__ = ["reproduce_command"]


def reproduce_command(
    out: Annotated[Path, output_dir("Directory for report.html, results.json, *.png.")] = Path(
        "results"
    ),
    quick: Annotated[
        bool, typer.Option("--quick", help="Everything small (tests, a first look): < 60 s.")
    ] = False,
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

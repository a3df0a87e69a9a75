"""``chronoception report``: rebuild report.html and the figures from a results.json.

Registered by ``chronoception.cli`` beside the other stage commands. Nothing is rerun:
the page and every PNG come from the file's fields alone, byte for byte what
``chronoception reproduce`` wrote with it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..cli_options import input_file, output_dir

__all__ = ["report_command"]


def report_command(
    results_json: Annotated[Path, input_file("A results.json written by chronoception reproduce.")],
    out: Annotated[
        Path | None,
        output_dir("Directory for report.html and *.png (default: the file's directory)."),
    ] = None,
) -> None:
    """Rebuild DIR/report.html and the PNG figures from RESULTS_JSON (nothing is rerun)."""
    from .build import read_results, write_report

    # a bad RESULTS_JSON or --out is refused at parse time, in one line and exit code 2
    # (chronoception.cli_options, chronoception.cli.main), before anything is written
    out_dir = results_json.parent if out is None else out
    written = write_report(read_results(results_json), out_dir)
    typer.echo(f"wrote {written[-1]} and {len(written) - 1} figures")

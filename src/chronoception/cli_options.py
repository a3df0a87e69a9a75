"""Options shared by every command of the ``chronoception`` command line.

Values are checked when the command line is parsed, before any work starts: numbers by
their declared ranges (``typer.Option(min=...)``), input files by ``exists=True``, and
output locations by :func:`output_file` / :func:`output_dir` (a results directory under a
regular file, or without write permission, fails at once, not after an hour of training).
Every such error is one line and exit code 2 (:func:`chronoception.cli.main`), as is a
:class:`CLIError`, which a command raises for input it refuses once it runs.

Light on purpose (Typer only): every command module imports it while ``--help`` is built.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import typer

__all__ = [
    "CLIError",
    "check_output",
    "component_option",
    "input_file",
    "output_dir",
    "output_file",
    "quick_option",
    "seed_option",
]


class CLIError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


def check_output(path: Path, *, directory: bool) -> Path:
    """``path`` if the command can create or replace it, else ``typer.BadParameter``.

    ``directory``: the output is a directory (created with its parents if missing);
    otherwise a file (its missing parent directories are created when it is written).
    """
    if path.exists():
        if directory and not path.is_dir():
            raise typer.BadParameter(f"{path} exists and is not a directory")
        if not directory and path.is_dir():
            raise typer.BadParameter(f"{path} is a directory, expected a file")
    ancestor = path if path.exists() and directory else path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise typer.BadParameter(f"cannot create {path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise typer.BadParameter(f"cannot create {path}: no permission to write in {ancestor}")
    return path


def _checked_file(value: Path | None) -> Path | None:
    return None if value is None else check_output(value, directory=False)


def _checked_dir(value: Path | None) -> Path | None:
    return None if value is None else check_output(value, directory=True)


def output_file(help: str) -> Any:
    """The ``--out`` option of a command that writes one file (checked at parse time)."""
    return typer.Option("--out", help=help, callback=_checked_file)


def output_dir(help: str) -> Any:
    """The ``--out`` option of a command that writes into a directory (checked at parse time)."""
    return typer.Option("--out", help=help, callback=_checked_dir)


def input_file(help: str) -> Any:
    """The argument naming an existing input file (a directory is refused at parse time)."""
    return typer.Argument(help=help, exists=True, dir_okay=False)


def quick_option(help: str) -> Any:
    """The ``--quick`` flag of a command that can run everything small (``help``: how small)."""
    return typer.Option("--quick", help=help)


def seed_option(help: str = "Run seed (same seed, same results).") -> Any:
    """The ``--seed`` option: a non-negative integer (``numpy.random.SeedSequence``)."""
    return typer.Option("--seed", min=0, help=help)


def component_option(kind: str, short: str, example: str) -> Any:
    """The repeatable ``--KIND-option KEY=VALUE`` of a command: a field of the chosen
    component's config (checked against it, see ``registry.make_config``)."""
    return typer.Option(
        f"--{kind}-option",
        short,
        metavar="KEY=VALUE",
        help=f"A field of the {kind}'s config, e.g. {example} (repeatable; defaults: the "
        "config's own).",
    )

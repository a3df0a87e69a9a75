"""The package's one progress bar (rich, on stderr): label, bar, done/total, elapsed, ETA.

Used by every long command (``reproduce``, ``train``, ``sweep``, ``fit``); rich is imported
when a bar is made, so importing this module costs nothing while ``--help`` is built.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress

__all__ = ["progress_bar"]


def progress_bar(label: str, *, quiet: bool = False, console: Console | None = None) -> Progress:
    """A rich ``Progress`` on ``console`` (default: stderr), hidden if ``quiet``.

    ``label`` is the text before the bar; ``"{task.description}"`` (with a width, e.g.
    ``"{task.description:<28}"``) shows each task's own name, one bar per task.
    """
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console or Console(stderr=True),
        disable=quiet,
    )

"""The package's one progress bar (rich, on stderr): label, bar, done/total, elapsed, ETA.

Used by every long command (``reproduce``, ``train``, ``sweep``, ``fit``); rich is imported
when a bar is made, so importing this module costs nothing while ``--help`` is built.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress

__all__ = ["progress_bar"]


def progress_bar(label: str, *, quiet: bool = False, console: Console | None = None) -> Progress:
    """A rich ``Progress`` on ``console`` (default: stderr), hidden if ``quiet``.

    ``label`` is the text before the bar; ``"{task.description}"`` (with a width, e.g.
    ``"{task.description:<28}"``) shows each task's own name, one bar per task.  When
    the work inside ``with`` raises, the bar is erased: the command's error is then its
    only line on stderr.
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

    class _Progress(Progress):
        """Leaves no line behind when the work fails: its error is then the one line."""

        def __exit__(self, exc_type: Any, exc_val: Any, exc_tb: Any) -> None:
            if exc_type is None:
                super().__exit__(exc_type, exc_val, exc_tb)
                return
            self.live.transient = True  # a terminal: rich erases the bar
            shown = self.console.file
            if not self.console.is_terminal:  # a file: no last frame, not even its newline
                self.console.file = io.StringIO()
            try:
                super().__exit__(exc_type, exc_val, exc_tb)
            finally:
                self.console.file = shown

    return _Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console or Console(stderr=True),
        disable=quiet,
    )

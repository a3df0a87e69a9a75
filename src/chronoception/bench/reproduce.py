"""Benchmark section ``reproduce`` (opt-in: ``bench --section reproduce``, many minutes):
the full ``chronoception reproduce`` runs, OU and robot world.

Each run is the installed command in a fresh process (``--seed 0`` into a temporary
directory), as a user runs it: wall time and the CPU time (user + system) of the process and its
workers. ``quick`` runs ``reproduce --quick`` instead (a smoke test of the section).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from .timing import chronoception_command, timed_process

__all__ = ["KEYS", "format_lines", "run"]

#: the section's keys in ``bench.json``
KEYS: tuple[str, ...] = ("reproduce_runs",)


def _timed_run(argv: list[str]) -> dict[str, float]:
    done, wall, cpu = timed_process(argv, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"{' '.join(argv[-6:])} failed: {tail[0]}")
    return {"wall_s": wall, "cpu_s": cpu}


def run(quick: bool) -> dict[str, Any]:
    """The section's results, by their keys in ``bench.json``."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="chronoception-bench-reproduce-") as tmp:
        for world in ("ou", "robot"):
            argv = [*chronoception_command(), "reproduce", "--world", world, "--seed", "0"]
            argv += ["--out", str(Path(tmp) / world)] + (["--quick"] if quick else [])
            rows.append({"world": world, "quick": quick, **_timed_run(argv)})
    return {"reproduce_runs": {"rows": rows}}


def format_lines(results: dict[str, Any]) -> list[str]:
    """The section's lines of the bench table."""
    return [
        f"reproduce --world {r['world']}{' --quick' if r['quick'] else ''}: "
        f"{r['wall_s']:.0f} s wall, {r['cpu_s']:.0f} s CPU"
        for r in results["reproduce_runs"]["rows"]
    ]

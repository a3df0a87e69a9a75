"""Benchmark section ``cli``: how fast the command line answers.

Wall time of ``chronoception --help`` and ``chronoception estimate --help``, each a fresh
process (the installed console script), median of several runs, beside its peers run the
same way: ``python -c pass`` (the interpreter's own start, the floor) and ``python -c
"import numpy"`` (the floor of anything that uses NumPy, as every command does). The CPU
time (user + system) of the same processes is recorded too: on a shared machine it moves
far less with the load than the wall time does. Target: under 0.5 s wall.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

from .timing import chronoception_command, timed_process

__all__ = ["KEYS", "format_lines", "run"]

#: the section's keys in ``bench.json``
KEYS: tuple[str, ...] = ("cli",)

#: wall time each ``--help`` must stay under (seconds)
TARGET_WALL_S = 0.5


def _median_times(argv: list[str], repeats: int) -> tuple[float, float]:
    """Median wall and CPU seconds of ``repeats`` fresh runs of ``argv``."""
    walls, cpus = [], []
    for _ in range(repeats):
        _, wall, cpu = timed_process(
            argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True
        )
        walls.append(wall)
        cpus.append(cpu)
    return statistics.median(walls), statistics.median(cpus)


def run(quick: bool) -> dict[str, Any]:
    """The section's results, by their keys in ``bench.json``."""
    repeats = 3 if quick else 9
    command = chronoception_command()
    cases = {
        "python_pass": [sys.executable, "-c", "pass"],
        "python_import_numpy": [sys.executable, "-c", "import numpy"],
        "help": [*command, "--help"],
        "estimate_help": [*command, "estimate", "--help"],
    }
    out: dict[str, Any] = {
        "case": "fresh processes, median of repeats",
        "command": " ".join(Path(part).name for part in command[:1])
        + "".join(f" {part!r}" for part in command[1:]),
        "repeats": repeats,
    }
    for name, argv in cases.items():
        _median_times(argv, 1)  # warm-up: the file system cache, compiled bytecode
        wall, cpu = _median_times(argv, repeats)
        out[f"{name}_wall_s"] = wall
        out[f"{name}_cpu_s"] = cpu
    out["target_wall_s"] = TARGET_WALL_S
    return {"cli": out}


def format_lines(results: dict[str, Any]) -> list[str]:
    """The section's lines of the bench table."""
    c = results["cli"]
    return [
        f"cli: --help {c['help_wall_s']:.2f} s, estimate --help {c['estimate_help_wall_s']:.2f} s "
        f"wall (CPU {c['help_cpu_s']:.2f} / {c['estimate_help_cpu_s']:.2f} s); python -c pass "
        f"{c['python_pass_wall_s']:.2f} s, import numpy {c['python_import_numpy_wall_s']:.2f} s "
        f"(target {c['target_wall_s']:g} s)"
    ]

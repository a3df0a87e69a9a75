"""Benchmark section ``worlds``: 60 s of the simulated robot's scans (365 beams at 20 Hz).

The measurement itself is :func:`chronoception.worlds.benchmark_robot`, beside the world it
times (it reads the LIDAR alone through the world's private scan).
"""

from __future__ import annotations

from typing import Any

__all__ = ["KEYS", "format_lines", "run"]

#: the section's keys in ``bench.json``
KEYS: tuple[str, ...] = ("robot_simulation",)

#: wall time the 60 s recording must stay under (seconds)
TARGET_WALL_S = 5.0


def run(quick: bool) -> dict[str, Any]:
    """The section's results, by their keys in ``bench.json`` (``quick``: the same case)."""
    from ..worlds import benchmark_robot

    result: dict[str, Any] = dict(benchmark_robot(duration_s=60.0))
    result["target_wall_s"] = TARGET_WALL_S
    return {"robot_simulation": result}


def format_lines(results: dict[str, Any]) -> list[str]:
    """The section's lines of the bench table."""
    rb = results["robot_simulation"]
    return [
        f"robot: {rb['duration_s']:.0f} s of {rb['n_beams']:.0f}-beam scans at 20 Hz in "
        f"{rb['wall_s']:.2f} s wall ({rb['scans_per_s']:.0f} scans/s; target "
        f"{rb['target_wall_s']:g} s)"
    ]

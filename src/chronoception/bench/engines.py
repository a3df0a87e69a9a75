"""Benchmark section ``engines``: sweep throughput, the local engine vs a Dask LocalCluster.

The same cells (GP timer, synthetic OU world) run on 2 local joblib workers and on a Dask
``LocalCluster`` of 2 worker processes, in the same run; each figure is the wall time of
the whole sweep (pool or cluster start included), as a user would see it. The rows of
both engines are checked to be identical. (``fit`` on the mice is the opt-in section
``fit``.)
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from ..engines.sweep import parse_sweep_config, run_sweep

__all__ = ["KEYS", "benchmark_sweep", "format_lines", "format_sweep", "run"]

#: the section's keys in ``bench.json``
KEYS: tuple[str, ...] = ("sweep",)


def _rows(path: Path) -> list[dict[str, Any]]:
    rows = pq.read_table(path).drop(["wall_time_s"]).to_pylist()
    return [
        {k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
        for r in rows
    ]


def benchmark_sweep(quick: bool = False, workers: int = 2) -> dict[str, Any]:
    """Cells per minute on ``workers`` local vs Dask workers.

    Returns ``cells``, ``local_s``, ``dask_s``, ``local_cells_per_min``,
    ``dask_cells_per_min``, ``dask_over_local`` (time ratio; target <= 1.3),
    ``identical_rows``.
    """
    n_seeds = 4 if quick else 8
    config = {
        "seeds": list(range(n_seeds)),
        "fixed": {
            "episodes": 300 if quick else 600,
            "agents": 2,
            "timer": "gp",
            "world_n_sensors": 8,
            "first_episode": 150,
        },
        "grid": {"representation": ["microstimuli", "csc"]},
    }
    plan = parse_sweep_config(config, where="bench sweep")
    timings: dict[str, float] = {}
    rows: dict[str, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory(prefix="chronoception-bench-") as tmp:
        for engine in ("local", "dask"):
            start = time.perf_counter()
            path = run_sweep(plan, Path(tmp) / engine, engine=engine, workers=workers)
            timings[engine] = time.perf_counter() - start
            rows[engine] = _rows(path)
    cells = len(plan.cells)
    out: dict[str, Any] = {
        "cells": cells,
        "workers": workers,
        "local_s": timings["local"],
        "dask_s": timings["dask"],
        "local_cells_per_min": 60.0 * cells / timings["local"],
        "dask_cells_per_min": 60.0 * cells / timings["dask"],
        "dask_over_local": timings["dask"] / timings["local"],
        "identical_rows": rows["local"] == rows["dask"],
    }
    return out


def format_sweep(result: dict[str, Any]) -> str:
    """One line for the bench table."""
    line = (
        f"sweep throughput ({result['cells']} cells, {result['workers']} workers): local "
        f"{result['local_cells_per_min']:.1f} cells/min, Dask LocalCluster "
        f"{result['dask_cells_per_min']:.1f} cells/min (Dask/local time "
        f"{result['dask_over_local']:.2f}x; identical rows: {result['identical_rows']})"
    )
    return line


def run(quick: bool) -> dict[str, Any]:
    """The section's results, by their keys in ``bench.json``."""
    return {"sweep": benchmark_sweep(quick=quick)}


def format_lines(results: dict[str, Any]) -> list[str]:
    """The section's lines of the bench table."""
    return format_sweep(results["sweep"]).splitlines()

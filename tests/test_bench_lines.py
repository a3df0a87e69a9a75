"""The bench lines of GP-timer training, the mice fit and the full reproduce runs: the
sections a plain ``bench`` runs, and the lines their results print."""

from __future__ import annotations

from typing import Any

import pytest

from chronoception import bench
from chronoception.bench import fit as bench_fit
from chronoception.bench import learning
from chronoception.bench import reproduce as bench_reproduce


def test_slow_sections_run_only_when_named() -> None:
    assert set(bench.OPT_IN) == {"fit", "reproduce"}
    assert not set(bench.OPT_IN) & set(bench.SECTIONS)
    assert bench.ALL_SECTIONS == bench.SECTIONS + bench.OPT_IN
    with pytest.raises(ValueError, match="unknown bench section 'fitt'"):
        bench.run_benchmarks(sections=("fitt",))


def _run(world: str, timer: str, k: int, rate: float, rss_gb: float) -> dict[str, Any]:
    out: dict[str, Any] = {
        "world": world,
        "timer": timer,
        "agents": k,
        "episodes": 10,
        "s": 1000.0 / rate,
        "agent_steps": 1000,
        "agent_steps_per_s": rate,
        "peak_rss_bytes": rss_gb * 1024**3,
    }
    if timer == "gp":
        out["shared_calibration_s"] = 0.5
        if world == "ou":
            out["own_calibration_s_per_agent"] = 0.12
    return out


def test_gp_training_lines_give_throughput_ratio_and_rss() -> None:
    rows = [
        {
            "world": world,
            "agents": k,
            "episodes": 10,
            "gp": _run(world, "gp", k, 2.5e5, 1.25),
            "ideal": _run(world, "ideal", k, 1e6, 0.3),
            "gp_over_ideal": 0.25,
        }
        for world in ("ou", "robot")
        for k in (100, 1000)
    ]
    results = {
        "training": {
            "batched_agent_steps_per_s": 1e6,
            "reference_agent_steps_per_s": 1e4,
            "speedup": 100.0,
        },
        "gp_training": {"rows": rows, "target_rss_bytes": learning.TARGET_RSS_BYTES},
    }
    lines = learning.format_lines(results)
    assert len(lines) == 5
    ou_1000 = lines[2]
    assert "GP timer (ou world), K = 1000" in ou_1000
    assert "2.5e+05 agent-steps/s" in ou_1000 and "25.0% of it" in ou_1000
    assert "peak RSS 1.25 GB (target < 2 GB)" in ou_1000
    assert "own calibrations would add 0.12 s/agent" in ou_1000
    assert "own calibrations" not in lines[4]  # the robot shares one calibration


def test_fit_and_reproduce_lines() -> None:
    fit = {
        "fit_mice": {
            "workers": 2,
            "cells": 72,
            "agents_per_cell": 8,
            "run_time_s": 250.0,
            "rmse": 0.0244,
            "parameters": {},
            "identifiable": {"effective_evidence": {"estimate": 472.0, "interval95": [57, 885]}},
            "target_wall_s": bench_fit.TARGET_WALL_S,
            "target_rmse": bench_fit.TARGET_RMSE,
        }
    }
    (line,) = bench_fit.format_lines(fit)
    assert "250 s wall (target 60 s)" in line and "RMSE 0.024 (target < 0.03)" in line
    runs = {
        "reproduce_runs": {
            "rows": [
                {"world": "ou", "quick": False, "wall_s": 300.0, "cpu_s": 590.0},
                {"world": "robot", "quick": False, "wall_s": 420.0, "cpu_s": 800.0},
            ]
        }
    }
    assert bench_reproduce.format_lines(runs) == [
        "reproduce --world ou: 300 s wall, 590 s CPU",
        "reproduce --world robot: 420 s wall, 800 s CPU",
    ]

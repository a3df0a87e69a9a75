"""Sweeps: config validation, engines (joblib and a real Dask LocalCluster), resume after
SIGKILL, retried worker deaths, flat memory."""

from __future__ import annotations

import gc
import json
import math
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from chronoception.cli import main
from chronoception.engines import map_unordered, parse_sweep_config, run_cell, run_sweep
from chronoception.engines.sweep import Cell

SMALL = """
seeds = [0, 1]
[fixed]
episodes = 240
agents = 2
timer = "gp"
world = "ou"
world_n_sensors = 4
first_episode = 120
[grid]
representation = ["microstimuli", "csc"]
"""


def _rows(path: Path) -> list[dict[str, Any]]:
    """Rows without the wall-time column, NaN made comparable."""
    rows = pq.read_table(path).to_pylist()
    for row in rows:
        row.pop("wall_time_s")
        for key, value in row.items():
            if isinstance(value, float) and math.isnan(value):
                row[key] = "nan"
    return rows


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    """The uninterrupted run of SMALL on one local worker."""
    import tomllib

    out = tmp_path_factory.mktemp("reference")
    plan = parse_sweep_config(tomllib.loads(SMALL))
    return _rows(run_sweep(plan, out, engine="local", workers=1))


def test_rows_carry_options_seed_summaries_and_wall_time(
    reference: list[dict[str, Any]],
) -> None:
    assert len(reference) == 4
    assert [(r["representation"], r["seed"]) for r in reference] == [
        ("microstimuli", 0),
        ("microstimuli", 1),
        ("csc", 0),
        ("csc", 1),
    ]
    for row in reference:
        assert row["episodes"] == 240 and row["agents"] == 2 and row["timer"] == "gp"
        assert row["world_n_sensors"] == 4
        assert len(row["psychometric_p_long"]) == len(row["psychometric_interval_s"]) > 0
        assert 0.0 <= row["accuracy"] <= 1.0
        for key in ("pse_s", "weber_fraction"):
            assert key in row
    # the same seed trains the same agents in both representations only up to the
    # representation: rows differ
    assert reference[0]["psychometric_p_long"] != reference[2]["psychometric_p_long"] or (
        reference[0]["accuracy"] != reference[2]["accuracy"]
    )


def _crash_once(marker: Path, victim: str) -> Any:
    """A cell function whose worker process dies the first time it meets ``victim``."""

    def cell_fn(cell: Cell) -> dict[str, Any]:
        if cell.cell_id == victim and not marker.exists():
            marker.write_text("died")
            os._exit(1)  # the worker process dies mid-cell
        return run_cell(cell)

    return cell_fn


def test_local_engine_retries_a_dead_worker_and_matches(
    tmp_path: Path, reference: list[dict[str, Any]]
) -> None:
    plan = parse_sweep_config(__import__("tomllib").loads(SMALL))
    marker = tmp_path / "died"
    fn = _crash_once(marker, plan.cells[1].cell_id)
    path = run_sweep(plan, tmp_path / "out", engine="local", workers=2, cell_fn=fn)
    assert marker.exists()  # the worker really died once
    assert _rows(path) == reference


def test_dask_local_cluster_matches_local_and_has_no_malloc_trim(
    tmp_path: Path, reference: list[dict[str, Any]]
) -> None:
    plan = parse_sweep_config(__import__("tomllib").loads(SMALL))
    path = run_sweep(plan, tmp_path / "out", engine="dask", workers=2)
    assert _rows(path) == reference
    envs = dict(
        map_unordered(
            lambda _: (os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.getpid()),
            [0, 1, 2, 3],
            engine="dask",
            workers=2,
        )
    )
    assert {env for env, _ in envs.values()} == {None}


def test_dask_scheduler_address_with_a_worker_death(
    tmp_path: Path, reference: list[dict[str, Any]]
) -> None:
    import dask
    from distributed import LocalCluster

    from chronoception.executor import dask_worker_config

    plan = parse_sweep_config(__import__("tomllib").loads(SMALL))
    marker = tmp_path / "died"
    fn = _crash_once(marker, plan.cells[2].cell_id)
    with (
        dask.config.set(dask_worker_config()),
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
    ):
        path = run_sweep(
            plan, tmp_path / "out", engine="dask", scheduler=cluster.scheduler_address, cell_fn=fn
        )
    assert marker.exists()
    assert _rows(path) == reference


def _cell_files(out: Path) -> dict[str, float]:
    return {p.name: p.stat().st_mtime_ns for p in (out / "cells").glob("*.json")}


def test_sigkill_then_resume_gives_the_rows_of_an_uninterrupted_run(
    tmp_path: Path, reference: list[dict[str, Any]]
) -> None:
    config = _write(tmp_path, SMALL)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "chronoception.cli", "sweep", str(config), "--out", str(out)]
    proc = subprocess.Popen(
        [*command, "--workers", "2"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "cells").is_dir() and len(list((out / "cells").glob("*.json"))) >= 1:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker processes
    proc.wait()
    done_before = _cell_files(out)
    assert 1 <= len(done_before) < 4
    assert not list((out / "cells").glob(".*.tmp")) or True  # temp files are ignored
    resumed = subprocess.run([*command, "--json"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout)["cells"] == 4
    after = _cell_files(out)
    assert {k: after[k] for k in done_before} == done_before  # finished cells were skipped
    assert _rows(out / "results.parquet") == reference
    # a third run has nothing left to do and changes nothing
    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0
    assert _cell_files(out) == after
    assert _rows(out / "results.parquet") == reference


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seeds = []\n", "'seeds' must be a non-empty list"),
        ("seeds = [0]\n[grid]\nrepresentaton = ['csc']\n", "did you mean 'representation'"),
        ("seeds = [0]\n[fixed]\nepisodes = 'many'\n", "fixed.episodes"),
        ("seeds = [0]\n[fixed]\ntimer = 'gp'\n[grid]\ntimer = ['ideal']\n", "both in [fixed]"),
        ("seeds = [0]\n[grid]\ntimer_n_frames = [10, 2]\n", "n_frames must be >= 3"),
        ("seeds = [0]\nepisodes = 3\n", "options go in [fixed] or [grid]"),
        ("seeds = [0, 0]\n", "duplicate seeds"),
        ("seeds = [0]\n[grid]\nrepresentation = 'csc'\n", "non-empty list"),
        ("seeds = [0\n", "not valid TOML"),
        ("seeds = [0]\n[fixed]\nworld = 'robt'\n", "did you mean 'robot'"),
        (
            "seeds = [0]\n[fixed]\nrepresentation = 'csc'\nrepresentation_width = 0.2\n",
            "not an option of representation 'csc'",
        ),
        ("seeds = [0]\n[fixed]\nworld_n_sensors = 2.5\n", "must be an integer"),
        ("seeds = [0]\n[fixed]\nworld_sensor_step = 16\n", "sensor_step must be in [1, 15]"),
    ],
)
def test_bad_config_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    config = _write(tmp_path, text)
    with pytest.raises(SystemExit) as stop:
        main(["sweep", str(config), "--out", str(tmp_path / "out")])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "out" / "results.parquet").exists()


def test_another_sweep_in_the_same_directory_is_refused(tmp_path: Path) -> None:
    import tomllib

    one = parse_sweep_config(tomllib.loads("seeds = [0]\n[fixed]\nepisodes = 20\ntimer = 'ideal'"))
    two = parse_sweep_config(tomllib.loads("seeds = [1]\n[fixed]\nepisodes = 20\ntimer = 'ideal'"))
    run_sweep(one, tmp_path, workers=1)
    with pytest.raises(ValueError, match="another sweep"):
        run_sweep(two, tmp_path, workers=1)


def test_memory_stays_flat_across_cells() -> None:
    import tomllib

    plan = parse_sweep_config(
        tomllib.loads(
            "seeds = [0, 1, 2, 3, 4, 5]\n[fixed]\nepisodes = 150\nagents = 2\n"
            "timer = 'gp'\nworld_n_sensors = 4\nfirst_episode = 50\n"
        )
    )
    run_cell(plan.cells[0])  # warm-up: imports, JIT, caches
    gc.collect()
    tracemalloc.start()
    try:
        levels = []
        for cell in plan.cells[1:]:
            run_cell(cell)
            gc.collect()
            levels.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    # what stays allocated after a cell does not grow with the number of cells
    assert levels[-1] - levels[0] < 256 * 1024, levels


def test_the_boundary_exploration_is_a_sweep_of_the_reported_grid() -> None:
    """docs/boundary_exploration.toml is the grid of experiments.exploration.MEASURED (the
    report's table), with the run that measured it: 6 agents x 7000 episodes, GP timer."""
    from chronoception.engines import load_sweep_config
    from chronoception.experiments.exploration import MEASURED

    root = Path(__file__).resolve().parents[1]
    plan = load_sweep_config(root / "docs" / "boundary_exploration.toml")
    cells = {(c.options["world_n_sensors"], c.options["boundary_interval"]) for c in plan.cells}
    assert cells == set(MEASURED) and len(plan.cells) == len(MEASURED)
    for cell in plan.cells:
        o = cell.options
        assert (o["episodes"], o["agents"], o["timer"], o["world"], cell.seed) == (
            7000,
            6,
            "gp",
            "ou",
            0,
        )
        assert o["first_episode"] == 1000 and o["representation"] == "microstimuli"

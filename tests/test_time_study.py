"""The one elapsed-time estimation study: its row, its windowings, its calibration helper."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from chronoception.experiments.time_study import (
    ROW_FIELDS,
    Window,
    WindowEstimates,
    calibrate_on_runs,
    disjoint_windows,
    fresh_windows,
    run_time_study,
    spread_windows,
    time_estimation_row,
)
from chronoception.worlds import OUWorldConfig


def _estimates(maps: list[float], runs: list[int], half_width: float = 1.0) -> WindowEstimates:
    m = np.array(maps, dtype=np.float64)
    ones = np.ones_like(m)
    return WindowEstimates(
        map_s=m,
        low95_s=m - half_width,
        high95_s=m + half_width,
        crb_sd_s=0.5 * ones,
        posterior_sd_s=0.6 * ones,
        inflation=1.5 * ones,
        counting_clock_s=10.0 * ones,
        run=np.array(runs, dtype=np.intp),
    )


def test_row_statistics_by_hand() -> None:
    row = time_estimation_row(10.0, _estimates([9.0, 10.5, 12.0, math.nan], [0, 0, 1, 1]))
    assert tuple(row) == ROW_FIELDS
    assert row["n_trials"] == 3 and row["n_failed"] == 1 and row["n_runs"] == 2
    assert row["mean_s"] == pytest.approx(10.5) and row["median_s"] == 10.5
    assert row["sd_s"] == pytest.approx(1.5)
    assert row["cv"] == pytest.approx(1.5 / 10.5)
    assert row["rel_error"] == row["rel_bias"] == pytest.approx(0.05)
    assert row["rel_error_se"] == pytest.approx(1.5 / math.sqrt(3) / 10.0)
    assert row["median_rel_error"] == pytest.approx(0.05)
    # intervals [8, 10], [9.5, 11.5], [11, 13]: two of three hold 10 s
    assert row["coverage95"] == pytest.approx(2 / 3)
    assert row["rel_width95"] == pytest.approx(0.2)
    assert (row["crb_sd_s"], row["mean_posterior_sd_s"], row["mean_inflation"]) == (0.5, 0.6, 1.5)
    assert row["counting_clock_mean_s"] == 10.0
    assert (row["paper_mean_s"], row["paper_sd_s"]) == (12.4, 4.1)
    # no bootstrap asked for: its fields are NaN, never a made-up zero
    assert all(math.isnan(row[k]) for k in ROW_FIELDS if k.endswith("_boot_se"))


def test_bootstrap_resamples_runs() -> None:
    rng = np.random.default_rng(0)
    # one run: nothing to resample
    one = time_estimation_row(5.0, _estimates([4.0, 5.0, 6.0], [0, 0, 0]), 200, rng)
    assert math.isnan(one["rel_error_boot_se"])
    # runs whose windows agree with each other but not across runs: the bootstrap over
    # runs sees the run-to-run spread (the standard error of a mean of 4 run means)
    maps = [4.0, 4.0, 5.0, 5.0, 6.0, 6.0, 7.0, 7.0]
    row = time_estimation_row(5.0, _estimates(maps, [0, 0, 1, 1, 2, 2, 3, 3]), 4000, rng)
    run_means = np.array([4.0, 5.0, 6.0, 7.0]) / 5.0
    expected = run_means.std(ddof=0) / math.sqrt(4)  # bootstrap se of a mean of 4
    assert row["rel_error_boot_se"] == pytest.approx(expected, rel=0.08)
    assert row["coverage95_boot_se"] > 0
    again = time_estimation_row(
        5.0, _estimates(maps, [0, 0, 1, 1, 2, 2, 3, 3]), 4000, np.random.default_rng(0)
    )
    first = time_estimation_row(
        5.0, _estimates([4.0, 5.0, 6.0], [0, 0, 0]), 200, np.random.default_rng(0)
    )
    assert first == pytest.approx(one, nan_ok=True)  # the same stream, the same numbers
    assert again["n_runs"] == 4


def test_row_of_failed_estimates_is_counts_and_nan() -> None:
    row = time_estimation_row(2.0, _estimates([math.nan, math.nan], [0, 1]))
    assert tuple(row) == ROW_FIELDS
    assert (row["n_trials"], row["n_failed"], row["n_runs"]) == (0, 2, 0)
    assert all(math.isnan(row[k]) for k in ROW_FIELDS if not k.startswith(("n_", "true_s")))


def test_disjoint_windows_round_robin() -> None:
    runs = [np.arange(50.0)[:, None] + 1000 * r for r in range(2)]
    windows = disjoint_windows(runs, 1.0, 5, 10.0, 4)  # 11 frames each, 4 per run fit
    assert [w.run for w in windows] == [0, 1, 0, 1, 0]
    assert [w.n_recorded for w in windows] == [11] * 5
    assert windows[1].frames[:, 0].tolist() == [1000.0, 1003.0, 1007.0, 1010.0]
    assert windows[2].frames[0, 0] == 11.0  # the second window starts after the first


def test_disjoint_windows_carry_the_commands_of_their_frames() -> None:
    runs = [np.arange(50.0)[:, None] + 1000 * r for r in range(2)]
    commands = [np.column_stack([np.arange(50.0), -np.arange(50.0)]) + r for r in range(2)]
    plain = disjoint_windows(runs, 1.0, 5, 10.0, 4)
    windows = disjoint_windows(runs, 1.0, 5, 10.0, 4, commands)
    for a, b in zip(plain, windows, strict=True):
        assert np.array_equal(a.frames, b.frames) and a.commands is None
        assert b.commands is not None and b.commands.shape == (4, 2)
        # the command at a frame is the one recorded with it
        assert np.array_equal(b.commands[:, 0], b.frames[:, 0] - 1000 * b.run + b.run)


def test_spread_windows_cover_each_run() -> None:
    t = np.arange(0.0, 20.01, 0.1)
    runs = [(t, np.stack([t, -t], axis=1)) for _ in range(3)]
    windows = spread_windows(runs, 5.0, 7, 6)
    assert [w.run for w in windows] == [0, 0, 0, 1, 1, 2, 2]
    assert windows[0].frames[0, 0] == 0.0 and windows[2].frames[-1, 0] == pytest.approx(20.0)
    assert all(w.frames.shape == (6, 2) and w.n_recorded == 51 for w in windows)
    with pytest.raises(ValueError, match="too short for 30 s"):
        spread_windows(runs, 30.0, 3, 6)


def test_fresh_windows_and_the_study_end_to_end() -> None:
    """OU world, 4 sensors: the study's mean is near the truth and the counting clock is
    the frame count."""
    world = OUWorldConfig(n_sensors=4).build()
    rng = np.random.default_rng(3)
    cal = calibrate_on_runs(world, [rng], 120.0, shared=True, n_terms=1)
    windows = fresh_windows(world, itertools.repeat(rng), 5.0, 3, 30)
    assert [w.run for w in windows] == [0, 1, 2] and windows[0].frames.shape == (30, 4)

    def cut(tau: float) -> list[Window]:
        return fresh_windows(world, itertools.repeat(rng), tau, 30, 40)

    (row,) = run_time_study(cal, cut, [5.0], world.rate_hz, np.random.default_rng(0), 300)
    assert row["n_trials"] == 30 and row["n_runs"] == 30
    # CV of one estimate about sqrt(2 / ((N - 1) M)) = 0.11: the mean of 30 within 4 se
    assert abs(row["rel_error"]) < 4 * row["rel_error_se"] + 0.02
    assert row["counting_clock_mean_s"] == pytest.approx(5.0, abs=1 / world.rate_hz)
    assert row["rel_error_boot_se"] == pytest.approx(row["rel_error_se"], rel=0.35)

"""Frame spacing: the evenness check, frames nearest an even time grid, autocorrelation lags."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from chronoception.perception import (
    FrameSpacing,
    OUKernel,
    calibrate,
    frame_spacing,
    nearest_frames_in_time,
)
from chronoception.perception.diagnostics import autocorrelation_check
from chronoception.perception.spacing import UNEVEN_CV, UnevenSpacingWarning
from chronoception.worlds import sample_ou_frames


def test_fixed_rate_logs_are_even() -> None:
    t = np.arange(2000) / 30.0
    s = frame_spacing(t)
    assert s.even and s.cv < 1e-6 and s.n_gaps == 1999 and s.n_breaks == 0
    assert s.median_s == pytest.approx(1 / 30)
    # jitter of a few per cent of the period is even
    rng = np.random.default_rng(0)
    jittered = t + rng.uniform(-0.01, 0.01, t.size) / 30.0
    assert frame_spacing(jittered).even


def test_breaks_between_recordings_are_ignored() -> None:
    t = np.concatenate([np.arange(500) / 20.0, 1000.0 + np.arange(500) / 20.0])
    s = frame_spacing(t)
    assert s.even and s.n_breaks == 1 and s.max_s == pytest.approx(0.05)


def test_keyframes_are_uneven_and_the_message_is_one_actionable_line() -> None:
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.4, 3.0, 500))
    s = frame_spacing(t)
    # uniform gaps on [0.4, 3]: CV = (2.6 / sqrt(12)) / 1.7 = 0.44
    assert not s.even and s.cv == pytest.approx(0.44, abs=0.04)
    text = s.message("the frames of run.mcap")
    assert "\n" not in text and text.startswith("the frames of run.mcap are not evenly spaced")
    assert "assumes frames evenly spaced over the interval" in text
    assert "fixed frame rate" in text and "nearest_frames_in_time" in text
    assert FrameSpacing.from_dict(s.to_dict()) == s


def test_dropped_frames_reach_the_threshold_gradually() -> None:
    """A fraction p of a fixed-rate log's frames dropped: gaps of 1/(1-p) periods on average,
    CV = sqrt(p) (geometric run lengths); one frame in 25 dropped reaches the threshold."""
    rng = np.random.default_rng(2)
    t = np.arange(40000) / 20.0
    for p in (0.01, 0.04, 0.1):
        s = frame_spacing(t[rng.random(t.size) > p])
        assert s.cv == pytest.approx(np.sqrt(p), rel=0.1), (p, s.cv)
        if p != 0.04:  # 0.04: at the threshold itself
            assert s.even == (np.sqrt(p) < UNEVEN_CV), (p, s.cv)


@pytest.mark.parametrize("bad", [[0.0], [[0.0, 1.0]], [0.0, 0.0], [1.0, 0.5], [0.0, np.nan]])
def test_frame_spacing_rejects_bad_timestamps(bad: list[float]) -> None:
    with pytest.raises(ValueError, match="timestamps"):
        frame_spacing(bad)


def test_nearest_frames_in_time_picks_real_frames_near_an_even_grid() -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.4, 3.0, 300))
    idx = nearest_frames_in_time(t, 20)
    assert idx[0] == 0 and idx[-1] == t.size - 1 and np.all(np.diff(idx) > 0)
    grid = np.linspace(t[0], t[-1], 20)
    # every chosen frame is the one nearest its grid point
    nearest = np.abs(t[:, None] - grid[None, :]).argmin(axis=0)
    assert np.array_equal(idx, np.unique(nearest))
    # a coarse grid over keyframes is far more even than the keyframes themselves
    assert frame_spacing(t[idx]).cv < 0.5 * frame_spacing(t).cv
    # a grid finer than the gaps cannot be filled: each frame is used once
    assert nearest_frames_in_time(np.array([0.0, 1.0, 5.0]), 10).tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="n_frames"):
        nearest_frames_in_time(t, 1)


def test_autocorrelation_lags_are_distinct_when_frames_are_far_apart() -> None:
    """Frames 2.5 s apart: the 0.2-2 s lags round to one frame (2.5 s), checked once."""
    kernel = OUKernel(rate=0.1, noise=0.1)
    t = np.arange(300) * 2.5
    y = sample_ou_frames(kernel, t, 4, seed=0)
    check = autocorrelation_check(y, t, kernel, 0.0, np.arange(4))
    assert check["lags_s"] == [2.5]
    dense = autocorrelation_check(y, np.arange(300) * 0.1, kernel, 0.0, np.arange(4))
    assert dense["lags_s"] == pytest.approx([0.2, 0.5, 1.0, 1.5, 2.0])


def test_autocorrelation_skips_lags_no_pair_spans() -> None:
    """A 20 Hz log that drops one frame in 25: no two frames are exactly 30 or 40 spacings
    apart (every such span crosses a gap), so the 1.5 and 2 s lags are not checked; the
    others are, and the calibrated model passes there (those lags were NaN and failed
    the check whatever the fit)."""
    kernel = OUKernel(rate=0.65, noise=0.2)
    t = np.arange(6000) / 20.0
    keep = np.ones(t.size, dtype=bool)
    keep[::25] = False
    y = sample_ou_frames(kernel, t[keep], 15, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no "Mean of empty slice"
        warnings.simplefilter("ignore", UnevenSpacingWarning)  # said once, as it should
        check = calibrate(y, t[keep], n_terms=1, measure_dependence=False).acf_check
    assert check["lags_s"] == pytest.approx([0.2, 0.5, 1.0])
    assert np.isfinite(check["max_abs_diff"]) and np.isfinite(check["standard_error"])
    assert check["ok"] == (check["max_abs_diff"] < check["tolerance"])
    # the three lags agree within three of their standard errors
    assert check["max_abs_diff"] < 3 * check["standard_error"], check

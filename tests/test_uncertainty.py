"""Uncertainty that never contradicts itself: the MAP inside its interval, edges flagged,
no warnings from normal use, and a warning when the frames are not evenly spaced."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from chronoception.perception import (
    Calibration,
    ElapsedTimeTracker,
    GaussianPrior,
    OUKernel,
    UnevenSpacingWarning,
    calibrate,
    estimate_elapsed_time,
    nearest_frames,
)
from chronoception.perception.estimation import _summarise
from chronoception.worlds import sample_ou_frames

KERNEL = OUKernel(rate=0.65, noise=0.2)
M, N = 15, 60


def keyframe_log(
    duration_s: float, m: int, seed: int, threshold: float = 3.0, loading: float = 2.0
) -> tuple[np.ndarray, np.ndarray]:
    """A keyframe recorder: sensors (a common OU factor plus their own OU parts, as the beams
    of a LIDAR) sampled at 20 Hz, a frame kept when it changed enough since the last kept
    one (mean squared change above ``threshold``) or 3 s passed, never within 0.4 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * 20)) / 20.0
    common = sample_ou_frames(OUKernel(rate=0.3, noise=0.0), t, 1, seed=rng)
    own = sample_ou_frames(OUKernel(rate=0.3, noise=0.05, scale=0.6), t, m, seed=rng)
    y = loading * common + own
    keep = [0]
    for i in range(1, t.size):
        gap = t[i] - t[keep[-1]]
        if gap >= 3.0 or (gap >= 0.4 and np.mean((y[i] - y[keep[-1]]) ** 2) > threshold):
            keep.append(i)
    return t[keep], y[keep]


@pytest.fixture(scope="module")
def keyframes() -> tuple[Calibration, np.ndarray, np.ndarray]:
    t, y = keyframe_log(1000.0, 30, 0)
    with pytest.warns(UnevenSpacingWarning):
        cal = calibrate(y, t, n_terms=1)
    tt, yy = keyframe_log(400.0, 30, 1)
    return cal, tt, yy


# ----------------------------------------------------------------------------- the interval
def test_bimodal_posterior_interval_holds_the_mode() -> None:
    """A narrow peak (the mode, 1 % of the mass) beside a broad plateau: the central
    interval lies on the plateau and would exclude the mode; the reported one reaches it."""
    grid = np.geomspace(1e-3, 386.0, 400)
    peak = np.exp(-0.5 * ((np.log(grid) - np.log(0.34)) / 0.02) ** 2)
    plateau = 1.0 / (1.0 + np.exp(-(grid - 7.0)))
    dens = peak + 0.01 * plateau
    mode, _, _, (lo, hi), post = _summarise(grid, np.log(dens))
    assert mode == pytest.approx(0.34, rel=0.01)
    assert lo <= mode <= hi
    assert lo == mode  # extended down to the mode ...
    cdf = np.concatenate([[0], np.cumsum(0.5 * (post[1:] + post[:-1]) * np.diff(grid))])
    assert np.interp(hi, grid, cdf) == pytest.approx(0.975, abs=1e-3)  # ... its top unchanged
    assert np.interp(hi, grid, cdf) - np.interp(lo, grid, cdf) > 0.95


def test_unimodal_interval_is_the_central_interval() -> None:
    """Where the central interval holds the MAP it is reported unchanged: 2.5 % and 97.5 %."""
    grid = np.geomspace(1.0, 100.0, 300)
    logpost = -0.5 * ((np.log(grid) - np.log(10.0)) / 0.2) ** 2
    _, _, _, (lo, hi), post = _summarise(grid, logpost)
    cdf = np.concatenate([[0], np.cumsum(0.5 * (post[1:] + post[:-1]) * np.diff(grid))])
    assert np.interp([lo, hi], grid, cdf) == pytest.approx([0.025, 0.975], abs=1e-9)


def test_keyframe_windows_never_exclude_their_map(
    keyframes: tuple[Calibration, np.ndarray, np.ndarray],
) -> None:
    """On keyframe logs (plateau and bimodal posteriors, dependent sensors: kappa > 1) the MAP
    is always inside its interval, and a MAP at the edge of the grid is always flagged.
    Before the fix, in these 270 windows: the interval excluded the MAP in 63, and a MAP at
    the grid's edge went unflagged in 8 (log-uniform prior: the flag came from the
    likelihood's coarse argmax)."""
    cal, tt, yy = keyframes
    assert cal.score_windows is not None
    n, excluded, unflagged = 0, [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnevenSpacingWarning)  # tested on its own below
        for prior in ("uniform", "log-uniform"):
            for a in np.arange(0.0, tt[-1] - 10.0, 4.0):
                for w in (3.5, 10.0):
                    idx = np.flatnonzero((tt >= a) & (tt <= a + w))
                    if idx.size < 3:
                        continue
                    est = estimate_elapsed_time(yy[idx], cal, prior=prior)
                    lo, hi = est.interval95
                    if not lo <= est.map <= hi:
                        excluded.append((prior, a, w, est.map, lo, hi))
                    edge = est.grid[0] * (1 + 1e-9), est.grid[-1] * (1 - 1e-9)
                    if not edge[0] < est.map < edge[1] and not est.at_boundary:
                        unflagged.append((prior, a, w, est.map))
                    n += 1
    assert n > 200
    assert not excluded, (len(excluded), n, excluded[:3])
    assert not unflagged, (len(unflagged), n, unflagged[:3])


# ----------------------------------------------------------------------------- coverage
@pytest.mark.slow
def test_coverage_on_well_specified_data_per_prior_and_streaming() -> None:
    """95 % intervals cover tau within 3 binomial standard errors, for the log-uniform prior
    and the streaming tracker (the uniform prior: test_estimation), and never exclude the MAP."""
    cal = Calibration.from_kernel(KERNEL, 0.0, M)
    trials = 200
    for name in ("log-uniform", "tracker"):
        hits = 0
        for seed in range(trials):
            tau = (3.0, 10.0)[seed % 2]
            y = sample_ou_frames(KERNEL, np.linspace(0.0, tau, N), M, seed=7000 + seed)
            if name == "tracker":
                tracker = ElapsedTimeTracker(cal)
                for frame in y:
                    est = tracker.update(frame)
                assert est is not None
            else:
                est = estimate_elapsed_time(y, cal, prior=name)
            lo, hi = est.interval95
            assert lo <= est.map <= hi
            hits += lo <= tau <= hi
        se = np.sqrt(0.95 * 0.05 / trials)
        assert abs(hits / trials - 0.95) < 3 * se, (name, hits / trials)


# ----------------------------------------------------------------------------- at_boundary
def test_map_at_the_lower_edge_is_flagged_for_every_prior() -> None:
    """Frames that do not change at all: the likelihood rises to the shortest duration; the
    MAP sits at the grid's lower edge and at_boundary says so (also for log-uniform, whose
    flag used to come from the likelihood's coarse argmax)."""
    cal = Calibration.from_kernel(KERNEL, 0.0, M)
    y = np.zeros((N, M))
    for prior in ("uniform", "log-uniform"):
        est = estimate_elapsed_time(y, cal, prior=prior)
        assert est.map <= est.grid[0] * 1.5 and est.at_boundary, prior
        assert est.interval95[0] <= est.map <= est.interval95[1]
    tracker = ElapsedTimeTracker(cal, prior="log-uniform")
    for frame in y:
        update = tracker.update(frame)
    assert update is not None and update.at_boundary and tracker.estimate().at_boundary


def test_plateau_to_the_upper_edge_is_flagged() -> None:
    """Frames that look independent: the likelihood levels off at long durations and the
    posterior runs into the top of the search range (the mode may stay inside)."""
    cal = Calibration.from_kernel(KERNEL, 0.0, M)
    y = np.random.default_rng(3).standard_normal((4, M)) * 1.02
    est = estimate_elapsed_time(y, cal)
    assert est.at_boundary
    assert est.interval95[0] <= est.map <= est.interval95[1]


def test_narrow_search_range_is_flagged_and_wide_one_is_not() -> None:
    cal = Calibration.from_kernel(KERNEL, 0.0, M)
    y = sample_ou_frames(KERNEL, np.linspace(0.0, 8.0, N), M, seed=11)
    assert not estimate_elapsed_time(y, cal).at_boundary
    est = estimate_elapsed_time(y, cal, tau_range=(7.0, 9.0))
    assert est.at_boundary and 7.0 <= est.interval95[0] <= est.map <= est.interval95[1] <= 9.0


# ----------------------------------------------------------------------------- no warnings
@pytest.fixture(scope="module")
def sparse_sensor_cal() -> Calibration:
    """A dependent-sensor calibration (score windows measured) with two sensors observed only
    every 2.25 s: no 2 s window sees them twice, so their information there is zero (the
    cause of the divide-by-zero in the redundancy-aware choice of K sensors)."""
    rng = np.random.default_rng(0)
    t = np.arange(150 * 20 + 1) / 20.0
    common = sample_ou_frames(OUKernel(rate=0.65, noise=0.0), t, 1, seed=rng)
    y = common + sample_ou_frames(OUKernel(rate=0.65, noise=0.2, scale=0.6), t, 12, seed=rng)
    sparse = np.ones(t.size, dtype=bool)
    sparse[::45] = False
    y[sparse, :2] = np.nan
    cal = calibrate(y, t, n_terms=1)
    assert cal.score_windows is not None and 0 in cal.included
    assert np.all(np.abs(cal.score_windows.info_mean[0][:2]) < 1e-9)  # zero but for rounding
    return cal


@pytest.mark.parametrize(
    "prior",
    ["uniform", "log-uniform", "gaussian:3,1", GaussianPrior(3.0, 1.0), "tabulated", "callable"],
)
def test_normal_use_raises_no_warning(sparse_sensor_cal: Calibration, prior: object) -> None:
    """estimate with each prior, with sensors=K (redundancy-aware and Fisher), and streaming,
    with every warning turned into an error."""
    cal = sparse_sensor_cal
    if prior == "tabulated":
        prior = (np.array([0.1, 3.0, 50.0]), np.array([0.0, 1.0, 0.0]))
    elif prior == "callable":
        prior = lambda tau: np.exp(-tau / 5.0)  # noqa: E731
    rng = np.random.default_rng(1)
    t = np.arange(47) / 20.0  # 2.3 s: the sparse sensors are seen twice
    y = sample_ou_frames(OUKernel(rate=0.65, noise=0.2, scale=1.2), t, 12, seed=rng)
    y[1:-1, :2] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k in (None, 1, 5, 11):
            for dependence in ("auto", "independent"):
                est = estimate_elapsed_time(y, cal, prior, k, dependence=dependence)  # type: ignore[arg-type]
                assert est.interval95[0] <= est.map <= est.interval95[1]
        tracker = ElapsedTimeTracker(cal, prior=prior)  # type: ignore[arg-type]
        for frame in y:
            tracker.update(frame)
        tracker.estimate()


# ----------------------------------------------------------------------------- spacing
def test_uneven_calibration_log_warns_once_and_is_recorded(
    keyframes: tuple[Calibration, np.ndarray, np.ndarray],
) -> None:
    cal, tt, yy = keyframes
    spacing = cal.frame_spacing
    assert spacing is not None and not spacing.even and spacing.cv > 0.3
    assert 0.4 <= spacing.min_s < spacing.max_s <= 3.05
    # serialised, and read back
    back = Calibration.from_json(cal.to_json())
    assert back.frame_spacing == spacing
    data = json.loads(cal.to_json())
    assert data["frame_spacing"]["even"] is False
    # older calibration files have no such field: they still load
    del data["frame_spacing"]
    assert Calibration.from_dict(data).frame_spacing is None
    # estimate (and streaming) say it too: one warning, one line
    idx = np.flatnonzero(tt <= 10.0)
    with pytest.warns(UnevenSpacingWarning) as caught:
        estimate_elapsed_time(yy[idx], cal, sensors=5)
    (only,) = caught.list
    text = str(only.message)
    assert "\n" not in text and "calibration log's frames are not evenly spaced" in text
    assert "assumes frames evenly spaced over the interval" in text
    assert "nearest_frames_in_time" in text
    with pytest.warns(UnevenSpacingWarning):
        ElapsedTimeTracker(cal)


def test_even_calibration_log_does_not_warn() -> None:
    """A fixed-rate log (with a break between two recordings, as concatenate_recordings
    makes) is even; calibrating it and estimating with it raise no warning."""
    from chronoception.perception import concatenate_recordings

    recs = []
    for seed in (0, 1):
        t = np.arange(1200) / 20.0
        recs.append((sample_ou_frames(KERNEL, t, 3, seed=seed), t))
    y, t = concatenate_recordings(recs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cal = calibrate(y, t, n_terms=1)
        assert cal.frame_spacing is not None and cal.frame_spacing.even
        assert cal.frame_spacing.n_breaks == 1
        estimate_elapsed_time(y[nearest_frames(200, 60)], cal)

"""Elapsed-time estimation against synthetic data with a known truth."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from chronoception.perception import (
    Calibration,
    CountingClock,
    ElapsedTimeTracker,
    GaussianPrior,
    OUKernel,
    estimate_elapsed_time,
    log_likelihood,
    nearest_frames,
)
from chronoception.worlds import OUWorld, sample_ou_frames

KERNEL = OUKernel(rate=0.65, noise=0.2)
M, N = 15, 60
TAUS = (2.0, 5.0, 10.0, 20.0, 30.0)
SEEDS = 100


@pytest.fixture(scope="module")
def sweep() -> dict[float, dict[str, np.ndarray]]:
    cal = Calibration.from_kernel(KERNEL, 0.0, M)
    out = {}
    for tau in TAUS:
        maps, crbs, covered = [], [], []
        for seed in range(SEEDS):
            y = sample_ou_frames(KERNEL, np.linspace(0.0, tau, N), M, seed=1000 * int(tau) + seed)
            est = estimate_elapsed_time(y, cal)
            maps.append(est.map)
            crbs.append(est.crb_sd)
            covered.append(est.interval95[0] <= tau <= est.interval95[1])
        out[tau] = {"map": np.array(maps), "crb": np.array(crbs), "covered": np.array(covered)}
    return out


def test_bias_is_small(sweep: dict[float, dict[str, np.ndarray]]) -> None:
    """|mean bias| below max(3 %, a quarter of the sd), tau = 2..30 s, 100 seeds each."""
    for tau, r in sweep.items():
        bias = r["map"].mean() - tau
        sd = r["map"].std(ddof=1)
        assert abs(bias) < max(0.03 * tau, sd / 4), (tau, bias, sd)


def test_sd_near_cramer_rao(sweep: dict[float, dict[str, np.ndarray]]) -> None:
    """Empirical sd at most 1.3x the Cramer-Rao sd wherever that sd is under 20 % of tau.

    With 100 seeds the sample sd has a relative standard error of ~7 %, so an
    efficient estimator passes 1.3x with a > 3-sigma margin.
    """
    checked = 0
    for tau, r in sweep.items():
        crb = r["crb"].mean()
        if crb < 0.2 * tau:
            checked += 1
            assert r["map"].std(ddof=1) <= 1.3 * crb, (tau, r["map"].std(ddof=1), crb)
    assert checked >= 3


def test_scalar_property_sd_grows_with_tau(sweep: dict[float, dict[str, np.ndarray]]) -> None:
    """The sd grows with the interval (the paper's result 1, after Sucala et al.)."""
    sds = [sweep[t]["map"].std(ddof=1) for t in TAUS]
    assert all(b > a for a, b in itertools.pairwise(sds)), sds


def test_posterior_intervals_cover(sweep: dict[float, dict[str, np.ndarray]]) -> None:
    """95 % posterior intervals cover the truth within a binomial 3-sigma band over 500 trials."""
    cov = np.concatenate([r["covered"] for r in sweep.values()]).mean()
    half = 3 * np.sqrt(0.95 * 0.05 / (len(TAUS) * SEEDS))
    assert abs(cov - 0.95) < half, cov


def test_map_is_argmax_of_likelihood() -> None:
    """Under the uniform prior the MAP is the maximum-likelihood duration (paper Assumption 1)."""
    y = sample_ou_frames(KERNEL, np.linspace(0, 8.0, N), M, seed=3)
    est = estimate_elapsed_time(y, Calibration.from_kernel(KERNEL, 0.0, M))
    taus = np.linspace(est.interval95[0], est.interval95[1], 4001)
    ll = log_likelihood(y, KERNEL, taus / (N - 1))
    assert abs(taus[np.argmax(ll)] - est.map) < 0.01 * est.sd


def test_posterior_is_normalised_and_summaries_consistent() -> None:
    y = sample_ou_frames(KERNEL, np.linspace(0, 5.0, N), M, seed=4)
    est = estimate_elapsed_time(y, Calibration.from_kernel(KERNEL, 0.0, M))
    assert np.trapezoid(est.posterior, est.grid) == pytest.approx(1.0, rel=1e-9)
    assert est.interval95[0] < est.map < est.interval95[1]
    assert est.interval95[0] < est.mean < est.interval95[1]
    assert est.sd > 0 and est.crb_sd > 0
    assert not est.at_boundary


def test_calibrated_mean_is_used_for_centring() -> None:
    """Frames offset by the calibrated mean give the same estimate as centred frames."""
    y = sample_ou_frames(KERNEL, np.linspace(0, 5.0, N), M, seed=5)
    mu = np.linspace(-3, 7, M)
    a = estimate_elapsed_time(y, Calibration.from_kernel(KERNEL, 0.0, M))
    b = estimate_elapsed_time(y + mu, Calibration.from_kernel(KERNEL, mu, M))
    assert b.map == pytest.approx(a.map, rel=1e-9)


def test_priors_shift_the_posterior() -> None:
    y = sample_ou_frames(KERNEL, np.linspace(0, 2.0, 10), 2, seed=6)
    cal = Calibration.from_kernel(KERNEL, 0.0, 2)
    flat = estimate_elapsed_time(y, cal)
    logu = estimate_elapsed_time(y, cal, prior="log-uniform")
    gauss = estimate_elapsed_time(y, cal, prior=GaussianPrior(20.0, 1.0))
    assert logu.map < flat.map  # 1/tau pulls towards short durations
    assert abs(gauss.map - 20.0) < abs(flat.map - 20.0)
    tab = estimate_elapsed_time(y, cal, prior=(np.array([0.1, 100.0]), np.array([1.0, 1.0])))
    # same flat prior on a different support: equal up to the grid resolution of the mode
    assert tab.map == pytest.approx(flat.map, rel=2e-3)
    assert estimate_elapsed_time(y, cal, prior="gaussian:20,1").map == pytest.approx(gauss.map)


def test_sensor_selection_by_fisher_information() -> None:
    """sensors=K keeps the K most informative sensors: here the low-noise ones."""
    m = 12
    noise = np.where(np.arange(m) % 3 == 0, 0.05, 1.5)
    k = OUKernel(rate=np.full(m, 0.65), noise=noise)
    y = sample_ou_frames(k, np.linspace(0, 6.0, N), m, seed=7)
    est = estimate_elapsed_time(y, Calibration.from_kernel(k, 0.0, m), sensors=4)
    assert est.sensors.tolist() == [0, 3, 6, 9]
    with pytest.raises(ValueError, match="sensors"):
        estimate_elapsed_time(y, Calibration.from_kernel(k, 0.0, m), sensors=[0, 99])


def test_nan_frames_are_skipped() -> None:
    y = sample_ou_frames(KERNEL, np.linspace(0, 5.0, N), M, seed=8)
    y[10:20, 3] = np.nan
    est = estimate_elapsed_time(y, Calibration.from_kernel(KERNEL, 0.0, M))
    assert np.isfinite(est.map) and 3.0 < est.map < 8.0


def test_tracker_matches_batch_likelihood() -> None:
    """After every frame the tracker's log-likelihood equals the batch one at the same spacings."""
    k = OUKernel(rate=np.array([0.5, 0.9, 1.3]), noise=np.array([0.2, 0.1, 0.3]))
    cal = Calibration.from_kernel(k, np.array([1.0, -2.0, 0.5]), 3)
    y = sample_ou_frames(k, np.arange(40) * 0.1, 3, mean=cal.mean, seed=9)
    y[7, 1] = np.nan
    tr = ElapsedTimeTracker(cal, spacing_grid=np.geomspace(0.01, 1.0, 50))
    for n, frame in enumerate(y, start=1):
        tr.update(frame)
        if n >= 2:
            ref = log_likelihood(y[:n] - cal.mean, k, tr.spacing_grid)
            np.testing.assert_allclose(tr._ll, ref, rtol=1e-10)
    est = tr.estimate()
    batch = estimate_elapsed_time(y, cal)
    assert abs(est.map - batch.map) < 0.05 * batch.sd + 0.02 * batch.map
    assert est.crb_sd == pytest.approx(batch.crb_sd, rel=0.05)


def test_nearest_frames_are_real_and_even() -> None:
    idx = nearest_frames(201, 60)
    assert idx[0] == 0 and idx[-1] == 200 and len(np.unique(idx)) == 60
    assert np.max(np.abs(idx - np.linspace(0, 200, 60))) <= 0.5
    assert nearest_frames(10, 60).tolist() == list(range(10))
    with pytest.raises(ValueError):
        nearest_frames(10, 1)


def test_nearest_frames_from_a_fixed_rate_world_are_unbiased() -> None:
    """Recording at 20 Hz and keeping the 60 nearest real frames does not bias the estimate."""
    world = OUWorld(KERNEL, M, rate_hz=20.0)
    cal = Calibration.from_kernel(KERNEL, 0.0, M)
    maps = []
    for seed in range(60):
        world.reset(seed)
        _, frames = world.advance(7.0)
        maps.append(estimate_elapsed_time(frames[nearest_frames(len(frames), N)], cal).map)
    m = np.array(maps)
    assert abs(m.mean() - 7.0) < max(0.03 * 7.0, 3 * m.std(ddof=1) / np.sqrt(len(m)))


def test_world_advance_tiles_time() -> None:
    world = OUWorld(KERNEL, 2, rate_hz=10.0)
    world.reset(1)
    t1, _f1 = world.advance(0.3)
    t2, _f2 = world.advance(0.3)
    assert t1.tolist() == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert t2.tolist() == pytest.approx([0.4, 0.5, 0.6])
    world.reset(1)
    t3, f3 = world.advance(0.6)
    np.testing.assert_array_equal(np.concatenate([t1, t2]), t3)
    assert f3.shape == (7, 2)


def test_ou_world_refuses_a_mean_that_is_not_finite() -> None:
    """A NaN mean made every frame of that sensor NaN, silently."""
    for mean in (np.nan, [0.0, np.inf]):
        with pytest.raises(ValueError, match="'mean' must be finite"):
            OUWorld(KERNEL, 2, mean=mean)
    assert OUWorld(KERNEL, 2, mean=[1.0, -2.0]).mean.tolist() == [1.0, -2.0]
    with pytest.raises(ValueError, match=r"one value or one per sensor \(2\), got shape \(3,\)"):
        OUWorld(KERNEL, 2, mean=[0.0, 1.0, 2.0])


def test_counting_clock() -> None:
    clock = CountingClock(20.0)
    assert clock.count(61) == pytest.approx(3.0)
    noisy = CountingClock(20.0, tick_cv=0.1)
    rng = np.random.default_rng(0)
    draws = np.array([noisy.count(201, rng) for _ in range(2000)])
    assert abs(draws.mean() - 10.0) < 0.01
    assert draws.std() == pytest.approx(0.1 * np.sqrt(200) / 20.0, rel=0.1)


@pytest.mark.parametrize(
    ("frames", "exc"),
    [
        (np.zeros((2, M)), ValueError),  # too few frames
        (np.full((10, M), np.nan), ValueError),
        (np.full((10, M), np.inf), ValueError),
        (np.zeros((10, 3)), ValueError),  # wrong number of sensors
        ([["a"] * M] * 10, TypeError),
        (np.zeros((10, M, 2)), ValueError),
    ],
)
def test_bad_input_raises(frames: object, exc: type[Exception]) -> None:
    with pytest.raises(exc):
        estimate_elapsed_time(frames, Calibration.from_kernel(KERNEL, 0.0, M))  # type: ignore[arg-type]


def test_bad_prior_and_range() -> None:
    y = sample_ou_frames(KERNEL, np.linspace(0, 5.0, N), M, seed=2)
    cal = Calibration.from_kernel(KERNEL, 0.0, M)
    with pytest.raises(ValueError, match="unknown prior"):
        estimate_elapsed_time(y, cal, prior="cauchy")
    with pytest.raises(ValueError, match="gaussian"):
        estimate_elapsed_time(y, cal, prior="gaussian:5")
    with pytest.raises(ValueError, match="tau_range"):
        estimate_elapsed_time(y, cal, tau_range=(5.0, 1.0))
    with pytest.raises(TypeError):
        estimate_elapsed_time(y, "cal")  # type: ignore[arg-type]
    # neither K nor indices: each was read as the index array [1] (or [0])
    for sensors in (1.5, True, np.float64(2.0), [0.5], [True, False], [[0, 1]], "a"):
        with pytest.raises(TypeError, match="'sensors' must be"):
            estimate_elapsed_time(y, cal, sensors=sensors)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="indices in 0"):
        estimate_elapsed_time(y, cal, sensors=[])
    same = estimate_elapsed_time(y, cal, sensors=np.array([1, 0, 1]))
    assert same.map == estimate_elapsed_time(y, cal, sensors=[0, 1]).map
    with pytest.raises(TypeError, match="'sensors' must be"):
        ElapsedTimeTracker(cal, sensors=[0.5])
    with pytest.raises(ValueError, match="indices in 0"):
        ElapsedTimeTracker(cal, sensors=[M])

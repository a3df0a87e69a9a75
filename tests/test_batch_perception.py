"""Batched MAP perception (perception.batch) against the one-at-a-time estimator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from chronoception.perception import (
    Calibration,
    OUKernel,
    batch_likelihood,
    calibrate,
    estimate_elapsed_time,
    kalman,
    nearest_frames,
)
from chronoception.perception.batch import BatchedMapEstimator, estimate_elapsed_time_maps
from chronoception.perception.batch_likelihood import (
    _mean_recursions,
    _pairwise_sum,
    _per_sensor_logliks,
    _summed_logliks,
    _TermsCache,
)
from chronoception.worlds import OUWorldConfig


@pytest.fixture(scope="module")
def calibrations() -> list[Calibration]:
    """Fitted calibrations (score windows: the sandwich path) of worlds with different
    rates, a known kernel (no windows), one with two sensors excluded, and two that take
    the general path (per-sensor kernel; no noise)."""
    cals = []
    for seed, rate in ((0, 0.65), (1, 0.3), (2, 1.5)):
        world = OUWorldConfig(rate=rate).build()
        world.reset(seed)
        t, f = world.advance(30.0)
        cals.append(calibrate(f, t, shared=True, n_terms=1))
    known = Calibration.from_kernel(OUKernel(rate=0.65, noise=0.2), mean=0.1, n_sensors=15)
    cals.append(known)
    cals.append(dataclasses.replace(cals[0], included=np.arange(2, 15)))
    cals.append(
        Calibration.from_kernel(
            OUKernel(rate=np.linspace(0.4, 0.9, 15), noise=0.2), mean=0.0, n_sensors=15
        )
    )
    cals.append(Calibration.from_kernel(OUKernel(rate=0.65, noise=0.0), n_sensors=15))
    cals.extend(_two_term_calibrations())
    return cals


def _two_term_calibrations() -> list[Calibration]:
    """Fitted on a world of two OU terms (the robot's kind of kernel): per-sensor two
    terms (the robot's per-beam calibration), shared two terms, per-sensor one term."""
    world = OUWorldConfig(kernel_spec="ou2:rates=0.5/3,scales=1/0.5,noise=0.3").build()
    world.reset(4)
    t, f = world.advance(30.0)
    return [
        calibrate(f, t, shared=False, n_terms=2),
        calibrate(f, t, shared=True, n_terms=2),
        calibrate(f, t, shared=False, n_terms=1),
    ]


def _recordings(n: int, count: int, seed: int) -> np.ndarray:
    """``count`` recordings of n frames (N nearest an even grid over 0.2-8 s of 20 Hz)."""
    rng = np.random.default_rng(seed)
    world = OUWorldConfig().build()
    out = []
    for _ in range(count):
        world.reset(int(rng.integers(2**31)))
        _, f = world.advance(max(float(rng.uniform(0.2, 8.0)), n / 20.0))
        out.append(f[nearest_frames(len(f), n)][:n])
    return np.stack(out)


@pytest.mark.parametrize("n", [3, 4, 7, 19, 37, 49, 60])
def test_batched_maps_equal_the_reference(calibrations: list[Calibration], n: int) -> None:
    y = _recordings(n, 60, seed=n)
    # edge cases: frames that barely change (MAP at the range's lower edge), frames that jump far
    # more than the kernel allows from one to the next (upper edge), a missing frame (the general path)
    y[0] = 0.1 + 1e-9 * np.arange(n)[:, None]
    y[1] = 30.0 * (-1.0) ** np.arange(n)[:, None] + np.random.default_rng(n).normal(size=(n, 15))
    y[2, n // 2, 3] = np.nan
    sources = np.arange(y.shape[0]) % len(calibrations)
    sources[:3] = 0
    got = BatchedMapEstimator(calibrations).map(y, sources)
    ref = np.array(
        [estimate_elapsed_time(y[b], calibrations[s]).map for b, s in enumerate(sources)]
    )
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0.0)
    edges = [estimate_elapsed_time(y[b], calibrations[0]).at_boundary for b in (0, 1)]
    assert edges == [True, True]  # the edge cases did reach the range's ends


def test_many_seeds_and_both_posterior_paths(calibrations: list[Calibration]) -> None:
    fitted = calibrations[:3]
    y = _recordings(25, 300, seed=99)
    sources = np.arange(300) % 3
    got = estimate_elapsed_time_maps(y, [fitted[s] for s in sources])
    estimates = [estimate_elapsed_time(y[b], fitted[s]) for b, s in enumerate(sources)]
    np.testing.assert_allclose(got, [e.map for e in estimates], rtol=1e-12, atol=0.0)
    kappas = np.array([e.inflation for e in estimates])
    # both the plain and the sandwich-corrected posterior were exercised
    assert (kappas == 1.0).any() and (kappas > 1.0).any()


def test_per_sensor_and_two_term_kernels_take_the_compiled_path(
    calibrations: list[Calibration],
) -> None:
    """Per-sensor kernels of one or two OU terms (the robot's calibrations) and a shared
    two-term kernel are estimated by the compiled loop, with the reference's MAPs, for
    recordings of many lengths in one call; only sigma = 0 is left to the reference."""
    cals = calibrations[5:]
    estimator = BatchedMapEstimator(cals)
    assert (estimator._group[[0, 2, 3, 4]] >= 0).all() and estimator._group[1] == -1
    lengths = np.array([3, 49, 7, 25, 60, 4, 13, 37, 8, 19] * 3)
    padded = np.full((lengths.size, 60, 15), np.inf)
    for b, n in enumerate(lengths):
        padded[b, :n] = _recordings(int(n), 1, seed=int(200 + b))[0]
    sources = np.arange(lengths.size) % len(cals)
    got = estimator.map(padded, sources, lengths)
    estimates = [
        estimate_elapsed_time(padded[b, :n], cals[s])
        for b, (n, s) in enumerate(zip(lengths, sources, strict=True))
    ]
    np.testing.assert_allclose(got, [e.map for e in estimates], rtol=1e-12, atol=0.0)
    kappas = np.array([e.inflation for e in estimates])
    assert (kappas == 1.0).any() and (kappas > 1.0).any()


def test_one_calibration_for_all(calibrations: list[Calibration]) -> None:
    y = _recordings(13, 20, seed=5)
    got = estimate_elapsed_time_maps(y, calibrations[3])
    ref = [estimate_elapsed_time(f, calibrations[3]).map for f in y]
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0.0)


def test_bad_input_is_one_clear_error(calibrations: list[Calibration]) -> None:
    est = BatchedMapEstimator(calibrations[:1])
    with pytest.raises(ValueError, match=r"\[B, N, M\]"):
        est.map(np.zeros((4, 15)), np.zeros(4, dtype=int))
    with pytest.raises(ValueError, match=r"indices in 0\.\.0"):
        est.map(np.zeros((1, 5, 15)), np.array([1]))
    with pytest.raises(ValueError, match="one Calibration per recording"):
        estimate_elapsed_time_maps(np.zeros((2, 5, 15)), calibrations[:1])
    with pytest.raises(TypeError, match="must be a Calibration"):
        BatchedMapEstimator(["nope"])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="at least one"):
        BatchedMapEstimator([])
    with pytest.raises(ValueError, match="is for 15"):
        est.map(np.zeros((1, 5, 14)), np.array([0]))


def test_recordings_of_different_lengths_in_one_call(calibrations: list[Calibration]) -> None:
    lengths = np.array([3, 60, 7, 25, 49, 4, 13, 60, 8, 37])
    padded = np.full((lengths.size, 60, 15), np.inf)  # frames past a length are never read
    for b, n in enumerate(lengths):
        padded[b, :n] = _recordings(int(n), 1, seed=int(100 + b))[0]
    sources = np.arange(lengths.size) % 4
    got = BatchedMapEstimator(calibrations).map(padded, sources, lengths)
    ref = [
        estimate_elapsed_time(padded[b, :n], calibrations[s]).map
        for b, (n, s) in enumerate(zip(lengths, sources, strict=True))
    ]
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0.0)


def test_picked_recordings_are_the_gathered_ones(calibrations: list[Calibration]) -> None:
    """map_picked of frames picked from a buffer (rows used twice, picks out of order,
    a missing frame read by one recording and one past another's length) equals map
    of the gathered recordings bit for bit, and the reference."""
    buffer = np.stack([_recordings(70, 1, seed=200 + r)[0] for r in range(4)])
    rows = np.array([0, 3, 1, 3, 2, 0])
    rng = np.random.default_rng(5)
    picks = np.stack([np.sort(rng.choice(70, 40, replace=False)) for _ in rows])
    lengths = np.array([40, 12, 33, 3, 40, 25])
    buffer[1, picks[2, 5]] = np.nan  # read by recording 2: the reference path
    buffer[0, picks[5, 30]] = np.nan  # past recording 5's length: never read
    sources = np.array([0, 1, 2, 3, 0, 4])
    estimator = BatchedMapEstimator(calibrations)
    got = estimator.map_picked(buffer, rows, picks, sources, lengths)
    gathered = buffer[rows[:, None], picks]
    np.testing.assert_array_equal(got, estimator.map(gathered, sources, lengths))
    ref = [
        estimate_elapsed_time(gathered[b, :n], calibrations[s]).map
        for b, (n, s) in enumerate(zip(lengths, sources, strict=True))
    ]
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize(
    "m", [1, 3, 7, 8, 9, 15, 16, 17, 129, 200, 249, 255, 365, 489, 500, 600, 1023, 1024]
)
def test_compiled_sum_is_numpys_pairwise_sum(m: int) -> None:
    rows = np.random.default_rng(m).normal(size=(300, m)) * np.logspace(0, 4, 300)[:, None]
    got = np.array([_pairwise_sum(r, 0, m) for r in rows])
    np.testing.assert_array_equal(got, rows.sum(axis=1))  # bit for bit


@pytest.mark.parametrize("m", [1, 3, 7, 8, 9, 15, 16, 17, 40])
def test_summed_logliks_are_the_references_bit_for_bit(m: int) -> None:
    """The candidates' recursions side by side give kalman._ou_loglik_shared's values
    summed over sensors as numpy sums, bit for bit: short and long recordings (where
    the running product of variances is flushed into the log-determinant), several
    kernels, candidates from far below to far above the spacing."""
    rng = np.random.default_rng(m)
    n_b, n_t = 4, 40
    rate = np.array([0.65, 0.3, 1.5, 3.0])
    scale2 = np.array([1.0, 0.5, 2.0, 1e-3])
    noise2 = np.array([0.04, 0.01, 0.1, 1e-4])
    for n in (3, 40, 400):
        y = rng.normal(size=(n_b, n, m)) * 0.3
        taus = np.geomspace(0.01, 50.0, n_t)[None, :] * rng.uniform(0.5, 2.0, (n_b, 1))
        got = np.empty((n_b, n_t))
        _summed_logliks(y, np.full(n_b, n), rate, scale2, noise2, taus, got)
        for b in range(n_b):
            per_sensor = np.empty((n_t, m))
            kalman._ou_loglik_shared(
                y[b], rate[b], scale2[b], noise2[b], taus[b] / (n - 1), per_sensor
            )
            np.testing.assert_array_equal(got[b], per_sensor.sum(axis=1))


@pytest.mark.parametrize("nj", [2, 3])
def test_cached_term_variances_give_the_references_logliks_bit_for_bit(nj: int) -> None:
    """Per-sensor kernels of several OU terms: the data-free half cached per key and the
    data half per recording (_TermsCache) give _per_sensor_logliks's values (the
    reference's kalman._sum_ou_loglik summed as numpy sums) bit for bit, for short and
    long recordings (small variances: the running product is flushed), rows sharing a
    slot, and a row whose candidates differ from its slot's (the reference's filters)."""
    rng = np.random.default_rng(nj)
    m, n_t = 9, 40
    rates = rng.uniform(0.2, 3.0, (1, nj, m))
    scale2 = rng.uniform(1e-4, 1e-2, (1, nj, m))
    noise2 = rng.uniform(1e-5, 1e-3, (1, m))
    for n in (3, 13, 49, 400):
        n_b = 6
        y = rng.normal(size=(n_b, n, m)) * 0.05
        taus = np.repeat(np.geomspace(0.01, 50.0, n_t)[None], n_b, axis=0)
        taus[[1, 4]] *= 1.7  # a second key
        taus[5] *= 1.0 + 1e-15  # the first key's, with other candidates
        keys = [(0, n, 0, 1 if b in (1, 4) else 0) for b in range(n_b)]
        lengths = np.full(n_b, n)
        want = np.empty((n_b, n_t))
        _per_sensor_logliks(
            y, lengths, np.zeros(n_b, np.intp), np.array([nj]), rates, scale2, noise2, taus, want
        )
        odd: list[int] = []

        def uncached(rows: np.ndarray, want: np.ndarray = want, odd: list[int] = odd) -> np.ndarray:
            odd.extend(rows.tolist())
            return want[rows]

        cache = _TermsCache()
        got = cache.logliks(
            y, lengths, keys, lambda b: (rates[0], scale2[0], noise2[0]), taus, uncached
        )
        np.testing.assert_array_equal(got, want)
        assert odd == [5] and len(cache.slots) == 2


@pytest.mark.parametrize("m", [1, 7, 8, 9, 16, 17, 33, 365])
def test_mean_recursions_are_plain_ieee_arithmetic(m: int) -> None:
    """The shared-gain mean recursion, the reference's row loop over sensors
    (kalman._mean_recursion_row) and the batched loop over candidates
    (_mean_recursions), both equal the same expressions evaluated by numpy, where every
    multiplication and addition is rounded on its own: bit for bit, so neither depends
    on fused multiply-adds or on the CPU's vector width, and they agree on any machine."""
    rng = np.random.default_rng(m)
    n, n_t = 25, 5
    y = rng.normal(size=(n, m)) * 0.4
    inv_s = rng.uniform(0.5, 3.0, (n, n_t))
    gain = rng.uniform(0.05, 0.9, (n, n_t))
    phi = rng.uniform(0.2, 0.99, n_t)
    batched_mean, batched_quad = np.zeros((m, n_t)), np.zeros((m, n_t))
    _mean_recursions(y, n, inv_s, gain, phi, batched_mean, batched_quad)
    for t in range(n_t):
        row_mean, row_quad = np.zeros(m), np.zeros(m)
        mean, quad = np.zeros(m), np.zeros(m)
        for k in range(n):
            kalman._mean_recursion_row(y[k], row_mean, row_quad, inv_s[k, t], gain[k, t], phi[t])
            v = y[k] - mean
            quad = quad + v * v * inv_s[k, t]
            mean = phi[t] * mean + gain[k, t] * v
        np.testing.assert_array_equal(row_quad, quad)
        np.testing.assert_array_equal(row_mean, mean)
        np.testing.assert_array_equal(batched_quad[:, t], quad)


def test_cached_variances_give_the_same_maps_when_the_cache_fills(
    calibrations: list[Calibration], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The variance recursions are cached per (kernel, frames, candidates): repeated
    calls, recordings of many lengths, and a cache so small that it empties itself
    several times all give the reference's MAPs."""
    fitted = calibrations[:3]
    y = _recordings(25, 90, seed=7)
    lengths = np.array([3, 25, 7, 19, 25, 12] * 15)
    sources = np.arange(90) % 3
    ref = [
        estimate_elapsed_time(y[b, :n], fitted[s]).map
        for b, (n, s) in enumerate(zip(lengths, sources, strict=True))
    ]
    for floats in (batch_likelihood._CACHE_FLOATS, 5000):
        monkeypatch.setattr(batch_likelihood, "_CACHE_FLOATS", floats)
        estimator = BatchedMapEstimator(fitted)
        for part in (slice(0, 30), slice(30, 90), slice(0, 90)):
            got = estimator.map(y[part], sources[part], lengths[part])
            np.testing.assert_allclose(got, np.array(ref)[part], rtol=1e-12, atol=0.0)

"""Calibration (REML fit of lambda, sigma, a and the means) against independent references.

* scikit-learn's GaussianProcessRegressor, both its known-mean ML surface and, with
  a fixed huge constant kernel added, the REML limit (see ``test_matches_sklearn_reml``);
* recovery of the paper's three hyperparameter settings (Table ``tab:hypEst``) from
  synthetic data with unknown per-sensor means, and the bias of plain ML with
  sample-mean centring that REML removes;
* frequentist coverage of the reported 95 % intervals over many seeds;
* sensor exclusion (constant, missing, non-stationary) and its false-positive rate;
* JSON round trip and input validation.

Statistical tests use fixed seeds (deterministic), and their bounds are derived from
the reported standard errors or from binomial sampling error, never tuned to a seed.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import minimize
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
from threadpoolctl import threadpool_limits

from chronoception.perception.calibration import Calibration, calibrate
from chronoception.perception.calibration_log import concatenate_recordings
from chronoception.perception.kernels import OUKernel, StateSpaceKernel
from chronoception.perception.likelihood import log_likelihood
from chronoception.testing import dense_loglik_magnitude, dense_reml
from chronoception.worlds.synthetic import sample_ou_frames

FloatArray = NDArray[np.float64]

#: the paper's Table tab:hypEst settings (lambda, sigma), 365 beams, 20 s at 10 Hz
PAPER_SETTINGS = [(0.65, 0.45), (0.65, 0.2), (0.3, 0.45)]
PAPER_T = np.arange(200) / 10.0
PAPER_M = 365


@pytest.fixture(autouse=True, scope="module")
def _single_blas_thread() -> Iterator[None]:
    """One BLAS thread: on a loaded 2-core machine threaded OpenBLAS burns ~30x the CPU."""
    with threadpool_limits(1):
        yield


def scalar(x: object) -> float:
    """A shared kernel parameter as float (per-sensor fits of one sensor give arrays [1])."""
    return float(np.ravel(np.asarray(x, dtype=np.float64))[0])


def paper_data(rate: float, noise: float, seed: int) -> FloatArray:
    """365 sensors x 200 frames, unit OU amplitude, means drawn N(0, 5^2) (unknown to the fit)."""
    rng = np.random.default_rng(seed)
    means = rng.normal(0.0, 5.0, PAPER_M)
    return sample_ou_frames(
        OUKernel(rate=rate, noise=noise), PAPER_T, PAPER_M, mean=means, seed=rng
    )


# ---------------------------------------------------------------------------
# 4. scikit-learn
# ---------------------------------------------------------------------------

SK_N = 300
SK_DT = 0.1
SK_TRUE = OUKernel(rate=0.65, noise=0.45, scale=1.0)
#: a fixed constant kernel this large turns sklearn's ML into REML (see below)
SK_BIG = 1e6


def sklearn_kernel(reml: bool) -> object:
    """a^2 exp(-d / l) + sigma^2 [d = 0] (lambda = 1 / l), plus a fixed c 11' for REML."""
    k = ConstantKernel(1.0) * Matern(length_scale=1.0, nu=0.5) + WhiteKernel(0.1)
    if reml:
        k = k + ConstantKernel(SK_BIG, constant_value_bounds="fixed")
    return k


def sklearn_fit(t: FloatArray, y: FloatArray, reml: bool, seed: int) -> GaussianProcessRegressor:
    """sklearn GPR, default optimiser, 3 restarts; alpha = 0 since WhiteKernel models the noise."""
    gp = GaussianProcessRegressor(
        sklearn_kernel(reml),
        alpha=0.0,
        normalize_y=False,
        n_restarts_optimizer=3,
        random_state=seed,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(t[:, None], y)
    return gp


def sk_params(theta: FloatArray) -> tuple[float, float, float]:
    """sklearn log-hyperparameters (log a^2, log l, log sigma^2) -> (lambda, sigma, a)."""
    a2, ell, s2 = np.exp(theta)
    return 1.0 / ell, math.sqrt(s2), math.sqrt(a2)


def sk_theta(rate: float, noise: float, scale: float) -> FloatArray:
    return np.log([scale**2, 1.0 / rate, noise**2])


def test_sklearn_likelihood_surface_equals_ours() -> None:
    """sklearn's (zero-mean, known-mean) log marginal likelihood equals ``log_likelihood``.

    Both are the exact Gaussian density; sklearn via Cholesky.  Checked to 1e-9 of the
    magnitude of the terms at points spread over the surface.
    """
    t = np.arange(SK_N) * SK_DT
    y = sample_ou_frames(SK_TRUE, t, 1, seed=11)[:, 0]
    gp = GaussianProcessRegressor(sklearn_kernel(False), alpha=0.0, optimizer=None).fit(
        t[:, None], y
    )
    for rate, noise, scale in [(0.65, 0.45, 1.0), (0.1, 0.05, 2.0), (5.0, 1.5, 0.4)]:
        k = OUKernel(rate=rate, noise=noise, scale=scale)
        ours = log_likelihood(y, k, SK_DT)
        theirs = gp.log_marginal_likelihood(sk_theta(rate, noise, scale))
        mag = float(dense_loglik_magnitude(y, k, SK_DT)[0])
        assert abs(ours - theirs) <= 1e-9 * mag / 2


@pytest.mark.parametrize("seed", [0, 1])
def test_matches_sklearn_reml(seed: int) -> None:
    """calibrate (REML, unknown mean) vs sklearn maximising the *same* objective.

    Why this comparison.  calibrate integrates the unknown mean out (REML); sklearn
    maximises the known-mean likelihood, so their optima differ by O(1/N) and a direct
    comparison could only be statistical.  But adding a fixed constant kernel c 11'
    makes sklearn's objective REML up to a constant:
    log N(y; 0, K + c 11') + 1/2 log(2 pi c) = l_R - 1/2 [log(1 + 1/(cC)) + B^2/(C(1 + cC))]
    (C = 1'K^-1 1, B = 1'K^-1 y), an O(1/c) perturbation.  With c = 1e6 the two optima
    must coincide up to the optimisers' tolerances: sklearn's L-BFGS-B stops at a
    relative change ~2e-9 of |f| ~ 500, i.e. ~1e-6 in f, i.e. sqrt(2e-6) ~ 1.4e-3
    standard errors in each log-parameter.  We require 0.01 standard errors.

    Also: our optimum is at least as high as sklearn's on the dense REML surface.
    """
    t = np.arange(SK_N) * SK_DT
    y = sample_ou_frames(SK_TRUE, t, 1, seed=seed)[:, 0]
    cal = calibrate(y[:, None], t, n_terms=1)
    ours = (scalar(cal.kernel.rate), scalar(cal.kernel.noise), scalar(cal.kernel.scale))
    gp = sklearn_fit(t, y, reml=True, seed=seed)
    theirs = sk_params(gp.kernel_.theta)
    se_log_rate = scalar(cal.stderr["rate"]) / ours[0]
    se_log_noise = scalar(cal.stderr["noise"]) / ours[1]
    assert np.isfinite(se_log_rate) and np.isfinite(se_log_noise)
    assert abs(math.log(ours[0] / theirs[0])) <= 0.01 * se_log_rate
    assert abs(math.log(ours[1] / theirs[1])) <= 0.01 * se_log_noise
    assert abs(math.log(ours[2] / theirs[2])) <= 0.01 * se_log_rate  # a, lambda correlated
    reml_ours = dense_reml(y, t, OUKernel(rate=ours[0], noise=ours[1], scale=ours[2]))
    reml_theirs = dense_reml(y, t, OUKernel(rate=theirs[0], noise=theirs[1], scale=theirs[2]))
    assert reml_ours >= reml_theirs - 1e-9 * abs(reml_theirs)
    # calibrate's reported REML (data units) is the dense REML at its optimum
    assert cal.log_likelihood == pytest.approx(reml_ours, rel=1e-9)


def ml_fit_known_mean(y: FloatArray, spacing: float) -> tuple[float, float, float]:
    """Zero-mean (known-mean) ML of one OU kernel with our likelihood, scipy L-BFGS-B."""

    def neg(theta: FloatArray) -> float:
        k = OUKernel(rate=math.exp(theta[0]), noise=math.exp(theta[1]), scale=math.exp(theta[2]))
        return -float(log_likelihood(y, k, spacing))

    best = None
    for x0 in (np.log([0.5, 0.3, 1.0]), np.log([2.0, 0.6, 1.0]), np.log([0.2, 0.1, 1.0])):
        res = minimize(neg, x0, method="L-BFGS-B", options={"ftol": 1e-14, "gtol": 1e-9})
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    rate, noise, scale = np.exp(best.x)
    return float(rate), float(noise), float(scale)


@pytest.mark.parametrize("seed", [0, 1])
def test_known_mean_ml_matches_sklearn(seed: int) -> None:
    """sklearn's default known-mean (zero) ML fit = the maximum of our ``log_likelihood``.

    (Not of ``calibrate``: known-mean ML and unknown-mean REML are different estimators;
    knowing the mean is real information about a^2 / lambda on a record of ~20
    correlation times, so their lambda differs by up to ~1 se -- seed 1: 0.43 vs 0.82 --
    and a parameter comparison with calibrate would be arbitrary.)  Same optimiser
    tolerance argument as for REML: 0.01 standard errors.
    """
    t = np.arange(SK_N) * SK_DT
    y = sample_ou_frames(SK_TRUE, t, 1, seed=seed)[:, 0]
    ours = ml_fit_known_mean(y, SK_DT)
    gp = sklearn_fit(t, y, reml=False, seed=seed)
    theirs = sk_params(gp.kernel_.theta)
    cal = calibrate(y[:, None], t, n_terms=1)  # only for the scale of the standard errors
    se_log_rate = scalar(cal.stderr["rate"]) / scalar(cal.kernel.rate)
    se_log_noise = scalar(cal.stderr["noise"]) / scalar(cal.kernel.noise)
    assert abs(math.log(ours[0] / theirs[0])) <= 0.01 * se_log_rate
    assert abs(math.log(ours[1] / theirs[1])) <= 0.01 * se_log_noise
    assert abs(math.log(ours[2] / theirs[2])) <= 0.01 * se_log_rate
    assert gp.log_marginal_likelihood(sk_theta(*ours)) >= gp.log_marginal_likelihood_value_ - 1e-6


# ---------------------------------------------------------------------------
# 5. the paper's three settings, shared kernel, unknown means; the ML bias
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("rate", "noise"), PAPER_SETTINGS)
def test_shared_recovers_paper_settings(rate: float, noise: float) -> None:
    """365 sensors x 20 s at 10 Hz, per-sensor means ~ N(0, 5^2): lambda, sigma within 8 %.

    Note on the 8 % (the issue's bound): the reported se of lambda is ~2.9 % for
    lambda = 0.65 but ~4.4 % for lambda = 0.3, so 8 % is only ~1.8 se there and ~8 %
    of seeds would miss it by chance (measured: 23/25 seeds within 8 %).  Seed 0 is
    used for every setting (not chosen).  The estimate must also be within 3 reported
    standard errors of the truth, which is the statistically meaningful check.
    """
    y = paper_data(rate, noise, seed=0)
    cal = calibrate(y, PAPER_T, shared=True, n_terms=1)
    assert cal.kernel.is_shared
    assert not cal.excluded
    lam, sig = scalar(cal.kernel.rate), scalar(cal.kernel.noise)
    assert abs(lam / rate - 1) < 0.08, lam
    assert abs(sig / noise - 1) < 0.08, sig
    assert abs(lam - rate) < 3 * scalar(cal.stderr["rate"])
    assert abs(sig - noise) < 3 * scalar(cal.stderr["noise"])
    assert abs(scalar(cal.kernel.scale) - 1.0) < 0.08
    # the unknown means are recovered (GLS): the error sd of the mean of a continuously
    # observed OU path of length T is a sqrt(2 / (2 + lambda T)) (noise adds a little)
    rng = np.random.default_rng(0)
    true_means = rng.normal(0.0, 5.0, PAPER_M)
    mean_sd = math.sqrt(2.0 / (2.0 + rate * 20.0))
    assert np.sqrt(np.mean((cal.mean - true_means) ** 2)) < 1.25 * mean_sd


def ml_fit_sample_mean_centred(y: FloatArray, spacing: float) -> tuple[float, float, float]:
    """Plain ML of one shared OU kernel after subtracting each sensor's sample mean."""
    z = y - y.mean(axis=0)

    def neg(theta: FloatArray) -> float:
        k = OUKernel(rate=math.exp(theta[0]), scale=math.exp(theta[1]), noise=math.exp(theta[2]))
        return -float(log_likelihood(z, k, spacing))

    res = minimize(
        neg,
        np.log([0.5, 1.0, 0.3]),
        method="Nelder-Mead",
        options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 5000},
    )
    assert res.success
    rate, scale, noise = np.exp(res.x)
    return float(rate), float(noise), float(scale)


@pytest.mark.parametrize(("rate", "noise"), PAPER_SETTINGS)
def test_sample_mean_centring_biases_rate_upward(rate: float, noise: float) -> None:
    """Why REML: ML after sample-mean centring overestimates lambda on 20 s records.

    The sample mean absorbs the slow part of each path, so the centred series look
    faster.  The bias is O(1/(lambda T)) per sensor and does not shrink with M.
    Measured (seed 0): 0.65 -> 0.77, 0.65 -> 0.76, 0.3 -> 0.42 (REML: 0.644, 0.645,
    0.295).  Required: ML exceeds the truth and the REML estimate by > 4 REML se.
    """
    y = paper_data(rate, noise, seed=0)
    cal = calibrate(y, PAPER_T, shared=True, n_terms=1)
    reml_rate, se = scalar(cal.kernel.rate), scalar(cal.stderr["rate"])
    ml_rate, ml_noise, _ = ml_fit_sample_mean_centred(y, 0.1)
    assert ml_rate - rate > 4 * se
    assert ml_rate - reml_rate > 4 * se
    assert abs(reml_rate - rate) < 3 * se
    assert abs(ml_noise / noise - 1) < 0.1  # the noise is not what is biased


# ---------------------------------------------------------------------------
# 6. coverage of the 95 % intervals
# ---------------------------------------------------------------------------


def coverage_band(n: int, p: float = 0.95) -> tuple[float, float]:
    """Binomial 3-sigma band around p for n independent fits."""
    half = 3.0 * math.sqrt(p * (1 - p) / n)
    return p - half, p + half


@pytest.mark.parametrize(
    ("n_sensors", "shared", "n_seeds"),
    [(1, False, 400), (4, True, 300)],
)
def test_interval95_coverage(n_sensors: int, shared: bool, n_seeds: int) -> None:
    """Over many seeds the 95 % intervals of lambda and sigma cover the truth ~95 %.

    N = 300 frames at 10 Hz, lambda = 1, sigma = 0.45, mean 2 (unknown).  A fit whose
    interval is NaN (parameter at a bound) counts as a miss.  Measured: single sensor
    0.958 / 0.958; shared M = 4: 0.953 / 0.933 (rate / noise, 400 seeds).
    """
    rate, noise = 1.0, 0.45
    t = np.arange(300) / 10.0
    k = OUKernel(rate=rate, noise=noise)
    hits = {"rate": 0, "noise": 0}
    truth = {"rate": rate, "noise": noise}
    for seed in range(n_seeds):
        y = sample_ou_frames(k, t, n_sensors, mean=2.0, seed=1000 + seed)
        cal = calibrate(y, t, shared=shared, n_terms=1)
        for name in hits:
            lo, hi = cal.interval95[name]
            hits[name] += bool(scalar(lo) <= truth[name] <= scalar(hi))
    lo_band, hi_band = coverage_band(n_seeds)
    for name, h in hits.items():
        assert lo_band <= h / n_seeds <= hi_band, (name, h / n_seeds, (lo_band, hi_band))


# ---------------------------------------------------------------------------
# 7. exclusion
# ---------------------------------------------------------------------------


def _bad_sensor_frames(n_good: int, seed: int) -> tuple[FloatArray, dict[str, int]]:
    """Stationary OU sensors (lambda 0.65, sigma 0.45) plus one of each kind of bad sensor."""
    rng = np.random.default_rng(seed)
    good = sample_ou_frames(OUKernel(rate=0.65, noise=0.45), PAPER_T, n_good, seed=rng)
    n = PAPER_T.size
    bad = {
        "constant": np.full(n, 3.0),
        "all_missing": np.full(n, np.nan),
        "too_few": np.where(np.arange(n) < 5, rng.normal(size=n), np.nan),
        "random_walk": np.cumsum(rng.normal(0.0, 0.3, n)),
        "step": sample_ou_frames(OUKernel(rate=0.65, noise=0.45), PAPER_T, 1, seed=rng)[:, 0]
        + np.where(PAPER_T >= 10.0, 8.0, 0.0),
        "trend": sample_ou_frames(OUKernel(rate=0.65, noise=0.45), PAPER_T, 1, seed=rng)[:, 0]
        + 0.7 * PAPER_T,
    }
    cols = [good[:, i] for i in range(n_good)]
    index = {}
    for name, col in bad.items():
        index[name] = len(cols)
        cols.append(col)
    return np.column_stack(cols), index


EXPECTED_REASON = {
    "constant": "constant",
    "all_missing": "missing",
    "too_few": "observed",
    "random_walk": "non-stationary",
    "step": "non-stationary",
    "trend": "non-stationary",
}


def _check_exclusions(cal: Calibration, index: dict[str, int], n_good: int) -> None:
    for name, i in index.items():
        assert i in cal.excluded, f"{name} sensor not excluded"
        assert EXPECTED_REASON[name] in cal.excluded[i], (name, cal.excluded[i])
        assert i not in cal.included
    assert set(cal.included.tolist()) | set(cal.excluded) == set(range(cal.n_sensors))
    assert not set(cal.included.tolist()) & set(cal.excluded)
    assert set(range(n_good)) <= set(cal.included.tolist())


def test_exclusion_degenerate_sensors_per_sensor() -> None:
    """Per-sensor fits: constant, all-missing and too-few sensors flagged with a reason."""
    y, index = _bad_sensor_frames(12, seed=5)
    keep = ["constant", "all_missing", "too_few"]
    cols = list(range(12)) + [index[k] for k in keep]
    cal = calibrate(y[:, cols], PAPER_T, shared=False, n_terms=1)
    _check_exclusions(cal, {k: 12 + j for j, k in enumerate(keep)}, 12)


def test_exclusion_degenerate_sensors_shared() -> None:
    """Shared fit: constant, all-missing and too-few sensors flagged before fitting."""
    y, index = _bad_sensor_frames(12, seed=5)
    keep = ["constant", "all_missing", "too_few"]
    cols = list(range(12)) + [index[k] for k in keep]
    cal = calibrate(y[:, cols], PAPER_T, shared=True, n_terms=1)
    _check_exclusions(cal, {k: 12 + j for j, k in enumerate(keep)}, 12)


def test_exclusion_nonstationary_shared() -> None:
    """Shared fit over 50 stationary sensors + a random walk, an 8-sd step and a trend."""
    y, index = _bad_sensor_frames(50, seed=5)
    cal = calibrate(y, PAPER_T, shared=True, n_terms=1)
    _check_exclusions(cal, index, 50)
    assert abs(scalar(cal.kernel.rate) / 0.65 - 1) < 0.15


#: detection rate required for unmistakably non-stationary sensors
MIN_POWER = 0.9


def _nonstationary(kind: str, n: int, rng: np.random.Generator) -> FloatArray:
    """n sensors [200, n] of one kind of non-stationary data."""
    t = PAPER_T
    if kind == "random-walk":
        return np.cumsum(rng.normal(0.0, 0.3, (t.size, n)), axis=0)
    rate = 2.0 if kind == "step6-rate2" else 0.65
    y = sample_ou_frames(OUKernel(rate=rate, noise=0.45), t, n, seed=rng)
    if kind.startswith("step"):
        return y + np.where(t >= 10.0, float(kind[4]), 0.0)[:, None]
    return y + 0.7 * t[:, None]  # "trend": 14 marginal sd over the record


@pytest.mark.parametrize(
    "kind",
    [
        pytest.param("step8-rate0.65", id="step-8sd-lambda0.65"),
        pytest.param("trend", id="trend-14sd-lambda0.65"),
        pytest.param(
            "step6-rate2",
            id="step-6sd-lambda2",
        ),
        pytest.param(
            "random-walk",
            id="random-walk",
            marks=pytest.mark.xfail(
                strict=True,
                reason="reported: only 7 % of these 200-frame random walks flagged (their "
                "REML lambda*T is often 2-8, like a slow stationary OU)",
            ),
        ),
    ],
)
def test_nonstationary_detection_rate(kind: str) -> None:
    """Per-sensor fits of 100 non-stationary sensors: >= 90 % flagged as non-stationary.

    "Unmistakable" = under the true stationary kernel the GLS means of the two halves
    differ by z >= 10 (var of a half mean ~ 2 / (2 + lambda T / 2)): 8-sd step at
    lambda = 0.65: z ~ 11.6; trend of 0.7 / s: z ~ 10; 6-sd step at lambda = 2 (40
    correlation times): z ~ 14.  (A 0.3 / s trend, z ~ 4.3, was flagged 89-94 %.)
    Measured (this seed, 2026-12-15): 8-sd step 92 %, trend 95 %, 6-sd step at lambda = 2
    100 %, random walk 7 %.
    """
    rng = np.random.default_rng(21)
    good = sample_ou_frames(OUKernel(rate=0.65, noise=0.45), PAPER_T, 4, seed=rng)
    y = np.column_stack(
        [_nonstationary(kind, 100, rng), good]
    )  # calibrate raises if none is usable
    cal = calibrate(y, PAPER_T, shared=False, n_terms=1)
    flagged = [i for i, why in cal.excluded.items() if "non-stationary" in why and i < 100]
    assert len(flagged) / 100 >= MIN_POWER, len(flagged)


#: false-positive rate allowed for the stationarity checks on stationary data
MAX_FALSE_POSITIVE = 0.02
FPR_CASES = [
    pytest.param(0.65, 0.45, False, id="per-sensor-0.65-0.45"),
    pytest.param(0.65, 0.2, False, id="per-sensor-0.65-0.2"),
    pytest.param(
        0.3,
        0.45,
        False,
        id="per-sensor-0.3-0.45",
    ),
    pytest.param(0.65, 0.45, True, id="shared-0.65-0.45"),
    pytest.param(0.3, 0.45, True, id="shared-0.3-0.45"),
]


@pytest.mark.parametrize(("rate", "noise", "shared"), FPR_CASES)
def test_stationary_false_positive_rate(rate: float, noise: float, shared: bool) -> None:
    """300 stationary sensors (paper settings, 20 s): at most 2 % flagged.

    A stationarity check should rarely fire on stationary data; the z > 5 half-split
    test alone would fire ~1e-6 of the time.  Measured (400 sensors): per-sensor
    0.65/0.45 0.75 %, 0.3/0.45 7.3 %; shared 0 %.
    """
    rng = np.random.default_rng(7)
    y = sample_ou_frames(
        OUKernel(rate=rate, noise=noise), PAPER_T, 300, mean=rng.normal(0, 5, 300), seed=rng
    )
    cal = calibrate(y, PAPER_T, shared=shared, n_terms=1)
    assert len(cal.excluded) / 300 <= MAX_FALSE_POSITIVE, sorted(set(cal.excluded.values()))


def test_two_alike_fast_terms_are_not_too_slow() -> None:
    """A fast stationary sensor fitted with two OU terms of alike rates (their rates are
    not identified apart, so the Wald bound of the slower fails) is kept: its fitted
    correlation time is far shorter than half the record.  Found on the README's own
    example (15 OU sensors, 300 s at 20 Hz, seed 0): sensor 5, 1/lambda = 1.6 s, was
    excluded as "too slow for this record", which made BIC pick ou2 for OU data."""
    from chronoception.worlds import OUWorld

    world = OUWorld(OUKernel(rate=0.65, noise=0.2), n_sensors=15, rate_hz=20.0)
    world.reset(seed=0)
    t, frames = world.advance(300.0)
    cal = calibrate(frames, t, n_terms=2)
    assert not [why for why in cal.excluded.values() if "too slow" in why], cal.excluded
    assert calibrate(frames, t).kernel_family == "ou"


# ---------------------------------------------------------------------------
# 8. JSON round trip and bad input
# ---------------------------------------------------------------------------


def _same_array(a: object, b: object) -> None:
    np.testing.assert_array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


@pytest.mark.parametrize(("shared", "n_terms"), [(False, 1), (True, 1), (True, 2)])
def test_json_round_trip(shared: bool, n_terms: int) -> None:
    """to_json -> from_json keeps kernel, means, inclusion, reasons, stderr and the REML."""
    y, index = _bad_sensor_frames(6, seed=3)
    cols = [*range(6), index["constant"], index["all_missing"]]
    cal = calibrate(y[:, cols], PAPER_T, shared=shared, n_terms=n_terms)
    back = Calibration.from_json(cal.to_json())
    assert back.to_dict() == cal.to_dict()
    assert back.kernel.to_dict() == cal.kernel.to_dict()
    _same_array(back.mean, cal.mean)
    _same_array(back.included, cal.included)
    assert back.excluded == cal.excluded and len(back.excluded) == 2
    assert back.stderr.keys() == cal.stderr.keys()
    for key in cal.stderr:
        _same_array(back.stderr[key], cal.stderr[key])
    assert back.log_likelihood == cal.log_likelihood
    assert back.shared == cal.shared and back.n_sensors == cal.n_sensors == 8
    frames = y[:50, cols] - cal.mean
    spacing = 0.1
    ll_a = log_likelihood(frames[:, cal.included], cal.kernel.select(cal.included), spacing)
    ll_b = log_likelihood(frames[:, back.included], back.kernel.select(back.included), spacing)
    assert ll_a == ll_b


def test_json_round_trip_keeps_intervals() -> None:
    """interval95 survives to_json -> from_json."""
    y = sample_ou_frames(OUKernel(rate=0.65, noise=0.45), PAPER_T, 3, seed=1)
    cal = calibrate(y, PAPER_T, n_terms=1)
    back = Calibration.from_json(cal.to_json())
    assert back.interval95.keys() == cal.interval95.keys()
    for key, (lo, hi) in cal.interval95.items():
        _same_array(back.interval95[key][0], lo)
        _same_array(back.interval95[key][1], hi)


def test_from_json_rejects_garbage() -> None:
    with pytest.raises(ValueError, match="JSON"):
        Calibration.from_json("{not json")
    with pytest.raises(ValueError, match="format"):
        Calibration.from_json('{"format": "something else"}')
    good = calibrate(
        sample_ou_frames(OUKernel(rate=1.0, noise=0.3), PAPER_T, 2, seed=0), PAPER_T, n_terms=1
    ).to_dict()
    del good["kernel"]
    with pytest.raises(ValueError, match="kernel"):
        Calibration.from_dict(good)


def test_a_used_sensor_needs_a_finite_mean() -> None:
    """A NaN or infinite mean of an included sensor is refused (it centred every frame of
    that sensor to NaN: the estimate silently dropped it, or came from the prior alone),
    from a file (NaN is written null) as from code; an excluded sensor's mean may be NaN."""
    kernel = OUKernel(rate=1.0, noise=0.3)
    for mean in (np.nan, [0.0, np.inf]):
        with pytest.raises(ValueError, match=r"included sensor .*finite mean"):
            Calibration.from_kernel(kernel, mean, 2)
    data = Calibration.from_kernel(kernel, [1.0, 2.0]).to_dict()
    data["mean"] = [1.0, None]
    with pytest.raises(ValueError, match="mean of included sensor 1 is nan"):
        Calibration.from_dict(data)
    data["included"], data["excluded"] = [0], {"1": "all missing"}
    assert Calibration.from_dict(data).included.tolist() == [0]
    # a mean of the wrong length said "operands could not be broadcast together ..."
    with pytest.raises(ValueError, match=r"'mean' must be one value or one per sensor \(3\)"):
        Calibration.from_kernel(kernel, [0.0, 1.0], 3)
    data["n_sensors"] = 3
    with pytest.raises(ValueError, match=r"one per sensor \(3\), got shape \(2,\)"):
        Calibration.from_dict(data)


def test_from_kernel_takes_an_integer_number_of_sensors() -> None:
    """1.5 made a calibration of 1 sensor that included sensors 0 and 1."""
    kernel = OUKernel(rate=1.0, noise=0.3)
    for n in (1.5, True, "2"):
        with pytest.raises(TypeError, match="'n_sensors' must be an integer"):
            Calibration.from_kernel(kernel, 0.0, n)  # type: ignore[arg-type]
    assert Calibration.from_kernel(kernel, 0.0, np.int64(2)).included.tolist() == [0, 1]


_GOOD = sample_ou_frames(OUKernel(rate=1.0, noise=0.3), PAPER_T, 2, seed=0)
BAD_INPUTS = [
    pytest.param(np.empty((0, 2)), PAPER_T[:0], ValueError, "frames", id="empty"),
    pytest.param(np.empty((200, 0)), PAPER_T, ValueError, "sensors", id="no-sensors"),
    pytest.param(_GOOD[:1], PAPER_T[:1], ValueError, "frames", id="one-frame"),
    pytest.param(_GOOD[:, :, None], PAPER_T, ValueError, "dimensional", id="3-d"),
    pytest.param(_GOOD, PAPER_T[:-1], ValueError, "timestamps", id="short-timestamps"),
    pytest.param(_GOOD, PAPER_T[:, None], ValueError, "timestamps", id="2-d-timestamps"),
    pytest.param(np.where(_GOOD > 1, np.inf, _GOOD), PAPER_T, ValueError, "inf", id="inf"),
    pytest.param(_GOOD, PAPER_T[::-1].copy(), ValueError, "increasing", id="decreasing"),
    pytest.param(_GOOD, np.r_[PAPER_T[:5], PAPER_T[4:-1]], ValueError, "increasing", id="repeat"),
    pytest.param(_GOOD, np.r_[np.nan, PAPER_T[1:]], ValueError, "finite", id="nan-time"),
    pytest.param([["a", "b"]] * 200, PAPER_T, TypeError, "numeric", id="text-frames"),
    pytest.param(_GOOD + 1j, PAPER_T, TypeError, "numeric", id="complex-frames"),
    pytest.param(_GOOD, ["x"] * 200, TypeError, "numeric", id="text-timestamps"),
    pytest.param(np.full((200, 2), np.nan), PAPER_T, ValueError, "NaN", id="all-nan"),
]


@pytest.mark.parametrize(("frames", "timestamps", "error", "match"), BAD_INPUTS)
def test_calibrate_rejects_bad_input(
    frames: object, timestamps: object, error: type[Exception], match: str
) -> None:
    """Bad input raises ValueError / TypeError with a message naming the problem."""
    with pytest.raises(error, match=match) as info:
        calibrate(frames, timestamps)  # type: ignore[arg-type]
    assert len(str(info.value)) > 10


def test_calibrate_rejects_bad_options() -> None:
    with pytest.raises(ValueError, match="n_terms"):
        calibrate(_GOOD, PAPER_T, n_terms=0)
    with pytest.raises(ValueError, match="n_starts"):
        calibrate(_GOOD, PAPER_T, n_starts=0, n_terms=1)


def test_default_is_the_cli_recipe_and_threads_do_not_change_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """calibrate's default is chronoception calibrate's (kernel chosen by BIC among one and
    two OU terms), and the per-sensor fits give the same bits on one thread or several,
    and with the candidate kernels fitted one after the other instead of at the same time
    (kernel_choice.CONCURRENT_CANDIDATES)."""
    from chronoception.perception import kernel_choice
    from chronoception.perception.kernels import OUSumKernel

    k = OUSumKernel(rates=[0.3, 4.0], scales=[1.0, 0.7], noise=0.1)
    t = np.arange(1200) / 10.0
    y = sample_ou_frames(k, t, 6, seed=3)
    cal = calibrate(y, t, measure_dependence=False)
    assert cal.selection["criterion"] == "BIC"
    assert set(cal.selection["candidates"]) == {"ou", "ou2"}
    assert cal.kernel_family == "ou2"  # two time scales a decade apart: BIC sees both
    one = calibrate(y, t, measure_dependence=False, n_jobs=1).to_dict()
    two = calibrate(y, t, measure_dependence=False, n_jobs=3).to_dict()
    assert one == two == cal.to_dict()
    monkeypatch.setattr(kernel_choice, "CONCURRENT_CANDIDATES", False)
    assert calibrate(y, t, measure_dependence=False).to_dict() == cal.to_dict()
    with pytest.raises(ValueError, match="n_jobs"):
        calibrate(y, t, n_jobs=0)


def test_shared_screen_keeps_sensors_that_belong() -> None:
    """Shared mode on identical OU sensors, fitted with one or two terms: a sensor is
    excluded when its own kernel beats the shared one by a likelihood ratio beyond the
    chi-square quantile at SHARED_LR_ALPHA = 1e-4, so over 6 logs x 15 sensors x 2
    kernels the expected number of false exclusions is about 0.02: none may occur.
    (Screened against the median of the sensors' own two-term fits, and never tested
    again against the fit, log 5 lost 2 of its sensors: likelihood ratios 26.0 and 32.0
    > 25.7; so did the OU world's 60 s logs of seeds 0 and 3, 3 sensors each.)"""
    from chronoception.perception.calibration import Calibrator

    t = np.arange(1200) / 20.0
    for seed in range(6):
        y = sample_ou_frames(OUKernel(rate=0.65, noise=0.2), t, 15, seed=seed)
        for kernel in ("ou", "ou2"):
            est = Calibrator(kernel=kernel, shared=True, measure_dependence=False).fit(y, t)
            assert est.excluded_ == {}, (seed, kernel, est.excluded_)


def test_kernel_choice_compares_the_same_sensors() -> None:
    """BIC is compared on the sensors every candidate kept: a fit that kept fewer
    sensors has a smaller REML magnitude and would otherwise win for that alone."""
    from chronoception.perception.calibration import Calibrator
    from chronoception.perception.kernel_choice import _bics

    t = np.arange(1200) / 20.0
    y = sample_ou_frames(OUKernel(rate=0.65, noise=0.2), t, 15, seed=0)
    one = Calibrator(kernel="ou", shared=True, measure_dependence=False).fit(y, t)
    # the two-term candidate as if its screen had kept only the first 12 sensors
    two = Calibrator(kernel="ou2", shared=True, measure_dependence=False).fit(y[:, :12], t)
    as_fitted = {
        name: -2.0 * e.calibration_.log_likelihood + e.n_parameters_ * math.log(e.n_observations_)
        for name, e in (("ou", one), ("ou2", two))
    }
    assert as_fitted["ou2"] < as_fitted["ou"]  # the wrong verdict the comparison must avoid
    bics, n_common = _bics({"ou": one, "ou2": two})
    assert n_common == 12
    assert bics["ou"] < bics["ou2"]  # OU data: one term
    # the two-term fit was on exactly the common sensors: its BIC is the one as fitted
    assert bics["ou2"] == pytest.approx(as_fitted["ou2"], rel=1e-12)
    # the one-term fit scored on the 12 common sensors at its own (15-sensor) parameters
    n = int((~np.isnan(y[:, :12])).sum())
    ll = float(np.sum(one.sensor_log_likelihood_used_[:12]))
    assert bics["ou"] == pytest.approx(-2.0 * ll + 3 * math.log(n), rel=1e-12)
    cal = calibrate(y, t, shared=True, measure_dependence=False)
    assert cal.kernel_family == "ou" and cal.selection["sensors_compared"] == 15
    assert {c["n_included"] for c in cal.selection["candidates"].values()} == {15}
    # what `chronoception calibrate` prints of it
    from chronoception.cli import _selection_line

    assert _selection_line(cal.selection).startswith("kernel chosen by BIC: ou (ou ")
    assert "all kept" not in _selection_line(cal.selection)
    differ = {**cal.selection, "sensors_compared": 12}
    differ["candidates"] = {**cal.selection["candidates"], "ou2": {"bic": 1.0, "n_included": 12}}
    assert _selection_line(differ).endswith("ou2 1.0; on the 12 sensors all kept)")


def _one_or_two_terms(kernel: str) -> StateSpaceKernel:
    """The truth of the fits' tests: one OU term, or two a decade apart."""
    from chronoception.perception.kernels import OUSumKernel

    if kernel == "ou":
        return OUKernel(rate=0.8, noise=0.3)
    return OUSumKernel(rates=[0.5, 6.0], scales=[1.0, 0.5], noise=0.2)


def test_thinned_log_starts_reach_the_whole_logs_optimum(monkeypatch: pytest.MonkeyPatch) -> None:
    """A long log runs a one-term kernel's optimiser starts on every q-th frame and
    refines the best on the whole log (calibration.COARSE_FRAMES): the same REML
    maximum, to the optimiser's tolerance, as every start run on the whole log."""
    from chronoception.perception import calibration as calibration_module

    kernel = "ou"
    truth = _one_or_two_terms(kernel)
    t = 0.05 * np.arange(5000)
    y = sample_ou_frames(truth, t, 4, mean=2.0, seed=3)
    fits = {}
    for coarse in (2000, 0):
        monkeypatch.setattr(calibration_module, "COARSE_FRAMES", coarse)
        fits[coarse] = calibrate(y, t, kernel=kernel, measure_dependence=False, n_jobs=1)
    thinned, whole = fits[2000], fits[0]
    assert thinned.log_likelihood == pytest.approx(whole.log_likelihood, rel=1e-10, abs=1e-6)
    for a, b in zip(thinned.kernel.term_rates, whole.kernel.term_rates, strict=True):
        np.testing.assert_allclose(np.sort(a), np.sort(b), rtol=1e-3)


def test_two_term_fits_of_a_long_log_run_every_start_on_the_whole_log(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """OU sensors with observation noise (the OU world, 4 x 300 s at 20 Hz) fitted with
    two terms: the default fit is every start run on the whole log.  On the thinned log
    a fast term stands in for the noise, and refining only its best start ended in
    another optimum (here 0.28 lower in REML; on the benchmark's 15 sensors 7 were
    fitted without noise at about twice their rate, and a 10 s interval judged 7.6 %
    short, coverage 0.78)."""
    from chronoception.perception import calibration as calibration_module
    from chronoception.worlds import OUWorld

    world = OUWorld(OUKernel(rate=0.65, noise=0.2), n_sensors=6, rate_hz=20.0)
    runs = []
    for seed in range(4):
        world.reset(seed=seed)
        world.advance(60.0)
        t, frames = world.advance(300.0)
        runs.append((frames, t))
    y, t = concatenate_recordings(runs)
    assert y.shape[0] >= 2 * calibration_module.COARSE_FRAMES  # a log that is thinned
    default = calibrate(y, t, n_terms=2, measure_dependence=False)
    monkeypatch.setattr(calibration_module, "COARSE_FRAMES", 0)
    whole = calibrate(y, t, n_terms=2, measure_dependence=False)
    assert default.log_likelihood == whole.log_likelihood
    np.testing.assert_array_equal(default.kernel.noise, whole.kernel.noise)


@pytest.mark.parametrize("kernel", ["ou", "ou2"])
def test_direct_lbfgsb_loop_is_minimize_bit_for_bit(
    kernel: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The REML fits drive scipy's L-BFGS-B routine directly (reml.DIRECT_LBFGSB): the
    same optimum bit for bit as minimize(method="L-BFGS-B"), also with a parameter held
    by equal bounds (the identifiability check's profile) and with one-sided and no
    bounds; and the same calibration."""
    from chronoception.perception import reml
    from chronoception.perception.reml import RemlObjective, _lbfgsb

    truth = _one_or_two_terms(kernel)
    t = 0.05 * np.arange(3000)
    y = sample_ou_frames(truth, t, 3, mean=2.0, seed=11)
    z = (y - y.mean(axis=0)) / y.std(axis=0)
    objective = RemlObjective(truth, np.ascontiguousarray(z.T), np.diff(t))

    def negative(theta: np.ndarray) -> tuple[float, np.ndarray]:
        values, grads = objective(theta)
        return -float(values.sum()), -grads.sum(axis=0)

    npar = objective.n_parameters
    x0 = np.zeros(npar)
    box = [(-5.0, 5.0)] * npar
    held = list(box)
    held[0] = (0.3, 0.3)
    open_ = [(-5.0, np.inf)] + [(-np.inf, np.inf)] * (npar - 1)
    for bounds, options in (
        (box, {"maxiter": 500, "ftol": 1e-13, "gtol": 1e-7}),
        (held, {"maxiter": 500, "ftol": 1e-13, "gtol": 1e-7}),
        (open_, {}),
        (box, {"maxiter": 3}),
    ):
        ref = minimize(negative, x0, jac=True, method="L-BFGS-B", bounds=bounds, options=options)
        x, fun = _lbfgsb(negative, x0, bounds, **options)
        np.testing.assert_array_equal(x, ref.x)
        assert fun == ref.fun
    direct = calibrate(y, t, kernel=kernel, measure_dependence=False).to_dict()
    monkeypatch.setattr(reml, "DIRECT_LBFGSB", False)
    assert calibrate(y, t, kernel=kernel, measure_dependence=False).to_dict() == direct


def test_calibration_does_not_import_scipy_stats_or_signal() -> None:
    """``chronoception calibrate`` starts without scipy.stats and scipy.signal (about
    0.5 s of imports at the start of every calibration, where one core does all):
    the shared mode and the scan-change path as before its one-FFT shortcut import them
    where they need them."""
    import subprocess
    import sys

    code = (
        "import sys, chronoception.cli, chronoception.io, chronoception.perception; "
        "import chronoception.perception.scan_change; "
        "print(sorted(m for m in ('scipy.stats', 'scipy.signal') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"

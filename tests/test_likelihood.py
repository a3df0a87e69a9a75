"""The exact O(N) likelihood core against independent references.

References (none shares code with the Kalman core):

* dense Cholesky of the N x N covariance (:mod:`chronoception.testing`);
* celerite2 (Foreman-Mackey et al. 2017), a semi-separable O(N) solver;
* the closed-form noise-free AR(1) chain and its sufficient statistics;
* the dense Fisher information ``1/2 tr(K^-1 dK K^-1 dK)`` and dense REML.

Tolerances.  A log-likelihood is a difference ``-1/2 (log|K| + y'K^-1y + n log 2pi)``
of terms that can be much larger than the value (it can even cross zero), and
float64 rounding is relative to those terms.  So "1e-9 relative" is measured
against ``magnitude / 2 = (|log|K|| + y'K^-1 y + n log 2pi) / 2`` (which is >= the
value's own size).  Measured worst agreement over the ranges below: about 6e-13
(dense Cholesky, the least accurate of the three, at lambda*Delta = 1e-4); the
Kalman core and celerite2 agree to ~1e-15.  1e-9 therefore leaves three orders
of magnitude of head-room and is never the reason a test passes.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import celerite2
import numpy as np
import pytest
from celerite2 import terms
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits

from chronoception.perception import kalman, kalman_reml
from chronoception.perception.kernels import OUKernel, OUSumKernel, StateSpaceKernel
from chronoception.perception.likelihood import log_likelihood
from chronoception.testing import (
    ar1_fisher_spacing,
    ar1_loglik,
    ar1_loglik_from_statistics,
    ar1_loglik_terms,
    ar1_sufficient_statistics,
    dense_covariance,
    dense_fisher_spacing,
    dense_gls_mean,
    dense_loglik,
    dense_loglik_magnitude,
    dense_reml,
    sensor_parameters,
)
from chronoception.worlds.synthetic import sample_ou_frames

FloatArray = NDArray[np.float64]

RTOL = 1e-9
EPS = float(np.finfo(np.float64).eps)

SETTINGS = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(autouse=True, scope="module")
def _single_blas_thread() -> Iterator[None]:
    """One BLAS thread: on a loaded 2-core machine threaded OpenBLAS burns ~30x the CPU."""
    with threadpool_limits(1):
        yield


# ---------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    """A float log-uniform on [lo, hi] (hypothesis shrinks the exponent)."""
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


lam_delta_st = log_uniform(1e-4, 10.0)  # lambda * Delta, the only identified combination
rate_st = log_uniform(0.1, 10.0)
sigma_st = st.one_of(st.just(0.0), st.floats(0.0, 3.0))
scale_st = st.floats(0.3, 3.0)
missing_st = st.one_of(st.just(0.0), st.floats(0.01, 0.5))
seed_st = st.integers(0, 2**32 - 1)


def punch_holes(y: FloatArray, fraction: float, seed: int) -> FloatArray:
    """Set a random ``fraction`` of frames to NaN, keeping >= 1 observed frame per sensor."""
    if fraction == 0.0:
        return y
    rng = np.random.default_rng(seed + 1)
    out = y.copy()
    out[rng.random(out.shape) < fraction] = np.nan
    keep = rng.integers(0, out.shape[0], out.shape[1])
    out[keep, np.arange(out.shape[1])] = y[keep, np.arange(out.shape[1])]
    return out


def draw(kernel: StateSpaceKernel, n: int, m: int, spacing: float, seed: int) -> FloatArray:
    """Exact zero-mean OU frames [n, m] at times k * spacing."""
    return sample_ou_frames(kernel, np.arange(n) * spacing, m, seed=seed)


def celerite2_loglik(y: FloatArray, kernel: StateSpaceKernel, spacing: float) -> FloatArray:
    """Per-sensor log-likelihood [M] by celerite2, evaluated on the observed frames only.

    celerite2.terms.RealTerm(a, c) is k(tau) = a exp(-c tau), so a = scale^2, c = rate,
    and the white noise enters as ``diag = noise^2``.
    """
    m = y.shape[1]
    out = np.empty(m)
    for i in range(m):
        rates, scales, noise = sensor_parameters(kernel, i, m)
        term: terms.Term = terms.RealTerm(a=scales[0] ** 2, c=rates[0])
        for r, s in zip(rates[1:], scales[1:], strict=True):
            term = term + terms.RealTerm(a=s**2, c=r)
        obs = ~np.isnan(y[:, i])
        t = np.flatnonzero(obs) * spacing
        gp = celerite2.GaussianProcess(term, mean=0.0)
        gp.compute(t, diag=np.full(t.size, noise**2))
        out[i] = gp.log_likelihood(y[obs, i])
    return out


def assert_close(actual: ArrayLike, expected: ArrayLike, magnitude: ArrayLike) -> None:
    """|actual - expected| <= RTOL * magnitude / 2, elementwise (see the module docstring)."""
    got = np.asarray(actual)
    want = np.asarray(expected)
    assert got.shape == want.shape
    assert np.all(np.isfinite(got))
    if got.size == 0:
        return
    err = np.abs(got - want)
    bound = RTOL * np.asarray(magnitude) / 2.0
    if not np.all(err <= bound):
        worst = float(np.max(err / np.maximum(bound, np.finfo(float).tiny)))
        raise AssertionError(
            f"error {err.max():.3g} exceeds {RTOL:g} * magnitude/2 by {worst:.3g}x"
        )


# ---------------------------------------------------------------------------
# the references themselves
# ---------------------------------------------------------------------------


def test_dense_covariance_matches_kernel_to_dense() -> None:
    """The test module's dense covariance equals the kernel's own ``to_dense``."""
    t = np.sort(np.random.default_rng(0).uniform(0, 5, 40))
    k = OUSumKernel(rates=[0.7, 5.0], scales=[1.2, 0.4], noise=0.3)
    np.testing.assert_allclose(
        dense_covariance(t, [0.7, 5.0], [1.2, 0.4], 0.3), k.to_dense(t), rtol=1e-15, atol=0
    )
    kp = OUKernel(rate=np.array([0.5, 2.0]), noise=np.array([0.1, 0.0]), scale=np.array([1, 3]))
    dense = kp.to_dense(t)
    assert dense.shape == (2, 40, 40)
    np.testing.assert_allclose(dense[1], dense_covariance(t, [2.0], [3.0], 0.0), rtol=1e-15)


def test_ar1_closed_form_matches_dense() -> None:
    """The noise-free AR(1) chain equals the dense Gaussian density (with gaps)."""
    k = OUKernel(rate=0.8, noise=0.0, scale=1.7)
    y = punch_holes(draw(k, 300, 1, 0.05, 3), 0.3, 3)
    mag = dense_loglik_magnitude(y, k, 0.05)
    assert_close(np.array([ar1_loglik(y[:, 0], 0.8, 1.7, 0.05)]), dense_loglik(y, k, 0.05), mag)


# ---------------------------------------------------------------------------
# 1. log_likelihood vs dense Cholesky and celerite2
# ---------------------------------------------------------------------------


@SETTINGS
@given(
    n=st.integers(2, 2000),
    m=st.integers(1, 2),
    lam_delta=lam_delta_st,
    rate=rate_st,
    sigma=sigma_st,
    scale=scale_st,
    missing=missing_st,
    seed=seed_st,
)
def test_shared_kernel_matches_dense_and_celerite2(
    n: int,
    m: int,
    lam_delta: float,
    rate: float,
    sigma: float,
    scale: float,
    missing: float,
    seed: int,
) -> None:
    """Shared OU kernel, N <= 2000, lambda*Delta in [1e-4, 10], sigma in [0, 3], +-gaps.

    Exercises the shared complete-data path (no NaN) and the per-sensor NaN path.
    """
    spacing = lam_delta / rate
    k = OUKernel(rate=rate, noise=sigma, scale=scale)
    y = punch_holes(draw(k, n, m, spacing, seed), missing, seed)
    ours = log_likelihood(y, k, spacing, per_sensor=True)
    mag = dense_loglik_magnitude(y, k, spacing)
    assert_close(ours, dense_loglik(y, k, spacing), mag)
    assert_close(ours, celerite2_loglik(y, k, spacing), mag)
    total = log_likelihood(y, k, spacing)
    assert isinstance(total, float)
    assert total == pytest.approx(float(np.sum(ours)), rel=1e-14, abs=1e-14 * float(mag.sum()))


@SETTINGS
@given(
    n=st.integers(2, 600),
    m=st.integers(2, 4),
    lam_delta=st.lists(lam_delta_st, min_size=4, max_size=4),
    sigma=st.lists(sigma_st, min_size=4, max_size=4),
    scale=st.lists(scale_st, min_size=4, max_size=4),
    missing=missing_st,
    seed=seed_st,
)
def test_per_sensor_kernels_match_dense_and_celerite2(
    n: int,
    m: int,
    lam_delta: list[float],
    sigma: list[float],
    scale: list[float],
    missing: float,
    seed: int,
) -> None:
    """Per-sensor kernels (parameter arrays [M]) on the complete and the NaN paths."""
    spacing = 0.1
    k = OUKernel(
        rate=np.array(lam_delta[:m]) / spacing, noise=np.array(sigma[:m]), scale=np.array(scale[:m])
    )
    y = punch_holes(draw(k, n, m, spacing, seed), missing, seed)
    ours = log_likelihood(y, k, spacing, per_sensor=True)
    assert ours.shape == (m,)
    mag = dense_loglik_magnitude(y, k, spacing)
    assert_close(ours, dense_loglik(y, k, spacing), mag)
    assert_close(ours, celerite2_loglik(y, k, spacing), mag)


@SETTINGS
@given(
    n=st.integers(2, 300),
    m=st.integers(1, 3),
    t_count=st.integers(1, 5),
    shared=st.booleans(),
    missing=missing_st,
    seed=seed_st,
)
def test_several_spacings_at_once(
    n: int, m: int, t_count: int, shared: bool, missing: float, seed: int
) -> None:
    """Candidate spacings [T] in one call: shape [T] (summed) and [T, M] (per sensor)."""
    rng = np.random.default_rng(seed)
    if shared:
        k = OUKernel(rate=1.3, noise=0.4, scale=0.9)
    else:
        k = OUKernel(
            rate=rng.uniform(0.2, 3, m), noise=rng.uniform(0, 1, m), scale=rng.uniform(0.5, 2, m)
        )
    y = punch_holes(draw(k, n, m, 0.1, seed), missing, seed)
    spacings = 10.0 ** rng.uniform(-4, 1, t_count)
    per = log_likelihood(y, k, spacings, per_sensor=True)
    total = log_likelihood(y, k, spacings)
    assert isinstance(per, np.ndarray) and per.shape == (t_count, m)
    assert isinstance(total, np.ndarray) and total.shape == (t_count,)
    mag = dense_loglik_magnitude(y, k, spacings)
    assert_close(per, dense_loglik(y, k, spacings), mag)
    assert_close(total, per.sum(axis=1), mag.sum(axis=1))
    for j, d in enumerate(spacings):  # vectorised == one spacing at a time
        one = log_likelihood(y, k, float(d), per_sensor=True)
        assert_close(per[j], one, mag[j])


@SETTINGS
@given(
    n=st.integers(2, 1000),
    m=st.integers(1, 2),
    lam_delta=st.tuples(lam_delta_st, lam_delta_st),
    sigma=sigma_st,
    scales=st.tuples(scale_st, scale_st),
    missing=missing_st,
    per_sensor_kernel=st.booleans(),
    seed=seed_st,
)
def test_sum_of_two_ou_terms_matches_dense_and_celerite2(
    n: int,
    m: int,
    lam_delta: tuple[float, float],
    sigma: float,
    scales: tuple[float, float],
    missing: float,
    per_sensor_kernel: bool,
    seed: int,
) -> None:
    """OUSumKernel with J = 2 (2-dim state, Joseph-form update) vs dense and celerite2."""
    spacing = 0.05
    rates: list[float | FloatArray] = [lam_delta[0] / spacing, lam_delta[1] / spacing]
    amps: list[float | FloatArray] = [scales[0], scales[1]]
    noise: float | FloatArray = sigma
    if per_sensor_kernel:  # sensor i gets its rates multiplied by (1 + i)
        factor = 1.0 + np.arange(m)
        rates = [r * factor for r in rates]
        amps = [a * np.ones(m) for a in amps]
        noise = sigma * np.ones(m)
    k = OUSumKernel(rates=rates, scales=amps, noise=noise)
    y = punch_holes(draw(k, n, m, spacing, seed), missing, seed)
    ours = log_likelihood(y, k, spacing, per_sensor=True)
    mag = dense_loglik_magnitude(y, k, spacing)
    assert_close(ours, dense_loglik(y, k, spacing), mag)
    assert_close(ours, celerite2_loglik(y, k, spacing), mag)


def test_sum_kernel_with_one_term_equals_ou_kernel() -> None:
    """A one-term OUSumKernel (general J-state code) equals OUKernel (scalar code)."""
    k1 = OUKernel(rate=0.7, noise=0.3, scale=1.1)
    ks = OUSumKernel(rates=[0.7], scales=[1.1], noise=0.3)
    y = punch_holes(draw(k1, 500, 3, 0.1, 9), 0.2, 9)
    spacings = np.array([0.01, 0.1, 1.0])
    mag = dense_loglik_magnitude(y, k1, spacings)
    assert_close(
        log_likelihood(y, ks, spacings, per_sensor=True),
        log_likelihood(y, k1, spacings, per_sensor=True),
        mag,
    )


def test_all_missing_sensor_contributes_zero() -> None:
    """A sensor with no observed frame has marginal likelihood 1 (log 0)."""
    k = OUKernel(rate=1.0, noise=0.2)
    y = draw(k, 50, 3, 0.1, 1)
    y[:, 1] = np.nan
    per = log_likelihood(y, k, 0.1, per_sensor=True)
    assert per[1] == 0.0
    assert_close(
        per[[0, 2]],
        dense_loglik(y[:, [0, 2]], k, 0.1),
        dense_loglik_magnitude(y[:, [0, 2]], k, 0.1),
    )


# ---------------------------------------------------------------------------
# sigma = 0: the closed-form AR(1) chain, also where dense Cholesky breaks down
# ---------------------------------------------------------------------------


def _noise_free_check(y: FloatArray, lam_delta: float, scale: float) -> None:
    """log_likelihood with sigma = 0 (shared and per-sensor kernels) == the AR(1) chain."""
    rate = 1.0
    m = y.shape[1]
    k = OUKernel(rate=rate, noise=0.0, scale=scale)
    kp = OUKernel(rate=np.full(m, rate), noise=np.zeros(m), scale=np.full(m, scale))
    expected = np.empty(m)
    mag = np.empty(m)
    for i in range(m):
        logdet, quad, nobs = ar1_loglik_terms(y[:, i], rate, scale, lam_delta)
        expected[i] = -0.5 * (logdet + quad + nobs * math.log(2 * math.pi))
        mag[i] = abs(logdet) + quad + nobs * math.log(2 * math.pi)
    assert_close(log_likelihood(y, k, lam_delta, per_sensor=True), expected, mag)
    assert_close(log_likelihood(y, kp, lam_delta, per_sensor=True), expected, mag)


@SETTINGS
@given(
    n=st.integers(3, 2000),
    lam_delta=log_uniform(1e-15, 10.0),
    scale=scale_st,
    missing=st.floats(0.01, 0.5),
    seed=seed_st,
)
def test_noise_free_with_gaps_matches_ar1_chain(
    n: int, lam_delta: float, scale: float, missing: float, seed: int
) -> None:
    """sigma = 0 with NaN gaps (Kalman path) for lambda*Delta down to 1e-15.

    There K is numerically singular (at N = 2000, lambda*Delta = 1e-15 scipy's Cholesky
    fails), so the reference is the exact AR(1) chain; the filter must stay finite and
    agree to 1e-9 of the magnitude of the terms.
    """
    k = OUKernel(rate=1.0, noise=0.0, scale=scale)
    y = punch_holes(draw(k, n, 2, lam_delta, seed), missing, seed)
    y[n // 2, 0] = np.nan  # at least one gap: this is the Kalman (NaN) path
    _noise_free_check(y, lam_delta, scale)


@SETTINGS
@given(
    n=st.integers(2, 2000),
    lam_delta=log_uniform(1e-15, 10.0),
    scale=scale_st,
    seed=seed_st,
)
@example(n=2000, lam_delta=1e-13, scale=1.0, seed=0)  # fails deterministically until fixed
def test_noise_free_complete_matches_ar1_chain(
    n: int, lam_delta: float, scale: float, seed: int
) -> None:
    """sigma = 0, complete frames (the sufficient-statistics fast path), lambda*Delta to 1e-15."""
    k = OUKernel(rate=1.0, noise=0.0, scale=scale)
    _noise_free_check(draw(k, n, 2, lam_delta, seed), lam_delta, scale)


@FAST
@given(
    n=st.integers(2, 2000),
    scale=scale_st,
    rate=rate_st,
    spacings=st.lists(log_uniform(1e-15, 10.0), min_size=1, max_size=8),
    seed=seed_st,
)
def test_noise_free_sufficient_statistics(
    n: int, scale: float, rate: float, spacings: list[float], seed: int
) -> None:
    """sigma = 0, complete frames: five statistics give every candidate spacing in O(1).

    The reference statistics avoid the cancellation of the classical
    (sum y^2, sum y_k y_k+1) form (see ``ar1_sufficient_statistics``), so the closed form
    equals the AR(1) chain to 1e-9 for lambda*Delta down to 1e-15.  ``log_likelihood``
    is checked against it for lambda*Delta in [1e-4, 10] here.
    """
    deltas = np.array(spacings) / rate
    k = OUKernel(rate=rate, noise=0.0, scale=scale)
    y = draw(k, n, 1, float(deltas[0]), seed)
    closed = ar1_loglik_from_statistics(ar1_sufficient_statistics(y[:, 0]), rate, scale, deltas)
    chain = np.empty(deltas.size)
    mag = np.empty(deltas.size)
    for j, d in enumerate(deltas):
        logdet, quad, nobs = ar1_loglik_terms(y[:, 0], rate, scale, float(d))
        chain[j] = -0.5 * (logdet + quad + nobs * math.log(2 * math.pi))
        mag[j] = abs(logdet) + quad + nobs * math.log(2 * math.pi)
    assert_close(closed, chain, mag)
    usual = rate * deltas >= 1e-4
    ours = log_likelihood(y, k, deltas)
    assert isinstance(ours, np.ndarray)
    assert_close(ours[usual], chain[usual], mag[usual])


# ---------------------------------------------------------------------------
# pure-numpy reference vs compiled path
# ---------------------------------------------------------------------------


@FAST
@given(
    n=st.integers(2, 400),
    m=st.integers(1, 4),
    t_count=st.integers(1, 4),
    missing=missing_st,
    shared=st.booleans(),
    seed=seed_st,
)
def test_numpy_reference_matches_compiled(
    n: int, m: int, t_count: int, missing: float, shared: bool, seed: int
) -> None:
    """``kalman_loglik_numpy`` [T, M] equals the compiled paths (shared, per-sensor, NaN)."""
    rng = np.random.default_rng(seed)
    if shared:
        k = OUKernel(rate=0.9, noise=float(rng.choice([0.0, 0.5])), scale=1.4)
    else:
        k = OUKernel(
            rate=rng.uniform(0.1, 5, m),
            noise=rng.uniform(0, 2, m) * (rng.random(m) < 0.7),
            scale=rng.uniform(0.3, 3, m),
        )
    y = punch_holes(draw(k, n, m, 0.1, seed), missing, seed)
    spacings = 10.0 ** rng.uniform(-4, 1, t_count)
    rates, scales, noise = k.arrays(m)
    ref = kalman.kalman_loglik_numpy(y, rates[0], scales[0] ** 2, noise**2, spacings)
    ours = log_likelihood(y, k, spacings, per_sensor=True)
    assert_close(ours, ref, dense_loglik_magnitude(y, k, spacings))


# ---------------------------------------------------------------------------
# 2. reml_value_grad vs dense REML and finite differences
# ---------------------------------------------------------------------------


def _kernel_from_log(theta: FloatArray) -> OUSumKernel:
    return OUSumKernel(
        rates=list(np.exp(theta[0:-1:2])),
        scales=list(np.exp(theta[1:-1:2])),
        noise=float(np.exp(theta[-1])),
    )


def _reml_kalman(
    y: FloatArray, t: FloatArray, theta: FloatArray
) -> tuple[float, FloatArray, float, float, int]:
    grad = np.empty(theta.size)
    val, mu, cc, nobs = kalman_reml.reml_value_grad(
        y,
        np.ascontiguousarray(np.diff(t)),
        np.exp(theta[0:-1:2]),
        np.exp(theta[1:-1:2]),
        float(np.exp(theta[-1])),
        grad,
    )
    return val, grad, mu, cc, nobs


@SETTINGS
@given(
    n=st.integers(3, 400),
    n_terms=st.sampled_from([1, 2]),
    log_rates=st.lists(st.floats(math.log(0.1), math.log(20.0)), min_size=2, max_size=2),
    log_scales=st.lists(st.floats(math.log(0.3), math.log(3.0)), min_size=2, max_size=2),
    log_noise=st.floats(math.log(0.01), math.log(2.0)),
    mean=st.floats(-10, 10),
    missing=missing_st,
    seed=seed_st,
)
def test_reml_value_and_gradient(
    n: int,
    n_terms: int,
    log_rates: list[float],
    log_scales: list[float],
    log_noise: float,
    mean: float,
    missing: float,
    seed: int,
) -> None:
    """REML with unknown mean, uneven timestamps, NaN gaps, J = 1 and 2.

    Value and GLS mean/variance vs the dense formulas to 1e-9 (relative to the sum of
    the magnitudes of the terms).  Gradient wrt (log lambda_j, log a_j, log sigma) vs a
    5-point central difference of the *dense* REML with h = 1e-3: truncation error
    h^4 f^(5) / 30 ~ 3e-14 f^(5), rounding ~ 1.5 eps |f| / h ~ 3e-13 |f|; tolerance
    1e-7 * (|grad| + |f|) covers both by > 100x.
    """
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.exponential(0.1, n))  # uneven timestamps
    theta = np.empty(2 * n_terms + 1)
    theta[0:-1:2] = log_rates[:n_terms]
    theta[1:-1:2] = log_scales[:n_terms]
    theta[-1] = log_noise
    k = _kernel_from_log(theta)
    y = sample_ou_frames(k, t, 1, mean=mean, seed=seed)[:, 0]
    y = punch_holes(y[:, None], missing, seed)[:, 0]
    if np.sum(~np.isnan(y)) < 2:
        y[:2] = 0.5
    val, grad, mu, cc, nobs = _reml_kalman(y, t, theta)
    ref = dense_reml(y, t, k)
    mu_ref, var_ref = dense_gls_mean(y, t, k)
    obs = ~np.isnan(y)
    assert nobs == int(obs.sum())
    kd = dense_covariance(t[obs], np.exp(theta[0:-1:2]), np.exp(theta[1:-1:2]), math.exp(log_noise))
    sign, logdet = np.linalg.slogdet(kd)
    assert sign > 0
    quad = float(y[obs] @ np.linalg.solve(kd, y[obs]))
    mag = abs(logdet) + quad + abs(math.log(cc)) + nobs * math.log(2 * math.pi)
    assert abs(val - ref) <= RTOL * mag / 2
    assert abs(mu - mu_ref) <= 1e-9 * (abs(mu_ref) + math.sqrt(var_ref))
    assert abs(1.0 / cc - var_ref) <= 1e-9 * var_ref

    h = 1e-3
    fd = np.empty_like(theta)
    for p in range(theta.size):
        e = np.zeros_like(theta)
        e[p] = h

        def f(s: float, e: FloatArray = e) -> float:
            return dense_reml(y, t, _kernel_from_log(theta + s * e))

        fd[p] = (-f(2) + 8 * f(1) - 8 * f(-1) + f(-2)) / (12 * h)
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-7 * (np.max(np.abs(grad)) + mag))


def test_reml_matches_contrast_likelihood_definition() -> None:
    """The REML formula is the likelihood of mean-free contrasts L'y (L'1 = 0, L'L = I):
    l_R = log N(L'y; 0, L'KL) - 1/2 log n (as log|L'KL| = log|K| + log C - log n).  Checks the dense reference against the
    textbook definition (Harville 1977), independently of the B^2/C algebra."""
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.exponential(0.2, 120))
    k = OUSumKernel(rates=[0.5, 4.0], scales=[1.0, 0.6], noise=0.2)
    y = sample_ou_frames(k, t, 1, mean=7.0, seed=4)[:, 0]
    n = y.size
    q, _ = np.linalg.qr(np.column_stack([np.ones(n), rng.standard_normal((n, n - 1))]))
    contrasts = q[:, 1:]  # orthonormal, orthogonal to 1
    kd = k.to_dense(t)
    kc = contrasts.T @ kd @ contrasts
    z = contrasts.T @ y
    _, logdet = np.linalg.slogdet(kc)
    contrast_ll = -0.5 * (logdet + z @ np.linalg.solve(kc, z) + (n - 1) * math.log(2 * math.pi))
    assert dense_reml(y, t, k) == pytest.approx(contrast_ll - 0.5 * math.log(n), rel=1e-10)
    val, _, _, _, _ = _reml_kalman(y, t, np.log([0.5, 1.0, 4.0, 0.6, 0.2]))
    assert val == pytest.approx(contrast_ll - 0.5 * math.log(n), rel=1e-10)


# ---------------------------------------------------------------------------
# 3. fisher_spacing vs the dense trace formula
# ---------------------------------------------------------------------------


@SETTINGS
@given(
    n=st.integers(2, 400),
    n_terms=st.sampled_from([1, 2]),
    lam_delta=lam_delta_st,
    ratio=log_uniform(1.5, 20.0),
    sigma=sigma_st,
    missing=missing_st,
    first_missing=st.booleans(),
    seed=seed_st,
)
def test_fisher_spacing_matches_dense_trace(
    n: int,
    n_terms: int,
    lam_delta: float,
    ratio: float,
    sigma: float,
    missing: float,
    first_missing: bool,
    seed: int,
) -> None:
    """I(Delta) = 1/2 tr(K^-1 dK K^-1 dK), J = 1, 2, with and without missing frames.

    Measured agreement ~1e-13; tolerance 1e-8 relative (the brief's), as I >= 0 is a
    sum of non-negative terms there is no cancellation to account for.
    """
    spacing = 0.1
    rates = np.array([lam_delta / spacing, ratio * lam_delta / spacing])[:n_terms]
    scales = np.array([1.0, 0.6])[:n_terms]
    k = OUSumKernel(rates=list(rates), scales=list(scales), noise=sigma)
    observed = np.random.default_rng(seed).random(n) >= missing
    observed[0] = not first_missing
    if observed.sum() == 0:
        observed[-1] = True
    try:
        ref = dense_fisher_spacing(observed, k, spacing)
    except np.linalg.LinAlgError:  # sigma = 0, K numerically singular: no dense reference
        return
    ours = kalman.fisher_spacing(observed, rates, scales, sigma, spacing)
    assert ours == pytest.approx(ref, rel=1e-8)


@FAST
@given(n=st.integers(2, 5000), lam_delta=log_uniform(1e-6, 10.0), scale=scale_st)
def test_fisher_spacing_noise_free_closed_form(n: int, lam_delta: float, scale: float) -> None:
    """sigma = 0, J = 1, complete: I = (N-1) lambda^2 phi^2 (1 + phi^2) / (1 - phi^2)^2."""
    rate = 2.0
    spacing = lam_delta / rate
    ours = kalman.fisher_spacing(
        np.ones(n, dtype=bool), np.array([rate]), np.array([scale]), 0.0, spacing
    )
    assert ours == pytest.approx(ar1_fisher_spacing(n, rate, spacing), rel=1e-8)


def test_fisher_spacing_dense_reference_closed_form() -> None:
    """The dense trace formula itself reproduces the AR(1) closed form."""
    k = OUKernel(rate=2.0, noise=0.0, scale=1.3)
    for delta in (0.001, 0.05, 1.0):
        ref = dense_fisher_spacing(np.ones(200, dtype=bool), k, delta)
        assert ref == pytest.approx(ar1_fisher_spacing(200, 2.0, delta), rel=1e-9)

"""The compiled fast paths agree with the general recursions they specialise."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chronoception.perception import kalman, kalman_reml, kalman_reml_fast


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(10, 400),
    rate=st.floats(0.05, 5.0),
    scale=st.floats(0.2, 3.0),
    noise=st.floats(1e-3, 2.0),
    gaps=st.booleans(),
)
def test_scalar_reml_equals_general(
    seed: int, n: int, rate: float, scale: float, noise: float, gaps: bool
) -> None:
    """reml_ou_value_grad (scalar state, the calibration hot path) == reml_value_grad (J = 1)."""
    rng = np.random.default_rng(seed)
    y = rng.standard_normal(n) * scale + 0.3
    dts = rng.uniform(0.02, 0.2, n - 1)
    if gaps:
        y[rng.random(n) < 0.2] = np.nan
        y[0] = 0.1
    g1, g2 = np.empty(3), np.empty(3)
    a = kalman_reml.reml_value_grad(y, dts, np.array([rate]), np.array([scale]), noise, g1)
    b = kalman_reml_fast.reml_ou_value_grad(y, dts, rate, scale, noise, g2)
    assert b[0] == pytest.approx(a[0], rel=1e-11, abs=1e-9)
    assert b[1] == pytest.approx(a[1], rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(g2, g1, rtol=1e-8, atol=1e-8)


def test_loglik_paths_agree() -> None:
    """Complete-data per-sensor loop (sensors inner, steady state) == the NaN-aware loop."""
    rng = np.random.default_rng(1)
    y = rng.standard_normal((80, 7))
    rate = rng.uniform(0.2, 2.0, 7)
    scale2 = rng.uniform(0.5, 2.0, 7)
    noise2 = rng.uniform(0.0, 0.5, 7)
    spacing = np.geomspace(1e-3, 3.0, 25)
    a, b = np.empty((25, 7)), np.empty((25, 7))
    kalman._ou_loglik_per_sensor(np.ascontiguousarray(y.T), rate, scale2, noise2, spacing, a)
    kalman._ou_loglik_per_sensor_complete(y, rate, scale2, noise2, spacing, b)
    np.testing.assert_allclose(b, a, rtol=1e-11)
    c = np.empty((25, 7))
    kalman._ou_loglik_shared(y, 0.7, 1.3, 0.2, spacing, c)
    kalman._ou_loglik_per_sensor(
        np.ascontiguousarray(y.T), np.full(7, 0.7), np.full(7, 1.3), np.full(7, 0.2), spacing, a
    )
    np.testing.assert_allclose(c, a, rtol=1e-11)


def test_fisher_batch_equals_loop() -> None:
    rng = np.random.default_rng(2)
    obs = rng.random((5, 50)) > 0.1
    rates = rng.uniform(0.2, 2.0, (2, 5))
    scales = rng.uniform(0.3, 1.5, (2, 5))
    noise = rng.uniform(0.05, 0.5, 5)
    out = np.empty(5)
    kalman.fisher_spacing_batch(obs, rates, scales, noise, 0.1, out)
    ref = [
        kalman.fisher_spacing(obs[i], rates[:, i].copy(), scales[:, i].copy(), noise[i], 0.1)
        for i in range(5)
    ]
    np.testing.assert_allclose(out, ref, rtol=1e-13)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(70, 1500),
    n_terms=st.sampled_from([1, 2, 3]),
    missing=st.sampled_from([0.0, 0.003, 0.05]),
    jitter=st.booleans(),
)
def test_steady_state_reml_equals_plain_recursion(
    seed: int, n: int, n_terms: int, missing: float, jitter: bool
) -> None:
    """The steady-state shortcut (frozen gains on evenly spaced frames) == the plain
    recursion: REML, gradient and GLS mean to 1e-11 relative; timestamps with rounding
    jitter (t = k / 30), missing frames; and to the bit where no gap repeats."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0 if jitter else np.arange(n) * 0.05
    dts = np.diff(t)
    yT = rng.standard_normal((4, n)) + 0.5
    yT[rng.random((4, n)) < missing] = np.nan
    yT[:, 0] = 0.2
    npar = 2 * n_terms + 1
    log_params = np.log(rng.uniform(0.05, 20.0, (4, npar)))
    out = [(np.empty(4), np.empty((4, npar)), np.empty(4)) for _ in range(2)]
    kalman_reml_fast.reml_batch(yT, dts, log_params, *out[0], True)
    kalman_reml_fast.reml_batch(yT, dts, log_params, *out[1], False)
    (v1, g1, m1), (v2, g2, m2) = out
    np.testing.assert_allclose(v1, v2, rtol=1e-11)
    np.testing.assert_allclose(g1, g2, rtol=0, atol=1e-11 * (np.abs(g2).max() + np.abs(v2).max()))
    np.testing.assert_allclose(m1, m2, rtol=1e-11, atol=1e-11)
    irregular = rng.uniform(0.02, 0.2, n - 1)
    kalman_reml_fast.reml_batch(yT, irregular, log_params, *out[0], True)
    kalman_reml_fast.reml_batch(yT, irregular, log_params, *out[1], False)
    for a, b in zip(out[0], out[1], strict=True):
        assert np.array_equal(a, b)

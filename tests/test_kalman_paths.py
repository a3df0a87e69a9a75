"""The compiled fast paths agree with the general recursions they specialise."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chronoception.perception import kalman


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
    a = kalman.reml_value_grad(y, dts, np.array([rate]), np.array([scale]), noise, g1)
    b = kalman.reml_ou_value_grad(y, dts, rate, scale, noise, g2)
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

"""Identifiable combinations of the fit: the pure functions, and a synthetic check that
the effective evidence (N - 1) M is recovered while M and N alone are not."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from chronoception.analysis.identifiable import (
    effective_evidence,
    percentile_interval,
    perceptual_cv,
    pooled_curve_se,
    profile_set,
    weber_fraction,
    width_fraction,
)
from chronoception.engines.fit import (
    CONFOUNDING,
    IDENTIFIABLE,
    Behaviour,
    FitSettings,
    combination_values,
    fit_counts,
)

MICE_X = np.array([0.6, 1.0, 1.2, 1.35, 1.65, 1.8, 2.0, 2.4])


def test_effective_evidence_and_the_cv_it_implies() -> None:
    np.testing.assert_array_equal(effective_evidence([3, 8], [20, 60]), [57.0, 472.0])
    np.testing.assert_allclose(perceptual_cv([2.0, 200.0]), [1.0, 0.1])
    with pytest.raises(ValueError, match="frames >= 2"):
        effective_evidence([3], [1])
    with pytest.raises(ValueError, match="> 0"):
        perceptual_cv([0.0])


def test_weber_fraction_of_gaussian_perception() -> None:
    # perceived durations with a known CV of 0.15 at every interval: the estimate is
    # within a few standard errors (SE of a sample CV ~ cv / sqrt(2 n), n = 4000)
    rng = np.random.default_rng(5)
    x = np.array([0.6, 1.5, 2.4])
    tau = x[None, :, None] * (1.0 + 0.15 * rng.standard_normal((8, 3, 500)))
    assert abs(weber_fraction(tau, x) - 0.15) < 4 * 0.15 / math.sqrt(2 * 4000 * 3)
    with pytest.raises(ValueError, match="must be"):
        weber_fraction(tau[:, :2], x)
    with pytest.raises(ValueError, match="> 0"):
        weber_fraction(-tau, x)


def test_percentile_profile_and_width() -> None:
    assert percentile_interval(np.arange(1.0, 101.0)) == (3.0, 98.0)
    assert percentile_interval([7.0]) == (7.0, 7.0)
    with pytest.raises(ValueError, match="finite"):
        percentile_interval([])
    # values 1, 2, 3 (two points each); profiles -10, -11, -13: within 1.92 -> {1, 2}
    v = np.array([1.0, 1.0, 2.0, 2.0, 3.0, 3.0])
    ll = np.array([-10.0, -50.0, -11.0, -40.0, -13.0, -12.5])
    assert profile_set(v, ll) == (1.0, 2.0)
    assert profile_set(v, ll, level=0.999) == (1.0, 3.0)
    assert width_fraction((2.0, 3.0), [1.0, 5.0]) == pytest.approx(0.25)
    assert width_fraction((2.0, 8.0), [1.0, 16.0], log=True) == pytest.approx(0.5)
    assert math.isnan(width_fraction((2.0, 2.0), [2.0, 2.0]))
    with pytest.raises(ValueError, match="lo <= hi"):
        width_fraction((3.0, 2.0), [1.0, 5.0])


def test_pooled_curve_se_is_the_spread_of_pooled_curves() -> None:
    # 2000 cells of K = 16 agents whose own P(Long) differ (SD 0.15 around 0.4 and 0.8),
    # 100 trials each: the mean SE must match the SD of the cells' pooled P(Long). With
    # 2000 cells the sample SD is within 4 / sqrt(2 * 2000) = 6.3 % of the truth at
    # 4 sigma; the ratio estimator's SE has an O(1 / K) bias on top, so 8 %.
    rng = np.random.default_rng(3)
    p = np.clip(np.array([0.4, 0.8]) + 0.15 * rng.standard_normal((2000, 16, 2)), 0.0, 1.0)
    n_choice = rng.integers(90, 101, p.shape)
    n_long = rng.binomial(n_choice, p)
    se = pooled_curve_se(n_long, n_choice)
    assert se.shape == (2000, 2)
    pooled = n_long.sum(axis=1) / n_choice.sum(axis=1)
    np.testing.assert_allclose(se.mean(axis=0), pooled.std(axis=0, ddof=1), rtol=0.08)
    # one agent: no spread to see; shape and range checks
    assert np.all(pooled_curve_se(n_long[:1, :1], n_choice[:1, :1]) == 0.0)
    with pytest.raises(ValueError, match="n_long <= n_choice"):
        pooled_curve_se(n_choice + 1, n_choice)
    with pytest.raises(ValueError, match="one shape"):
        pooled_curve_se(n_long[0], n_choice[1:])


def _perceiver_counts(
    settings: FitSettings, rng: np.random.Generator, trials: int
) -> tuple[np.ndarray, np.ndarray]:
    """Simulated counts [cells, K, I] of ideal observers whose only parameter is their
    perception: tau_hat ~ N(x, (cv x)^2) with cv = sqrt(2 / ((N - 1) M)), choice Long when
    tau_hat > 1.5 s; each agent's boundary is jittered (agents of a cell differ)."""
    cells = settings.cells
    n_long = np.empty((len(cells), settings.agents, MICE_X.size), dtype=np.int64)
    for c, (m, n, _, _) in enumerate(cells):
        cv = math.sqrt(2.0 / ((n - 1) * m))
        boundary = 1.5 + 0.03 * rng.standard_normal((settings.agents, 1))
        p = norm.sf((np.log(boundary) - np.log(MICE_X[None, :])) / cv)
        n_long[c] = rng.binomial(trials, p)
    return n_long, np.full_like(n_long, trials)


def test_effective_evidence_is_recovered_while_m_and_n_are_not() -> None:
    # a grid whose cells share products (N - 1) M: 80 = (41 - 1) 2 = (21 - 1) 4 = (11 - 1) 8.
    # The curves depend on the product only, so the fit must pin the product (interval
    # covering the truth, at most a third of the grid's log range) and must not pin M or N:
    # their intervals span the cells of equal product.
    s = FitSettings(
        sensors=(2, 4, 8),
        frames=(11, 21, 41),
        beta=(0.2,),
        boundary=("both",),
        lapse=(0.0,),
        agents=8,
        probe_trials=250,
        bootstrap=300,
    )
    rng = np.random.default_rng(11)
    n_long, n_choice = _perceiver_counts(s, rng, s.probe_trials)
    truth_cv = math.sqrt(2.0 / 80.0)
    p_animal = norm.sf((np.log(1.5) - np.log(MICE_X)) / truth_cv)
    k = rng.binomial(500, p_animal)
    animal = Behaviour(MICE_X, k / 500.0, np.full(MICE_X.size, 500), True)
    result = fit_counts(animal, s, n_long, n_choice)
    e = result.identifiable["effective_evidence"]
    assert result.covers("effective_evidence", 80.0), e
    assert e["width_fraction"] <= 1.0 / 3.0, e
    assert e["perceptual_cv_theory"]["interval95"][0] <= truth_cv
    assert truth_cv <= e["perceptual_cv_theory"]["interval95"][1]
    # M and N: the 95 % intervals hold several grid values (not identified apart)
    m_lo, m_hi = result.interval95["sensors"]
    n_lo, n_hi = result.interval95["frames"]
    assert m_lo <= 2 and m_hi >= 8, result.interval95
    assert n_lo <= 11 and n_hi >= 41, result.interval95
    assert CONFOUNDING in result.to_dict()["confounding"]


def test_combination_values_and_json_schema() -> None:
    s = FitSettings(
        sensors=(3, 8),
        frames=(20,),
        beta=(0.2,),
        boundary=("both",),
        lapse=(0.0, 0.1),
        agents=2,
        bootstrap=20,
    )
    weber = {(3, 20): 0.2, (8, 20): 0.12}
    values = combination_values(s, weber)
    assert list(values) == list(IDENTIFIABLE)
    np.testing.assert_array_equal(values["effective_evidence"], [57, 57, 152, 152])
    np.testing.assert_array_equal(values["perceptual_weber"], [0.2, 0.2, 0.12, 0.12])
    np.testing.assert_array_equal(values["lapse"], [0.0, 0.1, 0.0, 0.1])
    assert "perceptual_weber" not in combination_values(s)
    rng = np.random.default_rng(0)
    n_long, n_choice = _perceiver_counts(s, rng, 100)
    animal = Behaviour(MICE_X, np.linspace(0.05, 0.95, MICE_X.size), np.full(8, 100), True)
    out = fit_counts(animal, s, n_long, n_choice, weber).to_dict()
    assert out["format"] == "chronoception.fit/2"
    assert set(out["identifiable"]) == set(IDENTIFIABLE)
    for name, c in out["identifiable"].items():
        assert set(c) >= {
            "meaning",
            "estimate",
            "interval95",
            "profile95",
            "grid_range",
            "scale",
            "width_fraction",
            "widened_to_estimate",
        }
        lo, hi = c["interval95"]
        assert lo <= c["estimate"] <= hi, (name, c)
        assert c["grid_range"][0] <= lo <= hi <= c["grid_range"][1]
        assert c["scale"] == ("linear" if name == "lapse" else "log")
    noise = out["noise"]
    assert len(noise["data_binomial_se"]) == len(noise["simulation_se"]) == MICE_X.size
    assert noise["agents_per_cell"] == 2 and 0.0 <= noise["simulation_share"] <= 1.0
    cv = out["identifiable"]["effective_evidence"]["perceptual_cv_theory"]
    assert cv["interval95"][0] <= cv["estimate"] <= cv["interval95"][1]
    assert "(N - 1) M" in out["confounding"]

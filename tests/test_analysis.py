"""Psychometric analysis against values with a known truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from chronoception.analysis import (
    fit_cumulative_gaussian,
    load_mouse_reference,
    psychometric_curve,
    rmse_at_reference,
)


def test_mouse_reference_ships_with_the_package() -> None:
    m = load_mouse_reference()
    assert m.intervals_s.tolist() == [0.6, 1.0, 1.2, 1.35, 1.65, 1.8, 2.0, 2.4]
    assert m.n_trials is None
    fit = fit_cumulative_gaussian(m.intervals_s, m.p_long)
    # the reference's own README: PSE ~1.56 s, sigma ~0.45 s, Weber ~0.29
    assert fit.pse_s == pytest.approx(1.56, abs=0.01)
    assert fit.sigma_s == pytest.approx(0.45, abs=0.01)
    assert fit.weber_fraction == pytest.approx(0.29, abs=0.01)


def test_binomial_fit_recovers_simulated_observer() -> None:
    """Simulated trials from PSE 1.5, sigma 0.3: the ML fit is within 4 standard errors.

    With 2000 trials per level over 8 levels the standard errors are ~0.006 s (PSE) and
    ~0.007 s (sigma), so 0.03 s is a wide margin.
    """
    rng = np.random.default_rng(0)
    levels = np.linspace(0.3, 2.4, 8)
    x = np.repeat(levels, 2000)
    choices = rng.random(x.size) < ndtr((x - 1.5) / 0.3)
    curve = psychometric_curve(x, choices)
    assert curve.n_trials is not None and curve.n_trials.tolist() == [2000] * 8
    fit = fit_cumulative_gaussian(curve.intervals_s, curve.p_long, curve.n_trials)
    assert fit.pse_s == pytest.approx(1.5, abs=0.03)
    assert fit.sigma_s == pytest.approx(0.3, abs=0.03)
    assert curve.ci_low is not None and curve.ci_high is not None
    truth = ndtr((levels - 1.5) / 0.3)
    inside = (curve.ci_low <= truth) & (truth <= curve.ci_high)
    assert inside.sum() >= 7


def test_wilson_interval_at_the_edges() -> None:
    curve = psychometric_curve([1.0] * 20 + [2.0] * 20, [False] * 20 + [True] * 20)
    assert curve.p_long.tolist() == [0.0, 1.0]
    assert curve.ci_low is not None and curve.ci_high is not None
    assert curve.ci_low[0] == 0.0 and 0.1 < curve.ci_high[0] < 0.2  # Wilson: 0.161
    assert curve.ci_high[1] == 1.0


def test_rmse_of_the_papers_robot_against_the_mice() -> None:
    """The paper's robot points, linearly interpolated at the mice's intervals: 0.067."""
    robot_x = [0.6, 0.9, 1.2, 1.5, 1.8, 2.1, 2.4]
    robot_p = [0.01, 0.04, 0.12, 0.53, 0.82, 0.90, 0.97]
    assert rmse_at_reference(robot_x, robot_p, load_mouse_reference()) == pytest.approx(
        0.0674, abs=5e-4
    )
    m = load_mouse_reference()
    assert rmse_at_reference(m.intervals_s, m.p_long, m) == 0.0


def test_bad_input() -> None:
    with pytest.raises(ValueError):
        psychometric_curve([], [])
    with pytest.raises(ValueError):
        psychometric_curve([1.0, 2.0], [True])
    with pytest.raises(ValueError):
        fit_cumulative_gaussian([1.0, 2.0], [0.5, 1.5])
    with pytest.raises(ValueError):
        fit_cumulative_gaussian([1.0, 2.0], [0.2, 0.8], [10, 0])

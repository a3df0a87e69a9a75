"""Psychometric fits with guess and lapse rates: against psignifit 4, against simulated
observers with known parameters, their flags, and their invariances.

psignifit 4 (Schütt et al. 2016) is Bayesian; with flat priors on every free parameter
its MAP estimate is the maximum-likelihood estimate, so it is configured so:
``experiment_type="yes/no"``, ``fixed_parameters`` for the rates not fitted and
``eta = 0`` (binomial, no overdispersion), ``priors`` all flat. Its ``threshold`` (at
``thresh_PC = 0.5``) is our PSE and its ``width`` (the 5-95 % span, ``width_alpha =
0.05``) is ``width_factor(sigmoid) * sigma``. Its intervals are posterior percentiles on
a grid, ours likelihood-ratio (profile) intervals: for 800 trials both approximate the
same region, hence the issue's 25 % tolerance on their widths.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import psignifit
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from chronoception.analysis import (
    FLAGS,
    PsychometricFitWarning,
    fit_cumulative_gaussian,
    fit_psychometric,
    load_mouse_reference,
    point_of_subjective_equality,
    psychometric_curve,
    psychometric_function,
    width_factor,
)
from chronoception.analysis import binomial_fit as bf

MICE_TRIALS = 100.0  # per interval, as `chronoception fit` assumes for the mice's points


def _flat(v: np.ndarray) -> np.ndarray:
    return np.ones_like(v)


def _psignifit(sigmoid: str, fixed: dict[str, float], free: tuple[str, ...]) -> Any:
    m = load_mouse_reference()
    data = np.c_[m.intervals_s, m.p_long * MICE_TRIALS, np.full(m.p_long.size, MICE_TRIALS)]
    experiment = "equal asymptote" if "gamma" not in fixed and "gamma" not in free else "yes/no"
    return psignifit.psignifit(
        data,
        sigmoid=sigmoid,
        experiment_type=experiment,
        fixed_parameters={"eta": 0.0, **fixed},
        priors={name: _flat for name in ("threshold", "width", *free)},
        verbose=False,
        debug=True,
    )


def _psignifit_weber_interval(res: Any, width_per_sigma: float) -> tuple[float, float]:
    """2.5 / 97.5 % posterior percentiles of sigma / threshold on psignifit's grid."""
    grid = res.parameter_values
    names = sorted(grid)
    mass = res.debug["posteriors"]
    axes = np.meshgrid(*[grid[k] for k in names], indexing="ij")
    values = dict(zip(names, axes, strict=True))
    weber = (values["width"] / width_per_sigma / values["threshold"]).ravel()
    order = np.argsort(weber)
    cdf = np.cumsum(mass.ravel()[order])
    return float(np.interp(0.025, cdf, weber[order])), float(np.interp(0.975, cdf, weber[order]))


def _mice_fit(**options: Any) -> Any:
    m = load_mouse_reference()
    return fit_psychometric(m.intervals_s, m.p_long, np.full(8, MICE_TRIALS), **options)


@pytest.mark.parametrize("sigmoid", ["norm", "logistic"])
def test_no_lapse_fit_matches_psignifit_on_the_mice(sigmoid: str) -> None:
    ours = _mice_fit(sigmoid="cumulative_gaussian" if sigmoid == "norm" else "logistic")
    res = _psignifit(sigmoid, {"lambda": 0.0, "gamma": 0.0}, ())
    factor = width_factor(ours.sigmoid)
    est, ci = res.parameter_estimate, res.confidence_intervals
    assert ours.flags == ()
    assert ours.pse_s == pytest.approx(est["threshold"], abs=0.005)
    assert ours.sigma_s == pytest.approx(est["width"] / factor, abs=0.005)
    assert ours.width_s() == pytest.approx(est["width"], abs=0.005 * factor)
    pse_lo, pse_hi = ci["threshold"]["0.95"]
    width_lo, width_hi = ci["width"]["0.95"]
    assert ours.pse_ci_s.width == pytest.approx(pse_hi - pse_lo, rel=0.25)
    assert ours.sigma_ci_s.width == pytest.approx((width_hi - width_lo) / factor, rel=0.25)
    weber_lo, weber_hi = _psignifit_weber_interval(res, factor)
    assert ours.weber_ci.width == pytest.approx(weber_hi - weber_lo, rel=0.25)


@pytest.mark.parametrize("guess", ["free", "equal"])
def test_lapse_fit_matches_psignifit_on_the_mice(guess: str) -> None:
    """With free asymptotes psignifit's flat-prior MAP is again the ML fit."""
    ours = _mice_fit(guess_rate=guess, lapse_rate="free")
    free = ("lambda", "gamma") if guess == "free" else ("lambda",)
    res = _psignifit("norm", {}, free)
    est, ci = res.parameter_estimate, res.confidence_intervals
    factor = width_factor("cumulative_gaussian")
    assert ours.flags == ()
    assert ours.pse_s == pytest.approx(est["threshold"], abs=0.005)
    assert ours.sigma_s == pytest.approx(est["width"] / factor, abs=0.005)
    assert ours.lapse_rate == pytest.approx(est["lambda"], abs=0.005)
    assert ours.guess_rate == pytest.approx(est["gamma"], abs=0.005)
    # lapses make the mice's curve steeper: Weber 0.25 against 0.31 without
    assert ours.weber_fraction == pytest.approx(0.251, abs=0.005)
    pse_lo, pse_hi = ci["threshold"]["0.95"]
    width_lo, width_hi = ci["width"]["0.95"]
    assert ours.pse_ci_s.width == pytest.approx(pse_hi - pse_lo, rel=0.25)
    assert ours.sigma_ci_s.width == pytest.approx((width_hi - width_lo) / factor, rel=0.25)
    if guess == "free":  # psignifit's grid for "equal asymptote" copies an axis
        weber_lo, weber_hi = _psignifit_weber_interval(res, factor)
        assert ours.weber_ci.width == pytest.approx(weber_hi - weber_lo, rel=0.25)


def _coverage(spec: bf.ModelSpec, guess: float, lapse: float, seed: int) -> list[float]:
    """Share of 200 simulated observers whose 95 % profile intervals cover the truth."""
    x = load_mouse_reference().intervals_s
    pse, sigma, reps = 1.55, 0.40, 200
    rng = np.random.default_rng(seed)
    psi = psychometric_function(x, pse, sigma, guess, lapse, spec.sigmoid)
    k = rng.binomial(int(MICE_TRIALS), psi, size=(reps, x.size)).astype(np.float64)
    n = np.full(k.shape, MICE_TRIALS)
    box = bf.search_box(x, spec)
    theta, _, ok = bf.fit_batch(x, k, n, bf.grid_start(x, k, n, spec, box), spec, box)
    assert ok.all()
    out = []
    for weber, coordinate, truth in (
        (False, 0, pse),
        (False, 1, math.log(sigma)),
        (True, 1, math.log(sigma / pse)),
    ):
        b = bf.search_box(x, spec, weber)
        th = np.clip(bf.to_parametrisation(theta, weber), b.lower, b.upper)
        ll = bf.log_likelihood_kernel(bf.model_probabilities(th, x, spec, weber), k, n)
        lo, hi, lo_open, hi_open = bf.profile_interval(x, k, n, th, ll, spec, b, coordinate)
        assert not (lo_open | hi_open).any()
        out.append(float(np.mean((lo <= truth) & (truth <= hi))))
    # the batch is the public function's own path: the first observers agree with it
    for i in range(3):
        fit = fit_psychometric(
            x,
            k[i] / MICE_TRIALS,
            n[i],
            sigmoid=spec.sigmoid,
            guess_rate=spec.guess if spec.guess is not None else ("equal" if spec.tied else "free"),
            lapse_rate=spec.lapse if spec.lapse is not None else "free",
            on_unconstrained="ignore",
        )
        assert fit.pse_s == pytest.approx(theta[i, 0], abs=1e-5)
        assert math.log(fit.sigma_s) == pytest.approx(theta[i, 1], abs=1e-5)
    return out


@pytest.mark.parametrize(
    ("spec", "guess", "lapse"),
    [
        (bf.ModelSpec("cumulative_gaussian", 0.0, 0.0, False, 0.5, 0.5), 0.0, 0.0),
        (bf.ModelSpec("cumulative_gaussian", None, None, True, 0.5, 0.5), 0.04, 0.04),
        (bf.ModelSpec("cumulative_gaussian", None, None, False, 0.5, 0.5), 0.04, 0.04),
    ],
    ids=["no-lapse", "equal-asymptotes", "free-guess-and-lapse"],
)
def test_profile_intervals_cover_simulated_observers(
    spec: bf.ModelSpec, guess: float, lapse: float
) -> None:
    """95 % intervals of PSE, sigma and Weber cover the truth in 90-98 % of 200 observers.

    Observers: PSE 1.55 s, sigma 0.40 s, a coin-flip lapse rate 0.08 (gamma = lambda =
    0.04) or none, the mice's 8 intervals with 100 trials each. With 200 repetitions the
    coverage's binomial SE is sqrt(0.95 * 0.05 / 200) = 0.015, so the issue's band
    90-98 % is 0.95 - 3.2 SE to 0.95 + 2.0 SE. Seeds 0-4 gave 0.925-0.97 for every
    model and quantity (seed 0 here).
    """
    for share in _coverage(spec, guess, lapse, seed=0):
        assert 0.90 <= share <= 0.98


def test_bootstrap_intervals_are_seeded_and_agree_with_profile() -> None:
    a = _mice_fit(ci="bootstrap", n_bootstrap=400, seed=3)
    b = _mice_fit(ci="bootstrap", n_bootstrap=400, seed=3)
    c = _mice_fit(ci="bootstrap", n_bootstrap=400, seed=4)
    assert (a.pse_ci_s, a.sigma_ci_s, a.weber_ci) == (b.pse_ci_s, b.sigma_ci_s, b.weber_ci)
    assert a.bootstrap_deviance_p_value == b.bootstrap_deviance_p_value
    assert a.pse_ci_s != c.pse_ci_s
    assert a.ci_method == "parametric bootstrap" and a.ci_level == 0.95
    profile = _mice_fit()
    for boot, prof in (
        (a.pse_ci_s, profile.pse_ci_s),
        (a.sigma_ci_s, profile.sigma_ci_s),
        (a.weber_ci, profile.weber_ci),
    ):
        assert boot is not None and prof is not None
        # percentile ends have a Monte-Carlo SE of ~5 % of the width at 400 samples
        assert boot.width == pytest.approx(prof.width, rel=0.2)
        assert boot.low == pytest.approx(prof.low, abs=0.15 * prof.width)
    assert 0.0 <= a.bootstrap_deviance_p_value <= 1.0


def test_goodness_of_fit_by_hand() -> None:
    m = load_mouse_reference()
    fit = _mice_fit()
    k, n = m.p_long * MICE_TRIALS, np.full(8, MICE_TRIALS)
    q = fit.p_long(m.intervals_s)
    saturated = np.sum(k * np.log(m.p_long) + (n - k) * np.log1p(-m.p_long))
    model = np.sum(k * np.log(q) + (n - k) * np.log1p(-q))
    assert fit.deviance == pytest.approx(2 * (saturated - model), rel=1e-9)
    assert fit.deviance_dof == 6
    log_binom = sum(math.lgamma(101) - math.lgamma(v + 1) - math.lgamma(101 - v) for v in k)
    assert fit.log_likelihood == pytest.approx(model + log_binom, rel=1e-9)
    assert 0.05 < fit.deviance_p_value < 1.0  # the mice are well described


def test_lapse_fit_recovers_a_simulated_observer() -> None:
    """2000 trials per interval: estimates within 4 standard errors (the SDs of 200
    simulated repetitions of this design: PSE 0.006 s, sigma 0.009 s, lapse 0.0028)."""
    x = np.linspace(0.3, 2.4, 8)
    rng = np.random.default_rng(1)
    k = rng.binomial(2000, psychometric_function(x, 1.5, 0.3, 0.05, 0.05))
    fit = fit_psychometric(x, k / 2000, np.full(8, 2000), guess_rate="equal", lapse_rate="free")
    assert fit.pse_s == pytest.approx(1.5, abs=0.024)
    assert fit.sigma_s == pytest.approx(0.3, abs=0.036)
    assert fit.lapse_rate == pytest.approx(0.05, abs=0.011)
    assert fit.guess_rate == fit.lapse_rate
    assert fit.pse_ci_s is not None and fit.pse_ci_s.contains(fit.pse_s)


# -- flags: the fit says when the data do not constrain it --------------------------------

FLAT = dict(  # the reproduction's "presence" agents (no timing): P(Long) ~0.4 everywhere
    x=[0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.1, 2.4],
    k=[51, 31, 42, 31, 39, 42, 58, 44],
    n=[119, 92, 100, 80, 92, 94, 173, 112],
)


def test_flat_curve_warns_instead_of_a_pse_of_hundreds_of_seconds() -> None:
    x, k, n = (np.array(FLAT[key], dtype=float) for key in ("x", "k", "n"))
    with pytest.warns(PsychometricFitWarning, match="PSE lies outside the tested intervals"):
        fit = fit_cumulative_gaussian(x, k / n, n)
    assert "pse_outside_range" in fit.flags and "sigma_exceeds_range" in fit.flags
    assert "pse_interval_open" in fit.flags
    assert not fit.constrained
    assert fit.pse_s <= 2.4 + 2 * 2.1  # the search region's edge, not 838 s
    assert math.isnan(point_of_subjective_equality(x, k / n, n))
    with pytest.raises(ValueError, match="do not constrain"):
        fit_cumulative_gaussian(x, k / n, n, on_unconstrained="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit_cumulative_gaussian(x, k / n, n, on_unconstrained="ignore")


@pytest.mark.parametrize(
    ("p", "n", "flag"),
    [
        ([0.0] * 5, [20] * 5, "all_equal_responses"),
        ([0.0, 0.0, 1.0, 1.0, 1.0], [20] * 5, "complete_separation"),
        ([0.0, 0.5, 0.5, 1.0, 1.0], [1, 2, 2, 1, 1], "too_few_trials"),
    ],
)
def test_degenerate_data_are_flagged(p: list[float], n: list[int], flag: str) -> None:
    with pytest.warns(PsychometricFitWarning):
        fit = fit_cumulative_gaussian([0.6, 1.2, 1.5, 1.8, 2.4], p, n)
    assert flag in fit.flags
    assert set(fit.flags) <= set(FLAGS)


def test_too_few_levels_and_rates_at_their_cap() -> None:
    with pytest.warns(PsychometricFitWarning):
        fit = fit_psychometric([1.0, 2.0], [0.3, 0.7], [50, 50])
    assert "too_few_levels" in fit.flags and math.isnan(fit.deviance_p_value)
    # half the "long" choices even at the longest interval: a lapse rate at a cap of 0.1
    x = np.linspace(0.6, 2.4, 7)
    p = np.array([0.0, 0.0, 0.05, 0.2, 0.4, 0.5, 0.5])
    with pytest.warns(PsychometricFitWarning, match="lapse rate sits at its cap"):
        fit = fit_psychometric(x, p, np.full(7, 200), lapse_rate="free", lapse_max=0.1)
    assert fit.lapse_rate == pytest.approx(0.1)


def test_well_constrained_fit_is_silent() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit = _mice_fit(guess_rate="equal", lapse_rate="free")
    assert fit.constrained
    for ci, value in (
        (fit.pse_ci_s, fit.pse_s),
        (fit.sigma_ci_s, fit.sigma_s),
        (fit.weber_ci, fit.weber_fraction),
    ):
        assert ci is not None and ci.low < value < ci.high
    summary = fit.to_dict()
    assert summary["ci"]["pse_s"] == fit.pse_ci_s.to_list()  # type: ignore[union-attr]
    assert summary["free_parameters"] == ["pse_s", "sigma_s", "guess_rate", "lapse_rate"]


# -- one PSE, bit for bit the historic fit ---------------------------------------------


def test_default_fit_reproduces_the_published_numbers_bit_for_bit() -> None:
    """The agents' curve of ``reproduce --quick --seed 0`` (results.json): the default
    fit (Nelder-Mead, kept) gives the same floats the reproduction recorded."""
    x = [0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.1, 2.4]
    n = [162, 128, 155, 127, 146, 209, 259, 234]
    k = [1, 1, 6, 26, 73, 173, 248, 231]
    p = [a / b for a, b in zip(k, n, strict=True)]
    fit = fit_cumulative_gaussian(x, p, n)
    assert fit.pse_s == 1.4880087150425667
    assert fit.sigma_s == 0.36520126468731456
    assert fit.method == "binomial maximum likelihood"
    m = load_mouse_reference()
    reference = fit_cumulative_gaussian(m.intervals_s, m.p_long)  # no counts: least squares
    assert (reference.pse_s, reference.sigma_s) == (1.5570480655598233, 0.45332361482284456)
    assert reference.method == "least squares" and reference.pse_ci_s is None
    assert point_of_subjective_equality(x, p, n) == fit.pse_s


def test_curve_then_fit_from_trials() -> None:
    rng = np.random.default_rng(2)
    x = np.repeat(np.linspace(0.6, 2.4, 7), 300)
    chose_long = rng.random(x.size) < psychometric_function(x, 1.5, 0.35, 0.03, 0.03)
    curve = psychometric_curve(x, chose_long)
    fit = fit_psychometric(
        curve.intervals_s, curve.p_long, curve.n_trials, guess_rate="equal", lapse_rate="free"
    )
    assert fit.n_trials_total == x.size
    assert fit.pse_ci_s is not None and fit.pse_ci_s.contains(1.5)


# -- properties -------------------------------------------------------------------------

_X6 = np.linspace(0.6, 2.1, 6)


@st.composite
def _counts(draw: st.DrawFn) -> list[int]:
    """Long-choice counts out of 40 at _X6, rounded from an observer with PSE 1.0-1.7 s,
    sigma 0.15-0.5 s and equal asymptotes 0-0.08, plus a perturbation of up to 3."""
    pse, sigma = draw(st.floats(1.0, 1.7)), draw(st.floats(0.15, 0.5))
    rate = draw(st.floats(0.0, 0.08))
    noise = draw(st.lists(st.integers(-3, 3), min_size=6, max_size=6))
    expected = 40 * psychometric_function(_X6, pse, sigma, rate, rate)
    return [int(np.clip(round(e) + d, 0, 40)) for e, d in zip(expected, noise, strict=True)]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k=_counts(), shift=st.floats(-0.5, 3.0), scale=st.floats(0.3, 4.0))
def test_fit_is_equivariant_under_shifts_and_rescaling(
    k: list[int], shift: float, scale: float
) -> None:
    """Moving the intervals moves the PSE (sigma unchanged); rescaling them rescales PSE
    and sigma and leaves the Weber fraction unchanged."""
    x = _X6
    p, n = np.array(k) / 40.0, np.full(6, 40.0)
    base = fit_psychometric(x, p, n, ci=None, on_unconstrained="ignore")
    moved = fit_psychometric(x + shift, p, n, ci=None, on_unconstrained="ignore")
    scaled = fit_psychometric(x * scale, p, n, ci=None, on_unconstrained="ignore")
    # a fit flagged not_converged (e.g. a near-step curve, k = [0, 0, 0, 26, 40, 40]: the
    # likelihood is flat in sigma) claims no estimate, so equivariance is asked of the rest
    assume(all("not_converged" not in f.flags for f in (base, moved, scaled)))
    assert moved.pse_s == pytest.approx(base.pse_s + shift, abs=1e-5)
    assert moved.sigma_s == pytest.approx(base.sigma_s, rel=1e-5)
    assert scaled.pse_s == pytest.approx(base.pse_s * scale, rel=1e-5)
    assert scaled.weber_fraction == pytest.approx(base.weber_fraction, rel=1e-5)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k=_counts(), model=st.sampled_from(["none", "equal", "free"]))
def test_mirror_symmetry_and_intervals_contain_the_estimate(k: list[int], model: str) -> None:
    """Swapping 'long' and 'short' and reflecting the intervals about their middle
    reflects the PSE and swaps the guess and lapse rates; every profile interval holds
    its estimate. Data the fit calls constrained (no flag)."""
    x = _X6
    p, n = np.array(k) / 40.0, np.full(6, 40.0)
    options: dict[str, Any] = {
        "none": {},
        "equal": {"guess_rate": "equal", "lapse_rate": "free"},
        "free": {"guess_rate": "free", "lapse_rate": "free"},
    }[model]
    fit = fit_psychometric(x, p, n, on_unconstrained="ignore", **options)
    mirror = fit_psychometric(
        (2.7 - x)[::-1], (1 - p)[::-1], n, on_unconstrained="ignore", **options
    )
    assume(fit.constrained and mirror.constrained)
    assert mirror.pse_s == pytest.approx(2.7 - fit.pse_s, abs=1e-4)
    assert mirror.sigma_s == pytest.approx(fit.sigma_s, rel=1e-4)
    assert (mirror.guess_rate, mirror.lapse_rate) == pytest.approx(
        (fit.lapse_rate, fit.guess_rate), abs=1e-4
    )
    assert mirror.log_likelihood == pytest.approx(fit.log_likelihood, abs=1e-6)
    for ci, value in (
        (fit.pse_ci_s, fit.pse_s),
        (fit.sigma_ci_s, fit.sigma_s),
        (fit.weber_ci, fit.weber_fraction),
    ):
        assert ci is not None and ci.low <= value <= ci.high


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k=st.lists(st.integers(0, 40), min_size=6, max_size=6))
def test_levenberg_marquardt_matches_nelder_mead(k: list[int]) -> None:
    """The two optimisers of the two-parameter fit reach the same maximum likelihood
    wherever it lies inside the search region (any counts, monotone or not)."""
    x = np.linspace(0.6, 2.1, 6)
    kk, n = np.array(k, dtype=float), np.full(6, 40.0)
    spec = bf.ModelSpec("cumulative_gaussian", 0.0, 0.0, False, 0.5, 0.5)
    box = bf.search_box(x, spec)
    theta, ll, ok = bf.fit_batch(
        x, kk[None], n[None], bf.grid_start(x, kk[None], n[None], spec, box), spec, box
    )
    from chronoception.analysis.psychometric_fit import _nelder_mead

    nm_theta, nm_ll, nm_ok = _nelder_mead(x, kk / n, n, spec)
    assert ok[0]
    nm_inside = bool(np.all((nm_theta >= box.lower) & (nm_theta <= box.upper)))
    if nm_ok and nm_inside:
        assert ll[0] >= nm_ll - 1e-6  # never worse than Nelder-Mead in the region
        interior = np.all((theta[0, :2] > box.lower[:2]) & (theta[0, :2] < box.upper[:2]))
        if interior:  # the same maximum (its location may be a ridge: all answers equal)
            assert ll[0] == pytest.approx(nm_ll, abs=1e-6)


# -- bad input ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"sigmoid": "weibull"}, "unknown sigmoid"),
        ({"guess_rate": "equal"}, "lapse_rate='free'"),
        ({"lapse_rate": 0.7}, "lapse_rate must be in"),
        ({"lapse_rate": "sometimes"}, "lapse_rate must be a number"),
        ({"lapse_rate": "free", "lapse_max": 0.6}, "lapse_max"),
        ({"ci": "jackknife"}, "ci must be"),
        ({"level": 1.0}, "level"),
        ({"ci": "bootstrap", "n_bootstrap": 2}, "n_bootstrap"),
        ({"on_unconstrained": "shout"}, "on_unconstrained"),
    ],
)
def test_bad_options(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        fit_psychometric([0.6, 1.2, 1.8], [0.1, 0.5, 0.9], [20, 20, 20], **options)


def test_bad_data() -> None:
    with pytest.raises(ValueError, match="trial counts"):
        fit_psychometric([0.6, 1.2, 1.8], [0.1, 0.5, 0.9], lapse_rate="free")
    with pytest.raises(ValueError, match="2 distinct"):
        fit_psychometric([1.0, 1.0], [0.2, 0.8], [10, 10])
    with pytest.raises(ValueError, match="positive"):
        fit_psychometric([1.0, 2.0], [0.2, 0.8], [10, -1])
    with pytest.raises(ValueError, match="sigma_s"):
        psychometric_function([1.0], 1.5, 0.0)


def test_no_pse_without_two_intervals() -> None:
    assert math.isnan(point_of_subjective_equality([], []))
    assert math.isnan(point_of_subjective_equality([1.5], [0.5], [10]))
    with pytest.raises(ValueError):
        point_of_subjective_equality([1.0, 2.0], [0.5])

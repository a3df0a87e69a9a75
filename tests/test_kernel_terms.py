"""The kernel extension point: the term contract, the general state-space path, Matern-3/2.

References (none shares code with what it checks):

* the term contract against its own definition, ``Q = P_inf - Phi P_inf Phi'`` and
  ``k(d) = h' Phi(d) P_inf h``, evaluated in 50-digit decimal arithmetic, and the
  derivatives against central differences;
* every compiled OU fast path (:mod:`chronoception.perception.kalman`) against the
  general path it specialises (:mod:`chronoception.perception.statespace`), on random
  inputs with NaNs, shared and per-sensor;
* the Matern-3/2 kernel against dense Cholesky (:mod:`chronoception.testing`, its own
  closed form), celerite2's ``Matern32Term`` and scikit-learn's ``Matern(nu=1.5)``;
  REML gradients against 5-point differences of the dense REML, the Fisher
  information against ``1/2 tr(K^-1 dK K^-1 dK)``, exact simulation against the
  kernel's autocovariance with Isserlis standard errors;
* calibration files written by the code before the extension point (commit 9b60aef):
  they load, and give the same numbers to the last bit.

Tolerances: "1e-9 of the magnitude" as in ``test_likelihood.py`` (float64 rounding is
relative to the terms of a log-likelihood, not to its value); fast-vs-general paths
agree to rounding (measured ~1e-15), checked at 1e-11.
"""

from __future__ import annotations

import decimal
import json
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import celerite2
import numpy as np
import pytest
from celerite2 import terms as cterms
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.special import gammainc
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
from threadpoolctl import threadpool_info, threadpool_limits

from chronoception import cli
from chronoception.cli import main
from chronoception.perception import (
    Calibration,
    ElapsedTimeTracker,
    calibrate,
    estimate_elapsed_time,
    fisher_information,
    log_likelihood,
    reml,
    statespace,
)
from chronoception.perception.kernel_families import (
    KERNEL_FAMILIES,
    KernelFamily,
    get_kernel_family,
    kernel_family_names,
    kernel_from_spec,
    register_kernel_family,
)
from chronoception.perception.kernels import (
    Matern32Kernel,
    OUKernel,
    OUSumKernel,
    StateSpaceKernel,
    SumKernel,
    kernel_from_dict,
)
from chronoception.perception.reml import RemlObjective, gls_mean, state_space_at
from chronoception.perception.terms import TERM_KINDS, Matern32Term, OUTerm, Param, Term
from chronoception.testing import (
    dense_fisher_spacing,
    dense_loglik,
    dense_loglik_magnitude,
    dense_reml,
    dense_sensor_covariance,
)
from chronoception.worlds import OUWorld, sample_ou_frames
from chronoception.worlds.synthetic import _StateSpacePaths

FloatArray = NDArray[np.float64]
RTOL = 1e-9
SETTINGS = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
TERM_TYPES: list[type[Term]] = [OUTerm, Matern32Term]


@pytest.fixture(autouse=True, scope="module")
def _single_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


def punch_holes(y: FloatArray, fraction: float, seed: int) -> FloatArray:
    """NaN a random ``fraction`` of frames, keeping >= 1 observed frame per sensor."""
    if fraction == 0.0:
        return y
    rng = np.random.default_rng(seed + 1)
    out = y.copy()
    out[rng.random(out.shape) < fraction] = np.nan
    keep = rng.integers(0, out.shape[0], out.shape[1])
    out[keep, np.arange(out.shape[1])] = y[keep, np.arange(out.shape[1])]
    return out


def assert_close(actual: object, expected: object, magnitude: object) -> None:
    got, want = np.asarray(actual), np.asarray(expected)
    assert got.shape == want.shape and np.all(np.isfinite(got))
    err = np.abs(got - want)
    bound = RTOL * np.asarray(magnitude) / 2.0
    assert np.all(err <= bound), f"error {err.max():.3g} > {RTOL:g} * magnitude / 2"


# ---------------------------------------------------------------------------
# 1. the term contract
# ---------------------------------------------------------------------------


def _decimal_reference(cls: type[Term], rate: float, scale: float, gap: float) -> FloatArray:
    """Q = P_inf - Phi P_inf Phi' in 50-digit decimal arithmetic (no cancellation issue)."""
    decimal.getcontext().prec = 50
    lam, a2, d = decimal.Decimal(rate), decimal.Decimal(scale) ** 2, decimal.Decimal(gap)
    u = lam * d
    e1 = (-u).exp()
    if cls is OUTerm:
        return np.array([[float(a2 - e1 * a2 * e1)]])
    phi = [[(1 + u) * e1, d * e1], [-lam * u * e1, (1 - u) * e1]]
    p = [[a2, decimal.Decimal(0)], [decimal.Decimal(0), a2 * lam * lam]]
    q = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            acc = p[i][j]
            for k in range(2):
                for m in range(2):
                    acc -= phi[i][k] * p[k][m] * phi[j][m]
            q[i, j] = float(acc)
    return q


@pytest.mark.parametrize("cls", TERM_TYPES)
@pytest.mark.parametrize("u", [1e-7, 1e-4, 1e-2, 0.5, 1.9999, 2.0001, 5.0, 40.0])
def test_process_noise_is_exact_at_every_gap(cls: type[Term], u: float) -> None:
    """Q(d) to a few ulp of each entry, down to lambda d = 1e-7 (where P - Phi P Phi'
    in float64 would have no correct digit left in Q_00 ~ u^3)."""
    rate, scale = 1.7, 0.8
    gap = u / rate
    _, q = cls.discretise(np.array([[rate], [scale]]), np.array([gap]))
    ref = _decimal_reference(cls, rate, scale, gap)
    np.testing.assert_allclose(q[0, 0], ref, rtol=1e-13, atol=0.0)
    if cls is Matern32Term:  # the incomplete-gamma form of Q_00, against scipy
        assert q[0, 0, 0, 0] == pytest.approx(scale**2 * gammainc(3, 2 * u), rel=1e-13)


@pytest.mark.parametrize("cls", TERM_TYPES)
def test_state_space_reproduces_the_covariance(cls: type[Term]) -> None:
    """k(d) = h' Phi(d) P_inf h and P_inf = Phi P_inf Phi' + Q (stationarity), B = 3 sets."""
    vals = np.array([[0.3, 1.0, 7.0], [1.3, 0.4, 2.0]])
    gaps = np.array([0.0, 1e-3, 0.1, 0.7, 3.0])
    phi, q = cls.discretise(vals, gaps)
    p_inf = cls.stationary_covariance(vals)
    h = np.array(cls.observation)
    k = np.einsum("a,bgac,bcd,d->bg", h, phi, p_inf, h)
    np.testing.assert_allclose(k, cls.covariance(vals, gaps[:, None]).T, rtol=1e-14)
    stat = phi @ p_inf[:, None] @ np.swapaxes(phi, -1, -2) + q
    np.testing.assert_allclose(stat, np.broadcast_to(p_inf[:, None], stat.shape), atol=1e-14 * 49)
    np.testing.assert_allclose(phi[:, 0], np.broadcast_to(np.eye(cls.state_dim), phi[:, 0].shape))


@pytest.mark.parametrize("cls", TERM_TYPES)
def test_term_derivatives_match_central_differences(cls: type[Term]) -> None:
    """dPhi, dQ, dP_inf by log-parameters and dPhi, dQ by the gap vs central differences
    (h = 1e-6: truncation h^2 f'''/6 ~ 1e-13, rounding eps / h ~ 2e-10; tolerance 2e-8)."""
    vals = np.array([[0.3, 2.0], [1.3, 0.5]])
    gaps = np.array([1e-3, 0.1, 0.9, 4.0])
    dphi, dq, dp = cls.log_parameter_derivatives(vals, gaps)
    h = 1e-6
    for p in range(vals.shape[0]):
        up, down = vals.copy(), vals.copy()
        up[p] *= math.exp(h)
        down[p] *= math.exp(-h)
        (phi1, q1), (phi0, q0) = cls.discretise(up, gaps), cls.discretise(down, gaps)
        p1, p0 = cls.stationary_covariance(up), cls.stationary_covariance(down)
        np.testing.assert_allclose(dphi[:, :, p], (phi1 - phi0) / (2 * h), atol=2e-8 * 50)
        np.testing.assert_allclose(dq[:, :, p], (q1 - q0) / (2 * h), atol=2e-8 * 50)
        np.testing.assert_allclose(dp[:, p], (p1 - p0) / (2 * h), atol=2e-8 * 50)
    dphi_d, dq_d = cls.gap_derivatives(vals, gaps)
    (phi1, q1), (phi0, q0) = cls.discretise(vals, gaps + h), cls.discretise(vals, gaps - h)
    np.testing.assert_allclose(dphi_d, (phi1 - phi0) / (2 * h), atol=2e-8 * 50)
    np.testing.assert_allclose(dq_d, (q1 - q0) / (2 * h), atol=2e-8 * 50)


def test_theta_layout_and_clone() -> None:
    """scikit-learn style: theta = log-parameters in term order, log sigma last; with_theta
    is a clone with new values; names, rate positions and amplitude mask follow the terms."""
    k = SumKernel(terms=[OUTerm(rate=0.5, scale=1.2), Matern32Term(rate=3.0, scale=0.4)], noise=0.1)
    np.testing.assert_allclose(k.theta, np.log([0.5, 1.2, 3.0, 0.4, 0.1]))
    assert k.theta_names == ("rate_1", "scale_1", "rate_2", "scale_2", "noise")
    assert k.rate_indices == (0, 2) and k.amplitude_mask.tolist() == [0, 1, 0, 1, 1]
    assert k.family == "ou+matern32" and k.state_dim == 3 and not k.is_ou
    k2 = k.with_theta(k.theta + 0.1)
    assert isinstance(k2, SumKernel) and k2.kinds == k.kinds
    np.testing.assert_allclose(k2.theta, k.theta + 0.1)
    per = OUSumKernel(rates=[np.array([1.0, 2.0]), 5.0], scales=[1.0, 0.5], noise=0.2)
    assert per.theta.shape == (2, 5)
    back = per.with_theta(per.theta)
    assert isinstance(back, OUSumKernel)
    np.testing.assert_array_equal(back.value(np.array([0.0, 0.4])), per.value([0.0, 0.4]))
    bounds = k.log_bounds(100.0, 0.05)
    assert len(bounds) == 5 and bounds[0] == bounds[2] == (math.log(5e-4), math.log(1e3))
    with pytest.raises(ValueError, match="theta"):
        k.with_theta(np.zeros(3))
    with pytest.raises(ValueError, match="not a sum of OU terms"):
        Matern32Kernel(rate=1.0).arrays(3)


def test_kernel_value_and_dense_are_the_closed_forms() -> None:
    """value(lag) / to_dense of Matern-3/2 and a mixed sum vs the independent closed forms."""
    t = np.sort(np.random.default_rng(0).uniform(0, 10, 40))
    for k in (
        Matern32Kernel(rate=1.3, noise=0.2, scale=0.7),
        Matern32Kernel(rate=1.3, noise=0.2) + OUKernel(rate=0.2, scale=0.5),
    ):
        np.testing.assert_allclose(k.to_dense(t), dense_sensor_covariance(t, k), rtol=1e-14)
    lag = np.array([0.0, 0.5, 2.0])
    lam, a = 1.3, 0.7
    want = a * a * (1 + lam * lag) * np.exp(-lam * lag) + np.where(lag == 0, 0.04, 0.0)
    np.testing.assert_allclose(Matern32Kernel(rate=lam, noise=0.2, scale=a).value(lag), want)


def test_serialisation_round_trips_and_parses_specs() -> None:
    for k in (
        Matern32Kernel(rate=np.array([1.0, 2.0]), noise=0.1, scale=np.array([0.5, 1.5])),
        SumKernel(terms=[Matern32Term(rate=2.0), OUTerm(rate=0.1, scale=0.3)], noise=0.0),
        OUSumKernel(rates=[0.5, 3.0], scales=[1.0, 0.5], noise=0.3),
    ):
        d = k.to_dict()
        back = kernel_from_dict(json.loads(json.dumps(d)))
        assert type(back) is type(k) and back.to_dict() == d
    # sums of OU terms keep the layout of older files
    assert OUKernel(rate=0.7, noise=0.2).to_dict() == {
        "family": "ou",
        "rates": [0.7],
        "scales": [1.0],
        "noise": 0.2,
    }
    spec = kernel_from_spec("matern32:rate=2,noise=0.1,scale=0.5")
    assert isinstance(spec, Matern32Kernel) and spec.theta.tolist() == pytest.approx(
        np.log([2.0, 0.5, 0.1]).tolist()
    )
    mixed = kernel_from_spec("ou+matern32:rates=0.5/2,scales=1/0.3,noise=0.2")
    assert mixed.kinds == ("ou", "matern32")
    for bad in ("matern32:scale=1", "ou+matern32:rates=1", "moon:rate=1", "matern32:rate=x"):
        with pytest.raises(ValueError, match="kernel spec"):
            kernel_from_spec(bad)
    with pytest.raises(ValueError, match="unknown kernel term kind"):
        kernel_from_dict({"family": "x", "terms": [{"kind": "sho", "rate": 1}], "noise": 0})


# ---------------------------------------------------------------------------
# 2. the compiled OU fast paths vs the general state-space path
# ---------------------------------------------------------------------------


def _ou_kernel(rng: np.random.Generator, n_terms: int, m: int, per_sensor: bool) -> OUSumKernel:
    def par(lo: float, hi: float) -> float | FloatArray:
        return rng.uniform(lo, hi, m) if per_sensor else float(rng.uniform(lo, hi))

    return OUSumKernel(
        rates=[par(0.2, 1.0) * 4.0**j for j in range(n_terms)],
        scales=[par(0.3, 1.5) for _ in range(n_terms)],
        noise=par(0.01, 0.8),
    )


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n_terms=st.sampled_from([1, 2, 3]),
    per_sensor=st.booleans(),
    missing=st.sampled_from([0.0, 0.3]),
    n=st.integers(2, 300),
)
def test_loglik_fast_paths_equal_general(
    seed: int, n_terms: int, per_sensor: bool, missing: float, n: int
) -> None:
    """Every OU fast path of the likelihood (shared gain, complete per-sensor, NaN-aware,
    J-state) equals the general recursion on the kernel's state-space form."""
    rng = np.random.default_rng(seed)
    m = 5
    k = _ou_kernel(rng, n_terms, m, per_sensor).simplify()
    y = punch_holes(rng.standard_normal((n, m)), missing, seed)
    spacings = np.geomspace(1e-3, 3.0, 9)
    fast = log_likelihood(y, k, spacings, per_sensor=True)
    form = k.state_space(m, spacings)
    general = np.empty((spacings.size, m))
    statespace.loglik_regular(
        np.ascontiguousarray(y.T), form.h, form.p_inf, form.phi, form.q, form.r, general
    )
    mag = dense_loglik_magnitude(y, k, spacings) if n <= 120 else np.abs(general) + n * 3.0
    np.testing.assert_allclose(fast, general, rtol=0, atol=1e-11 * np.max(mag))


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n_terms=st.sampled_from([1, 2]),
    missing=st.sampled_from([0.0, 0.25]),
    n=st.integers(3, 300),
    regular=st.booleans(),
)
def test_reml_fast_paths_equal_general(
    seed: int, n_terms: int, missing: float, n: int, regular: bool
) -> None:
    """kalman_reml_fast.reml_batch (scalar and J-state OU) == statespace.reml_rows: values, GLS means
    and gradients, irregular or regular timestamps, NaNs; and the GLS mean helper."""
    rng = np.random.default_rng(seed)
    m = 3
    t = np.arange(n) * 0.1 if regular else np.cumsum(rng.exponential(0.1, n))
    yT = np.ascontiguousarray(punch_holes(rng.standard_normal((n, m)) + 2.0, missing, seed).T)
    template = get_kernel_family("ou" if n_terms == 1 else "ou2").template()
    theta = np.log(rng.uniform(0.3, 3.0, template.n_parameters))
    fast = RemlObjective(template, yT, np.diff(t))
    assert fast.fast
    v1, g1 = (a.copy() for a in fast(theta))
    mu1 = fast.means.copy()
    general = RemlObjective(template, yT, np.diff(t))
    general.fast = False
    general._gaps, inverse = np.unique(np.diff(t), return_inverse=True)
    general._gap_idx = np.ascontiguousarray(inverse, dtype=np.intp)
    v2, g2 = general(theta)
    scale = np.abs(v1) + n
    np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-11 * scale.max())
    np.testing.assert_allclose(mu1, general.means, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(g1, g2, rtol=0, atol=1e-10 * (np.abs(g1).max() + scale.max()))
    mu_fast, var_fast = gls_mean(template, yT[0].copy(), np.diff(t), theta)
    gaps, inverse = np.unique(np.diff(t), return_inverse=True)
    _, mu_gen, cc, _ = statespace.reml_value_grad(
        yT[0].copy(),
        np.ascontiguousarray(inverse, dtype=np.intp),
        *state_space_at(template, theta, gaps),
        np.empty(theta.size),
    )
    assert mu_fast == pytest.approx(mu_gen, rel=1e-9, abs=1e-12)
    assert var_fast == pytest.approx(1.0 / cc, rel=1e-9)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n_terms=st.sampled_from([1, 2]),
    per_sensor=st.booleans(),
    missing=st.sampled_from([0.0, 0.3]),
    n=st.integers(2, 300),
)
def test_fisher_fast_path_equals_general(
    seed: int, n_terms: int, per_sensor: bool, missing: float, n: int
) -> None:
    """kalman.fisher_spacing_batch (OU) == statespace.fisher_spacing_batch (any kernel)."""
    rng = np.random.default_rng(seed)
    m = 4
    k = _ou_kernel(rng, n_terms, m, per_sensor).simplify()
    observed = rng.random((n, m)) >= missing
    fast = fisher_information(observed, k, 3.0)
    form = k.state_space(m, [3.0 / max(n - 1, 1)], gap_derivatives=True)
    assert form.dphi_dgap is not None and form.dq_dgap is not None
    general = np.empty(m)
    statespace.fisher_spacing_batch(
        np.ascontiguousarray(observed.T),
        form.h,
        form.p_inf,
        np.ascontiguousarray(form.phi[:, 0]),
        np.ascontiguousarray(form.q[:, 0]),
        np.ascontiguousarray(form.dphi_dgap[:, 0]),
        np.ascontiguousarray(form.dq_dgap[:, 0]),
        form.r,
        general,
    )
    # a sensor with one observed frame carries no information: 0 up to rounding, on the
    # scale of the information of a complete noise-free pair, ~ 1 / tau^2
    scale = 1e-11 * max(float(np.max(fast)), 1.0 / 3.0**2)
    np.testing.assert_allclose(fast, general / max(n - 1, 1) ** 2, rtol=1e-11, atol=scale)


@pytest.mark.parametrize("per_sensor", [False, True])
def test_simulation_fast_path_equals_general(per_sensor: bool) -> None:
    """The compiled OU sampler and the general x <- Phi x + chol(Q) z give the same paths from
    the same draws (uneven timestamps with repeated ones), to rounding."""
    rng = np.random.default_rng(5)
    m = 6
    k = _ou_kernel(rng, 2, m, per_sensor)
    t = np.cumsum(np.where(rng.random(300) < 0.1, 0.0, rng.exponential(0.2, 300)))
    fast = sample_ou_frames(k, t, m, seed=11)
    draws = np.random.default_rng(11)
    paths = _StateSpacePaths(k, m)
    state = paths.start(draws)
    general = np.empty((t.size, m))
    dts = np.concatenate([[0.0], np.diff(t)])
    paths.advance(state, dts, draws.standard_normal((t.size, *state.shape)), general)
    general += k.parameter_values(m)[-1] * draws.standard_normal((t.size, m))
    np.testing.assert_allclose(fast, general, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------
# 3. Matern-3/2: dense Cholesky, celerite2, scikit-learn, REML gradient, Fisher
# ---------------------------------------------------------------------------


def celerite2_matern(y: FloatArray, kernel: StateSpaceKernel, spacing: float) -> FloatArray:
    """Per-sensor log-likelihood by celerite2's Matern32Term on the observed frames.

    celerite2 approximates the Matern-3/2 kernel by a complex term with parameter eps;
    its kernel is exact up to O((eps tau)^2) relative.  eps = 1e-7 and tau <= 25 s give
    < 1e-11, measured agreement ~1e-13 of the magnitude (eps = 1e-3 would give 1e-6).
    """
    m = y.shape[1]
    vals = kernel.parameter_values(m)
    out = np.empty(m)
    for i in range(m):
        rate, scale, noise = vals[:, i]
        obs = ~np.isnan(y[:, i])
        t = np.flatnonzero(obs) * spacing
        term = cterms.Matern32Term(sigma=scale, rho=math.sqrt(3.0) / rate, eps=1e-7)
        gp = celerite2.GaussianProcess(term, mean=0.0)
        gp.compute(t, diag=np.full(t.size, noise**2))
        out[i] = gp.log_likelihood(y[obs, i])
    return out


@SETTINGS
@given(
    n=st.integers(2, 500),
    m=st.integers(1, 3),
    lam_delta=log_uniform(1e-3, 3.0),
    sigma=st.floats(0.05, 2.0),
    scale=st.floats(0.3, 3.0),
    missing=st.sampled_from([0.0, 0.2]),
    per_sensor=st.booleans(),
    seed=st.integers(0, 2**31),
)
def test_matern32_loglik_matches_dense_and_celerite2(
    n: int,
    m: int,
    lam_delta: float,
    sigma: float,
    scale: float,
    missing: float,
    per_sensor: bool,
    seed: int,
) -> None:
    spacing = 0.05
    rate: float | FloatArray = lam_delta / spacing
    if per_sensor:
        rate = rate * (1.0 + np.arange(m))
    k = Matern32Kernel(rate=rate, noise=sigma, scale=scale)
    y = punch_holes(sample_ou_frames(k, np.arange(n) * spacing, m, seed=seed), missing, seed)
    ours = log_likelihood(y, k, spacing, per_sensor=True)
    mag = dense_loglik_magnitude(y, k, spacing)
    assert_close(ours, dense_loglik(y, k, spacing), mag)
    assert_close(ours, celerite2_matern(y, k, spacing), mag)


def test_matern32_several_spacings_and_mixed_sum() -> None:
    """Candidate spacings at once, and an OU + Matern-3/2 sum (3-state, general path)."""
    k = Matern32Kernel(rate=2.0, noise=0.3) + OUKernel(rate=0.3, scale=0.6)
    y = punch_holes(sample_ou_frames(k, np.arange(200) * 0.1, 3, seed=2), 0.1, 2)
    spacings = np.array([0.01, 0.1, 0.5, 2.0])
    ours = log_likelihood(y, k, spacings, per_sensor=True)
    assert_close(ours, dense_loglik(y, k, spacings), dense_loglik_magnitude(y, k, spacings))


@pytest.mark.parametrize("seed", range(5))
def test_general_shared_gain_equals_general(seed: int) -> None:
    """The general path's shared-gain variant (one covariance recursion for all sensors,
    shared kernel, complete frames) equals the per-sensor general recursion."""
    rng = np.random.default_rng(seed)
    k = Matern32Kernel(rate=float(rng.uniform(0.5, 5)), noise=float(rng.uniform(0.01, 1))) + (
        OUKernel(rate=float(rng.uniform(0.1, 1)), scale=float(rng.uniform(0.2, 1)))
    )
    y = sample_ou_frames(k, np.arange(150) * 0.1, 7, seed=seed)
    spacings = np.geomspace(1e-3, 2.0, 11)
    form = k.state_space(7, spacings)
    shared, general = np.empty((11, 7)), np.empty((11, 7))
    statespace.loglik_regular_shared(
        y, form.h, form.p_inf[0], form.phi[0], form.q[0], float(form.r[0]), shared
    )
    statespace.loglik_regular(
        np.ascontiguousarray(y.T), form.h, form.p_inf, form.phi, form.q, form.r, general
    )
    np.testing.assert_allclose(shared, general, rtol=0, atol=1e-11 * np.abs(general).max())
    np.testing.assert_array_equal(log_likelihood(y, k, spacings, per_sensor=True), shared)


def _reml_general(y: FloatArray, t: FloatArray, k: StateSpaceKernel) -> tuple[float, FloatArray]:
    objective = RemlObjective(k, np.ascontiguousarray(y[None, :]), np.diff(t))
    values, grads = objective(k.theta)
    return float(values[0]), grads[0].copy()


@SETTINGS
@given(
    n=st.integers(3, 300),
    log_rate=st.floats(math.log(0.2), math.log(20.0)),
    log_scale=st.floats(math.log(0.3), math.log(3.0)),
    log_noise=st.floats(math.log(0.02), math.log(2.0)),
    mean=st.floats(-10, 10),
    missing=st.sampled_from([0.0, 0.2]),
    mixed=st.booleans(),
    seed=st.integers(0, 2**31),
)
def test_matern32_reml_value_and_gradient(
    n: int,
    log_rate: float,
    log_scale: float,
    log_noise: float,
    mean: float,
    missing: float,
    mixed: bool,
    seed: int,
) -> None:
    """REML (unknown mean, uneven timestamps, NaNs) vs dense; gradient vs a 5-point central
    difference of the dense REML, h = 1e-3 (truncation ~h^4 f^(5)/30, rounding ~eps |f| / h:
    tolerance 1e-7 (|grad| + magnitude), as in test_likelihood.py)."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.exponential(0.1, n))
    k: StateSpaceKernel = Matern32Kernel(
        rate=math.exp(log_rate), noise=math.exp(log_noise), scale=math.exp(log_scale)
    )
    if mixed:
        k = k + OUKernel(rate=0.5, scale=0.5)
    y = sample_ou_frames(k, t, 1, mean=mean, seed=seed)[:, 0]
    y = punch_holes(y[:, None], missing, seed)[:, 0]
    if np.sum(~np.isnan(y)) < 2:
        y[:2] = 0.5
    val, grad = _reml_general(y, t, k)
    ref = dense_reml(y, t, k)
    obs = ~np.isnan(y)
    kd = dense_sensor_covariance(t[obs], k)
    _, logdet = np.linalg.slogdet(kd)
    mag = abs(logdet) + float(y[obs] @ np.linalg.solve(kd, y[obs] - mean)) + n * 2.0 + abs(mean)
    assert abs(val - ref) <= RTOL * mag
    mu, var = gls_mean(k, y, np.diff(t), k.theta)
    mu_ref = float(np.linalg.solve(kd, np.ones(obs.sum())) @ y[obs]) / float(
        np.sum(np.linalg.solve(kd, np.ones(obs.sum())))
    )
    assert abs(mu - mu_ref) <= 1e-9 * (abs(mu_ref) + math.sqrt(var))
    h = 1e-3
    theta = k.theta
    fd = np.empty_like(theta)
    for p in range(theta.size):
        e = np.zeros_like(theta)
        e[p] = h

        def f(s: float, e: FloatArray = e) -> float:
            return dense_reml(y, t, k.with_theta(theta + s * e))

        fd[p] = (-f(2) + 8 * f(1) - 8 * f(-1) + f(-2)) / (12 * h)
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-7 * (np.max(np.abs(grad)) + mag))


@SETTINGS
@given(
    n=st.integers(2, 300),
    lam_delta=log_uniform(1e-3, 5.0),
    sigma=st.floats(0.05, 2.0),
    missing=st.sampled_from([0.0, 0.3]),
    first_missing=st.booleans(),
    mixed=st.booleans(),
    seed=st.integers(0, 2**31),
)
def test_matern32_fisher_matches_dense_trace(
    n: int,
    lam_delta: float,
    sigma: float,
    missing: float,
    first_missing: bool,
    mixed: bool,
    seed: int,
) -> None:
    """I(Delta) by the state-space recursion == 1/2 tr(K^-1 dK K^-1 dK) (dense), with gaps.

    A sum of non-negative terms (no cancellation): 1e-8 relative, measured ~1e-13.
    """
    spacing = 0.1
    k: StateSpaceKernel = Matern32Kernel(rate=lam_delta / spacing, noise=sigma, scale=1.2)
    if mixed:
        k = k + OUKernel(rate=3 * lam_delta / spacing, scale=0.4)
    observed = np.random.default_rng(seed).random(n) >= missing
    observed[0] = not first_missing
    if observed.sum() == 0:
        observed[-1] = True
    ref = dense_fisher_spacing(observed, k, spacing)
    ours = fisher_information(observed[:, None], k, spacing * max(n - 1, 1))[0]
    assert ours * max(n - 1, 1) ** 2 == pytest.approx(ref, rel=1e-8)


def test_matern32_reml_matches_sklearn() -> None:
    """REML calibration of one Matern-3/2 sensor vs scikit-learn maximising the same objective
    (Matern(nu=1.5) with length scale sqrt(3)/lambda, plus the fixed constant kernel c 11'
    that turns its ML into REML; see test_calibration.test_matches_sklearn_reml for why
    the two optima must agree to 0.01 standard errors)."""
    truth = Matern32Kernel(rate=2.0, noise=0.3, scale=1.0)
    t = np.arange(300) * 0.1
    y = sample_ou_frames(truth, t, 1, mean=3.0, seed=4)[:, 0]
    cal = calibrate(y[:, None], t, kernel="matern32", measure_dependence=False)
    assert isinstance(cal.kernel, Matern32Kernel)
    ours = np.ravel(cal.kernel.parameter_values(1))  # rate, scale, noise
    sk = ConstantKernel(1.0) * Matern(length_scale=1.0, nu=1.5) + WhiteKernel(0.1)
    sk = sk + ConstantKernel(1e6, constant_value_bounds="fixed")
    gp = GaussianProcessRegressor(sk, alpha=0.0, n_restarts_optimizer=3, random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(t[:, None], y)
    a2, ell, s2 = np.exp(gp.kernel_.theta)
    theirs = np.array([math.sqrt(3.0) / ell, math.sqrt(a2), math.sqrt(s2)])
    se_log = np.array([float(np.ravel(cal.stderr[n])[0]) for n in ("rate", "scale", "noise")])
    se_log = se_log / ours
    assert np.all(np.isfinite(se_log))
    np.testing.assert_array_less(np.abs(np.log(ours / theirs)), 0.01 * se_log.max())
    best = dense_reml(y, t, Matern32Kernel(rate=ours[0], scale=ours[1], noise=ours[2]))
    other = dense_reml(y, t, Matern32Kernel(rate=theirs[0], scale=theirs[1], noise=theirs[2]))
    assert best >= other - 1e-9 * abs(other)
    assert cal.log_likelihood == pytest.approx(best, rel=1e-9)


# ---------------------------------------------------------------------------
# 4. exact simulation: sample autocovariance vs value(lag), Isserlis standard errors
# ---------------------------------------------------------------------------


def _autocov_sd(k: StateSpaceKernel, n: int, dt: float, lag: int, m: int) -> float:
    """sd of mean_i mean_k y_ik y_i(k+lag) over m independent sensors (Isserlis):
    Var = 1/(n-L)^2 sum_{k,k'} [K(k-k')^2 + K(k-k'-L) K(k-k'+L)] / m."""
    kd = dense_sensor_covariance(np.arange(n) * dt, k)
    a = np.arange(n - lag)
    c1 = kd[np.ix_(a, a)] * kd[np.ix_(a + lag, a + lag)]
    c2 = kd[np.ix_(a, a + lag)] * kd[np.ix_(a + lag, a)]
    return math.sqrt(float((c1 + c2).sum()) / (n - lag) ** 2 / m)


@pytest.mark.parametrize(
    "kernel",
    [
        Matern32Kernel(rate=1.5, noise=0.2, scale=1.1),
        Matern32Kernel(rate=np.array([0.5, 1.5, 4.0, 1.0]), noise=0.1),
        Matern32Kernel(rate=3.0, noise=0.0) + OUKernel(rate=0.4, scale=0.7),
    ],
    ids=["matern32", "matern32-per-sensor", "matern32+ou"],
)
def test_simulation_autocovariance_matches_kernel(kernel: StateSpaceKernel) -> None:
    """Exact draws (20 seeds x 400 sensors, pooled per sensor kernel) vs the kernel.

    Two kinds of z statistics, each with its standard error from Isserlis' theorem:
    the time-averaged autocovariance at six lags (the transitions), and the ensemble
    (co)variance of single frames at the start, middle and end (the stationary start
    and the process noise: a path started without its velocity state, or with Q 6 %
    low, moves them by 4-8 sd).  All |z| < 4.5: a false alarm per kernel has
    probability < 1e-4 even counting the 11 statistics as independent.
    """
    n, m, dt = 120, 400, 0.1
    groups = kernel.n_sensors or 1
    cols = np.arange(m) % groups
    full = kernel.select(cols) if kernel.n_sensors else kernel
    draws = np.concatenate(
        [sample_ou_frames(full, np.arange(n) * dt, m, seed=seed) for seed in range(20)], axis=1
    )
    zs = []
    for c in range(groups):
        sub = kernel.select([c]) if kernel.n_sensors else kernel
        y = draws[:, np.tile(cols, 20) == c]
        r = y.shape[1]
        kd = dense_sensor_covariance(np.arange(n) * dt, sub)
        for lag in (0, 1, 2, 5, 10, 30):
            est = float(np.mean(y[: n - lag] * y[lag:]))
            zs.append((est - kd[0, lag]) / _autocov_sd(sub, n, dt, lag, r))
        for a, b in ((0, 0), (1, 1), (5, 5), (n - 1, n - 1), (0, 1), (5, 6), (n - 2, n - 1)):
            est = float(np.mean(y[a] * y[b]))
            sd = math.sqrt((kd[a, a] * kd[b, b] + kd[a, b] ** 2) / r)
            zs.append((est - kd[a, b]) / sd)
    z = np.array(zs)
    assert np.max(np.abs(z)) < 4.5, np.round(z, 1)


def test_world_advances_a_matern_path_exactly() -> None:
    """OUWorld with a Matern-3/2 kernel: frames taken in pieces (advance 0.37 s at a
    time) have the kernel's lag-1 autocovariance, like frames drawn at once."""
    k = Matern32Kernel(rate=2.0, noise=0.1)
    w = OUWorld(k, n_sensors=300, rate_hz=10.0)
    w.reset(3)
    frames = np.concatenate([w.advance(0.37)[1] for _ in range(30)])
    n = frames.shape[0]
    est = float(np.mean(frames[:-1] * frames[1:]))
    assert abs(est - float(k.value(0.1))) < 4.5 * _autocov_sd(k, n, 0.1, 1, 300)


# ---------------------------------------------------------------------------
# 5. calibration, estimation, the registry and the CLI with Matern-3/2
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def matern_log() -> tuple[FloatArray, FloatArray, Matern32Kernel]:
    truth = Matern32Kernel(rate=1.5, noise=0.25, scale=1.0)
    t = np.arange(600) / 10.0
    means = np.random.default_rng(1).normal(0, 3, 30)
    return sample_ou_frames(truth, t, 30, mean=means, seed=2), t, truth


def test_calibrate_matern32_recovers_truth(
    matern_log: tuple[FloatArray, FloatArray, Matern32Kernel],
) -> None:
    """Shared Matern-3/2 fit on 30 sensors x 60 s: every parameter within 4 of its standard
    errors of the truth; the per-sensor fit keeps its family and every sensor."""
    y, t, truth = matern_log
    cal = calibrate(y, t, shared=True, kernel="matern32", measure_dependence=False)
    assert cal.kernel_family == "matern32" and cal.included.size == 30
    for name in ("rate", "scale", "noise"):
        got, want = float(getattr(cal.kernel, name)), float(getattr(truth, name))
        se = float(np.ravel(cal.stderr[name])[0])
        assert abs(got - want) < 4 * se, (name, got, want, se)
    per = calibrate(y[:, :4], t, kernel="matern32", measure_dependence=False)
    assert isinstance(per.kernel, Matern32Kernel) and per.kernel.n_sensors == 4
    assert per.stderr["rate"].shape == (4,)
    back = Calibration.from_json(per.to_json())
    assert back.to_dict() == per.to_dict()
    # BIC prefers the true family over the OU kernels on this log
    ou = calibrate(y, t, shared=True, n_terms="auto", measure_dependence=False)
    assert cal.log_likelihood > ou.log_likelihood + 10.0


def test_estimate_and_tracker_with_matern32(
    matern_log: tuple[FloatArray, FloatArray, Matern32Kernel],
) -> None:
    """estimate_elapsed_time and the streaming tracker run on a Matern-3/2 calibration: the
    tracker's likelihood equals the batch one after every frame, and 40 estimates of a 3 s
    interval are unbiased within 4 standard errors of their mean."""
    _, _, truth = matern_log
    cal = Calibration.from_kernel(truth, 0.0, 30)
    maps = []
    for seed in range(40):
        y = sample_ou_frames(truth, np.linspace(0.0, 3.0, 30), 30, seed=100 + seed)
        maps.append(estimate_elapsed_time(y, cal).map)
    maps_a = np.array(maps)
    assert abs(maps_a.mean() - 3.0) < 4 * maps_a.std(ddof=1) / math.sqrt(maps_a.size)
    y = sample_ou_frames(truth, np.arange(25) * 0.1, 30, seed=7)
    y[4, 3] = np.nan
    tr = ElapsedTimeTracker(cal, spacing_grid=np.geomspace(0.01, 1.0, 30))
    for n, frame in enumerate(y, start=1):
        tr.update(frame)
        if n >= 2:
            ref = log_likelihood(y[:n], truth, tr.spacing_grid)
            np.testing.assert_allclose(tr._ll, ref, rtol=1e-10)
    assert np.isfinite(tr.estimate().crb_sd)


def test_registry_offers_families_and_takes_new_ones(
    matern_log: tuple[FloatArray, FloatArray, Matern32Kernel],
) -> None:
    """The registry names the CLI help lists, resolves ouJ and kind sums, rejects the unknown,
    and a family registered here is calibrated by name without editing any module."""
    assert kernel_family_names()[:3] == ("ou", "ou2", "matern32")
    for name in kernel_family_names():
        assert name in cli._KERNEL_FAMILIES_HELP
    assert len(get_kernel_family("ou3").term_types) == 3
    assert get_kernel_family("matern32+ou").template().kinds == ("matern32", "ou")
    with pytest.raises(ValueError, match="unknown kernel family"):
        get_kernel_family("ou0")
    assert len(get_kernel_family("ou8").term_types) == 8
    for too_many in ("ou9", "ou1000", "+".join(["ou"] * 9)):
        with pytest.raises(ValueError, match=r"has [0-9]+ terms; at most 8"):
            get_kernel_family(too_many)
    y, t, _ = matern_log
    family = KernelFamily("smooth-and-slow", (Matern32Term, OUTerm), "test family")
    register_kernel_family(family)
    try:
        with pytest.raises(ValueError, match="already registered"):
            register_kernel_family(family)
        cal = calibrate(y[:, :3], t, kernel="smooth-and-slow", measure_dependence=False)
        assert cal.kernel.kinds == ("matern32", "ou") and cal.stderr["rate"].shape == (2, 3)
    finally:
        del KERNEL_FAMILIES["smooth-and-slow"]


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_calibrate_matern32(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "m.npz"
    code, _, err = _run(
        [
            "simulate",
            "--duration",
            "40",
            "-w",
            "n_sensors=3",
            "-w",
            "kernel_spec=matern32:rate=2,noise=0.2",
            "--seed",
            "1",
            "--out",
            str(log),
        ],
        capsys,
    )
    assert code == 0, err
    out_json = tmp_path / "c.json"
    code, out, err = _run(
        ["calibrate", str(log), "--out", str(out_json), "--kernel", "matern32"], capsys
    )
    assert code == 0, err
    assert "kernel matern32" in out
    data = json.loads(out_json.read_text())
    assert (
        data["kernel"]["family"] == "matern32" and data["kernel"]["terms"][0]["kind"] == "matern32"
    )
    code, out, err = _run(
        ["calibrate", str(log), "--out", str(tmp_path / "x.json"), "--kernel", "sho"], capsys
    )
    assert code == 2 and len(err.strip().splitlines()) == 1 and "matern32" in err
    assert not (tmp_path / "x.json").exists()


# ---------------------------------------------------------------------------
# 6. calibration files written before the extension point
# ---------------------------------------------------------------------------

FIXTURE = Path(__file__).parent / "data" / "calibrations_main_9b60aef.json"


def _flat_numbers(d: object, prefix: str = "") -> dict[str, object]:
    """Every leaf of a nested dict/list, by its path."""
    if isinstance(d, dict):
        return {
            k: v for key, val in d.items() for k, v in _flat_numbers(val, f"{prefix}/{key}").items()
        }
    if isinstance(d, list):
        return {
            k: v for i, val in enumerate(d) for k, v in _flat_numbers(val, f"{prefix}[{i}]").items()
        }
    return {prefix: d}


#: the BLAS kernels OpenBLAS chose on the machine that wrote FIXTURE (an AVX-512 Intel
#: CPU); L-BFGS-B's dot products round by them, so an optimiser's path is the same to
#: the bit only where the same kernels run (``OPENBLAS_CORETYPE=SkylakeX`` reproduces
#: the file exactly on an AVX-512 AMD machine, whose default, Haswell, does not)
FIXTURE_BLAS = "SkylakeX"


def _blas_architecture() -> str:
    """The architecture of the first OpenBLAS this process loaded ('' if none)."""
    info = [i for i in threadpool_info() if i.get("internal_api") == "openblas"]
    return str(info[0].get("architecture", "")) if info else ""


def _assert_same_fit(got: dict[str, object], want: dict[str, object]) -> None:
    """Every number of a calibration file equal to the optimiser's resolution: 1e-5
    relative (the spread of the solutions from different starts); an interval's ends,
    exp(log theta +- 1.96 se), move by that times 1 + its half-width in log units, which
    is large for a parameter the data hardly pin down (a noise of 0.09 with a 95 %
    interval 4e-4 to 21)."""
    assert got.keys() == want.keys()
    for key, value in want.items():
        if not isinstance(value, float):
            assert got[key] == value, key
            continue
        rel = 1e-5
        if key.startswith("/interval95/"):
            name, rest = key[len("/interval95/") :].split("[", 1)
            index = rest.split("]", 1)[1]  # the parameter's index after the [end] one
            lo, hi = want[f"/interval95/{name}[0]{index}"], want[f"/interval95/{name}[1]{index}"]
            assert isinstance(lo, float) and isinstance(hi, float)
            rel *= 1.0 + 0.5 * math.log(hi / lo)
        assert got[key] == pytest.approx(value, rel=rel, abs=1e-12), key


@pytest.mark.parametrize("case", ["ou_shared", "ou2_per_sensor"])
def test_old_calibration_files_give_identical_numbers(
    case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Files and numbers written by the code of commit 9b60aef (before the kernel terms):
    the file loads and re-serialises unchanged, and the likelihood, the estimate, the
    Fisher information and the kernel values are equal to the last bit; recalibrating the
    same log with the plain REML recursion and every optimiser start run to its end
    gives the same file where the same BLAS kernels run as when it was written (else the
    same REML to 1e-12 and the fit to the optimiser's resolution), and with the defaults
    (steady-state shortcut, repeated starts abandoned) the same REML (to 1e-12) and the
    same fit to the optimiser's resolution."""
    data = json.loads(FIXTURE.read_text())
    ref = data[case]
    probe = np.array([[np.nan if v is None else v for v in row] for row in data["probe"]])
    cal = Calibration.from_dict(ref["calibration"])
    # fields added since (frame_spacing) are the only difference
    assert set(cal.to_dict()) - set(ref["calibration"]) <= {"frame_spacing"}
    assert {k: cal.to_dict()[k] for k in ref["calibration"]} == ref["calibration"]
    ll = log_likelihood(probe, cal.kernel, np.array(ref["spacings"]), per_sensor=True)
    assert ll.tolist() == ref["loglik"]
    est = estimate_elapsed_time(probe + cal.mean, cal)
    assert (est.map, est.sd, est.crb_sd) == (ref["estimate_map"], ref["estimate_sd"], ref["crb_sd"])
    info = fisher_information(~np.isnan(probe), cal.kernel, 4.0)
    assert info.tolist() == ref["fisher"]
    assert np.ravel(cal.kernel.value(np.array([0.0, 0.3, 2.0]))).tolist() == ref["value"]
    truth = OUSumKernel(rates=[0.4, 5.0], scales=[1.0, 0.6], noise=0.2)
    t = np.arange(400) * 0.1
    y = sample_ou_frames(truth, t, 4, mean=np.array([1.0, -2.0, 0.5, 3.0]), seed=3)
    y[50:60, 2] = np.nan
    opts = {"ou_shared": dict(shared=True, n_terms=1), "ou2_per_sensor": dict(n_terms=2)}[case]
    with monkeypatch.context() as patch:
        patch.setattr(reml, "STEADY_STATE", False)
        patch.setattr(reml, "SAME_OPTIMUM", 0.0)
        again = calibrate(y, t, measure_dependence=False, **opts).to_dict()  # type: ignore[arg-type]
    want = _flat_numbers(ref["calibration"])
    if _blas_architecture() == FIXTURE_BLAS:
        assert {k: again[k] for k in ref["calibration"]} == ref["calibration"]
    else:
        assert again["log_likelihood"] == pytest.approx(
            ref["calibration"]["log_likelihood"], rel=1e-12
        )
        _assert_same_fit(_flat_numbers({k: again[k] for k in ref["calibration"]}), want)
    fast = calibrate(y, t, measure_dependence=False, **opts).to_dict()  # type: ignore[arg-type]
    assert fast["log_likelihood"] == pytest.approx(ref["calibration"]["log_likelihood"], rel=1e-12)
    _assert_same_fit(_flat_numbers({k: fast[k] for k in ref["calibration"]}), want)


# ---------------------------------------------------------------------------
# 7. a new term kind, defined here and nowhere else
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _CosineTerm(Term):
    """a^2 exp(-lambda |d|) cos(omega d): a damped rotation of a 2-d state (celerite's
    complex term with b = 0), with a third parameter; only this class is written."""

    kind: ClassVar[str] = "test_cosine"
    parameter_names: ClassVar[tuple[str, ...]] = ("rate", "scale", "frequency")
    state_dim: ClassVar[int] = 2
    observation: ClassVar[tuple[float, ...]] = (1.0, 0.0)

    rate: Param
    scale: Param = 1.0
    frequency: Param = 1.0

    @classmethod
    def covariance(cls, values: FloatArray, lag: FloatArray) -> FloatArray:
        out: FloatArray = values[1] ** 2 * np.exp(-values[0] * lag) * np.cos(values[2] * lag)
        return out

    @classmethod
    def stationary_covariance(cls, values: FloatArray) -> FloatArray:
        return (values[1] ** 2)[:, None, None] * np.eye(2)

    @staticmethod
    def _rotation(values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        w = values[2][:, None] * gaps[None, :]
        rot = np.empty((*w.shape, 2, 2))
        rot[..., 0, 0] = rot[..., 1, 1] = np.cos(w)
        rot[..., 0, 1], rot[..., 1, 0] = -np.sin(w), np.sin(w)
        drot = np.empty_like(rot)  # d rot / d w
        drot[..., 0, 0] = drot[..., 1, 1] = -np.sin(w)
        drot[..., 0, 1], drot[..., 1, 0] = -np.cos(w), np.cos(w)
        return rot, drot

    @classmethod
    def discretise(cls, values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        u = values[0][:, None] * gaps[None, :]
        rot, _ = cls._rotation(values, gaps)
        q = -((values[1] ** 2)[:, None] * np.expm1(-2.0 * u))[..., None, None] * np.eye(2)
        return np.exp(-u)[..., None, None] * rot, q

    @classmethod
    def log_parameter_derivatives(
        cls, values: FloatArray, gaps: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        lam, a2, om = values[0][:, None], (values[1] ** 2)[:, None], values[2][:, None]
        u, w = lam * gaps[None, :], om * gaps[None, :]
        phi, q = cls.discretise(values, gaps)
        _, drot = cls._rotation(values, gaps)
        e = np.exp(-u)[..., None, None]
        dphi = np.stack([-u[..., None, None] * phi, 0 * phi, e * w[..., None, None] * drot], 2)
        dq_l = (2.0 * a2 * u * np.exp(-2.0 * u))[..., None, None] * np.eye(2)
        dq = np.stack([dq_l, 2.0 * q, 0 * q], 2)
        p = cls.stationary_covariance(values)
        return dphi, dq, np.stack([0 * p, 2.0 * p, 0 * p], 1)

    @classmethod
    def gap_derivatives(cls, values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        lam, a2, om = values[0][:, None], (values[1] ** 2)[:, None], values[2][:, None]
        u = lam * gaps[None, :]
        phi, _ = cls.discretise(values, gaps)
        _, drot = cls._rotation(values, gaps)
        dphi = -lam[..., None, None] * phi + (np.exp(-u) * om)[..., None, None] * drot
        dq = (2.0 * a2 * lam * np.exp(-2.0 * u))[..., None, None] * np.eye(2)
        return dphi, dq

    @classmethod
    def start_theta(cls, rate: float, variance: float) -> list[float]:
        return [math.log(rate), 0.5 * math.log(variance), math.log(rate)]


def test_a_new_term_kind_is_one_class() -> None:
    """A term kind defined in this test (with a third parameter) runs through every
    consumer -- likelihood, REML gradient, Fisher, simulation, calibration, JSON -- once
    it is in TERM_KINDS; checked against a dense computation written here."""
    TERM_KINDS["test_cosine"] = _CosineTerm
    try:
        k = SumKernel(terms=[_CosineTerm(rate=0.5, scale=1.0, frequency=2.0)], noise=0.3)
        assert k.theta_names == ("rate_1", "scale_1", "frequency_1", "noise")
        t = np.arange(150) * 0.1
        y = punch_holes(sample_ou_frames(k, t, 3, seed=1), 0.1, 1)
        for i in range(3):  # likelihood vs dense Cholesky of the closed form
            obs = ~np.isnan(y[:, i])
            lag = np.abs(t[obs][:, None] - t[obs][None, :])
            kd = np.exp(-0.5 * lag) * np.cos(2.0 * lag) + 0.09 * np.eye(obs.sum())
            sign, logdet = np.linalg.slogdet(kd)
            quad = float(y[obs, i] @ np.linalg.solve(kd, y[obs, i]))
            dense = -0.5 * (logdet + quad + obs.sum() * math.log(2 * math.pi))
            ours = log_likelihood(y[:, [i]], k, 0.1)
            assert sign > 0 and ours == pytest.approx(dense, rel=1e-10)
        value, grad = _reml_general(y[:, 0], t, k)  # analytic gradient vs differences
        h = 1e-5
        for p in range(4):
            e = np.zeros(4)
            e[p] = h
            up = _reml_general(y[:, 0], t, k.with_theta(k.theta + e))[0]
            down = _reml_general(y[:, 0], t, k.with_theta(k.theta - e))[0]
            assert grad[p] == pytest.approx((up - down) / (2 * h), rel=1e-6, abs=1e-6)
        assert np.isfinite(value) and fisher_information(~np.isnan(y), k, 5.0).min() > 0
        register_kernel_family(KernelFamily("test_cosine", (_CosineTerm,)))
        big = sample_ou_frames(k, np.arange(600) * 0.1, 20, seed=2)
        cal = calibrate(
            big, np.arange(600) * 0.1, shared=True, kernel="test_cosine", measure_dependence=False
        )
        got = float(np.ravel(cal.kernel.parameter_values(1))[2])
        assert abs(got - 2.0) < 4 * float(np.ravel(cal.stderr["frequency"])[0])
        assert kernel_from_dict(cal.kernel.to_dict()).to_dict() == cal.kernel.to_dict()
    finally:
        TERM_KINDS.pop("test_cosine", None)
        KERNEL_FAMILIES.pop("test_cosine", None)

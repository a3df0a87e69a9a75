"""Binomial maximum likelihood for psychometric functions, for many data sets at once.

The numerical core behind :func:`chronoception.analysis.fit_psychometric`: every function
takes a batch of B data sets observed at the same L intervals (long-choice counts
``k[B, L]`` out of ``n[B, L]`` trials), so that bootstrap replicates, profile-likelihood
points and simulated observers are all fitted in one vectorised pass.

Parameter vector (last axis of ``theta``, length 4): ``(pse_s, log_scale, guess, lapse)``
with ``log_scale = log(sigma)`` (parametrisation "sigma") or ``log(sigma / pse)``
(parametrisation "weber", for the Weber fraction's profile). The model is
``psi = gamma + (1 - gamma - lambda) F((x - pse) / sigma)`` (see :mod:`.sigmoids`).

The log-likelihood (Wichmann & Hill 2001a, eq. 2) is
``l = sum_i log C(n_i, k_i) + k_i log psi_i + (n_i - k_i) log(1 - psi_i)``; it is maximised
by Levenberg-Marquardt steps on Fisher scoring (expected information
``I = sum_i n_i / (psi_i (1 - psi_i)) dpsi_i dpsi_i^T``), with box constraints handled by
an active set (a coordinate at a bound whose gradient points outwards is held), from the
best point of a coarse grid (as psignifit 4 starts from its grid; Schütt et al. 2016).
Profile-likelihood intervals are the sets where ``2 (l_max - l_profile) <= chi2_1(level)``
(the likelihood-ratio interval), found by bracketing and Illinois regula falsi; the
parametric bootstrap (Wichmann & Hill 2001b) refits binomial draws from the fitted curve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import gammaln, xlogy
from scipy.stats import chi2

from ..arrays import BoolArray, FloatArray
from .sigmoids import Sigmoid, sigmoid_cdf, sigmoid_pdf

__all__ = [
    "ModelSpec",
    "SearchBox",
    "deviance",
    "fit_batch",
    "grid_start",
    "log_binomial_coefficients",
    "log_likelihood_kernel",
    "model_probabilities",
    "parametric_bootstrap",
    "profile_interval",
    "search_box",
    "to_parametrisation",
]

#: probabilities are kept in [EPS, 1 - EPS] inside logarithms (as the historic fit did)
EPS = 1e-12


@dataclass(frozen=True)
class ModelSpec:
    """Which psychometric function is fitted and which of its asymptotes are free.

    ``guess`` / ``lapse`` hold a fixed rate, or None when the rate is fitted; ``tied``
    makes the guess rate equal to the lapse rate (psignifit's "equal asymptote"), both
    then carried by the lapse coordinate.
    """

    sigmoid: Sigmoid
    guess: float | None
    lapse: float | None
    tied: bool
    guess_max: float
    lapse_max: float

    @property
    def free(self) -> BoolArray:
        """Which of (pse, log_scale, guess, lapse) are optimised."""
        return np.array(
            [True, True, self.guess is None and not self.tied, self.lapse is None], dtype=bool
        )

    @property
    def n_free(self) -> int:
        return int(self.free.sum())


@dataclass(frozen=True)
class SearchBox:
    """Bounds of the four coordinates in one parametrisation."""

    lower: FloatArray
    upper: FloatArray
    weber: bool


def search_box(x: FloatArray, spec: ModelSpec, weber: bool = False) -> SearchBox:
    """The region searched by the fit and by the intervals (an interval reaching its edge
    is open): PSE within the tested range +- 2 ranges, sigma from 1/100 of the smallest
    spacing of the intervals to 10 ranges, asymptotes in [0, cap] (or fixed)."""
    levels = np.unique(x)
    lo, hi = float(levels[0]), float(levels[-1])
    span = hi - lo
    sigma_lo, sigma_hi = float(np.diff(levels).min()) / 100.0, 10.0 * span
    guess = (0.0, spec.guess_max) if spec.guess is None else (spec.guess, spec.guess)
    lapse = (0.0, spec.lapse_max) if spec.lapse is None else (spec.lapse, spec.lapse)
    if spec.tied:
        guess = lapse
    pse = (lo - 2.0 * span, hi + 2.0 * span)
    scale = (np.log(sigma_lo), np.log(sigma_hi))
    if weber:
        if lo <= 0.0:
            raise ValueError("a Weber fraction needs positive intervals")
        pse = (max(pse[0], lo / 100.0), pse[1])
        scale = (np.log(sigma_lo / pse[1]), np.log(sigma_hi / pse[0]))
    return SearchBox(
        np.array([pse[0], scale[0], guess[0], lapse[0]]),
        np.array([pse[1], scale[1], guess[1], lapse[1]]),
        weber,
    )


def to_parametrisation(theta: FloatArray, weber: bool) -> FloatArray:
    """Convert "sigma" coordinates to "weber" ones (or return a copy when ``weber`` is
    False): log(sigma / pse) = log sigma - log pse."""
    out = np.array(theta, dtype=np.float64, copy=True)
    if weber:
        out[..., 1] = theta[..., 1] - np.log(theta[..., 0])
    return out


def _sigma(theta: FloatArray, weber: bool) -> FloatArray:
    scale: FloatArray = np.exp(theta[..., 1])
    return scale * theta[..., 0] if weber else scale


def model_probabilities(
    theta: FloatArray, x: FloatArray, spec: ModelSpec, weber: bool
) -> FloatArray:
    """psi [B, L]: P(Long) of each parameter vector of ``theta`` [B, 4] at ``x`` [L]."""
    z = (x - theta[:, 0:1]) / _sigma(theta, weber)[:, None]
    g, lam = theta[:, 2:3], theta[:, 3:4]
    out: FloatArray = g + (1.0 - g - lam) * sigmoid_cdf(z, spec.sigmoid)
    return out


def _psi_and_jacobian(
    theta: FloatArray, x: FloatArray, spec: ModelSpec, weber: bool
) -> tuple[FloatArray, FloatArray]:
    """psi [B, L] and d psi / d theta [B, L, 4]."""
    pse = theta[:, 0:1]
    sigma = _sigma(theta, weber)[:, None]
    z = (x - pse) / sigma
    big_f = sigmoid_cdf(z, spec.sigmoid)
    small_f = sigmoid_pdf(z, spec.sigmoid)
    g, lam = theta[:, 2:3], theta[:, 3:4]
    amp = 1.0 - g - lam
    psi = g + amp * big_f
    d_log_sigma = -amp * small_f * z
    d_pse = -amp * small_f / sigma
    if weber:  # sigma = w pse: d log sigma / d pse = 1 / pse at fixed w
        d_pse = d_pse + d_log_sigma / pse
    if spec.tied:  # gamma = lambda: one coordinate moves both asymptotes
        d_guess = np.zeros_like(big_f)
        d_lapse = 1.0 - 2.0 * big_f
    else:
        d_guess = 1.0 - big_f
        d_lapse = -big_f
    return psi, np.stack([d_pse, d_log_sigma, d_guess, d_lapse], axis=-1)


def log_likelihood_kernel(psi: FloatArray, k: FloatArray, n: FloatArray) -> FloatArray:
    """sum_i k_i log psi_i + (n_i - k_i) log(1 - psi_i), psi clipped to [EPS, 1 - EPS]."""
    q = np.clip(psi, EPS, 1.0 - EPS)
    out: FloatArray = (k * np.log(q) + (n - k) * np.log1p(-q)).sum(axis=-1)
    return out


def log_binomial_coefficients(k: FloatArray, n: FloatArray) -> FloatArray:
    """sum_i log C(n_i, k_i) (gamma functions, so non-integer counts are allowed)."""
    out: FloatArray = (gammaln(n + 1.0) - gammaln(k + 1.0) - gammaln(n - k + 1.0)).sum(axis=-1)
    return out


def deviance(psi: FloatArray, k: FloatArray, n: FloatArray) -> FloatArray:
    """2 (l_saturated - l): the likelihood-ratio statistic against one free probability
    per interval (Wichmann & Hill 2001a, eq. 6), with 0 log 0 = 0."""
    p_hat = k / n
    saturated = (xlogy(k, p_hat) + xlogy(n - k, 1.0 - p_hat)).sum(axis=-1)
    out: FloatArray = 2.0 * (saturated - log_likelihood_kernel(psi, k, n))
    return np.maximum(out, 0.0)


def fit_batch(
    x: FloatArray,
    k: FloatArray,
    n: FloatArray,
    theta0: FloatArray,
    spec: ModelSpec,
    box: SearchBox,
    free: BoolArray | None = None,
    max_iter: int = 200,
    xtol: float = 1e-10,
    ftol: float = 1e-15,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Maximise the binomial likelihood of B data sets from ``theta0`` [B, 4].

    ``free`` [B, 4] or [4] (default ``spec.free``) marks the optimised coordinates; the
    others stay at ``theta0`` (profile likelihood fixes one this way). An item is done when
    an accepted step moves no coordinate by more than ``xtol`` or gains less than
    ``ftol (1 + |l|)`` in log-likelihood. Returns theta [B, 4], the log-likelihood
    kernel [B] and a converged flag [B].
    """
    b = k.shape[0]
    mask = np.broadcast_to(spec.free if free is None else free, (b, 4)).copy()
    theta = np.clip(np.array(theta0, dtype=np.float64, copy=True), box.lower, box.upper)
    if spec.tied:
        theta[:, 2] = theta[:, 3]
    ll = log_likelihood_kernel(model_probabilities(theta, x, spec, box.weber), k, n)
    mu = np.full(b, 1e-3)
    done = np.array(~mask.any(axis=1), dtype=bool)
    eye = np.eye(4)
    for _ in range(max_iter):
        idx = np.flatnonzero(~done)
        if idx.size == 0:
            break
        th, kk, nn = theta[idx], k[idx], n[idx]
        psi, jac = _psi_and_jacobian(th, x, spec, box.weber)
        q = np.clip(psi, EPS, 1.0 - EPS)
        var = q * (1.0 - q)
        grad = np.einsum("bl,blp->bp", (kk - nn * q) / var, jac)
        info = np.einsum("bl,blp,blq->bpq", nn / var, jac, jac)
        # active set: a coordinate at a bound whose gradient points outwards is held
        held = ((th <= box.lower) & (grad < 0)) | ((th >= box.upper) & (grad > 0))
        act = mask[idx] & ~held
        diag = np.einsum("bpp->bp", info)
        both = act[:, :, None] & act[:, None, :]
        # Marquardt: (I + mu diag(I)) step = gradient on the active coordinates
        lhs = (
            np.where(both, info, 0.0)
            + eye * np.where(act, mu[idx, None] * diag + 1e-12 * (1.0 + diag), 1.0)[:, None, :]
        )
        step = np.linalg.solve(lhs, np.where(act, grad, 0.0)[..., None])[..., 0]
        trial = np.clip(th + step, box.lower, box.upper)
        if spec.tied:
            trial[:, 2] = trial[:, 3]
        ll_trial = log_likelihood_kernel(model_probabilities(trial, x, spec, box.weber), kk, nn)
        better = ll_trial >= ll[idx]
        moved = np.abs(trial - th).max(axis=1)
        gain = ll_trial - ll[idx]
        theta[idx] = np.where(better[:, None], trial, th)
        ll[idx] = np.where(better, ll_trial, ll[idx])
        mu[idx] = np.where(better, np.maximum(mu[idx] * 0.2, 1e-12), mu[idx] * 10.0)
        small = (moved < xtol) | (gain <= ftol * (1.0 + np.abs(ll[idx])))
        done[idx] = (better & small) | (mu[idx] > 1e12)
    converged = done & (mu < 1e12)
    return theta, ll, converged


def grid_start(
    x: FloatArray, k: FloatArray, n: FloatArray, spec: ModelSpec, box: SearchBox
) -> FloatArray:
    """The best point [B, 4] ("sigma" parametrisation) of a coarse grid: PSE over the
    tested range +- half a range, sigma log-spaced from a quarter of the smallest spacing
    to twice the range, free asymptotes at 0, 0.03 and 0.1 (below their caps)."""
    levels = np.unique(x)
    span = float(levels[-1] - levels[0])
    pse = np.linspace(levels[0] - span / 2, levels[-1] + span / 2, 25)
    sigma = np.geomspace(max(float(np.diff(levels).min()) / 4, np.exp(box.lower[1])), 2 * span, 16)

    def rates(fixed: float | None, cap: float) -> FloatArray:
        if fixed is not None:
            return np.array([fixed])
        return np.array([v for v in (0.0, 0.03, 0.1) if v <= cap])

    lapse = rates(spec.lapse, spec.lapse_max)
    guess = np.array([np.nan]) if spec.tied else rates(spec.guess, spec.guess_max)
    grid = np.array(
        [
            (a, np.log(s), lam if spec.tied else g, lam)
            for a in pse
            for s in sigma
            for g in guess
            for lam in lapse
        ]
    )
    psi = model_probabilities(grid, x, spec, False)[None, :, :]  # [1, G, L]
    best = np.empty((k.shape[0], 4))
    for start in range(0, k.shape[0], 16):  # chunks bound the [chunk, G, L] arrays
        kk, nn = k[start : start + 16], n[start : start + 16]
        ll = log_likelihood_kernel(psi, kk[:, None, :], nn[:, None, :])
        best[start : start + 16] = grid[np.argmax(ll, axis=1)]
    return best


def _standard_errors(
    x: FloatArray, k: FloatArray, n: FloatArray, theta: FloatArray, spec: ModelSpec, box: SearchBox
) -> FloatArray:
    """sqrt(diag(I^-1)) [B, 4] on the coordinates not at a bound (NaN elsewhere)."""
    psi, jac = _psi_and_jacobian(theta, x, spec, box.weber)
    q = np.clip(psi, EPS, 1.0 - EPS)
    info = np.einsum("bl,blp,blq->bpq", n / (q * (1.0 - q)), jac, jac)
    at_bound = (theta <= box.lower + 1e-9) | (theta >= box.upper - 1e-9)
    act = spec.free[None, :] & ~at_bound
    act[:, :2] = True
    both = act[:, :, None] & act[:, None, :]
    lhs = np.where(both, info, 0.0) + np.eye(4) * np.where(act, 1e-12, 1.0)[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = np.linalg.pinv(lhs)
        se = np.sqrt(np.einsum("bpp->bp", cov))
    return np.where(act & np.isfinite(se), se, np.nan)


def profile_interval(
    x: FloatArray,
    k: FloatArray,
    n: FloatArray,
    theta_hat: FloatArray,
    ll_hat: FloatArray,
    spec: ModelSpec,
    box: SearchBox,
    coordinate: int,
    level: float = 0.95,
    max_refine: int = 30,
) -> tuple[FloatArray, FloatArray, BoolArray, BoolArray]:
    """Likelihood-ratio interval of one coordinate (0: PSE, 1: log scale) for B data sets.

    ``theta_hat`` [B, 4] is the maximum in the box's parametrisation, ``ll_hat`` [B] its
    log-likelihood kernel. Each side's end is the root of the signed root deviance
    ``r(v) = sqrt(2 (l_max - l_profile(v)))`` minus ``sqrt(chi2_1(level))``, nearly linear
    in v: bracketed from v_hat + 1.96, 4, 8, ... standard errors (inverse Fisher
    information), then found by Illinois regula falsi. Returns (low, high, low_open,
    high_open): an open side is one where the profile stays below the cut up to the
    box's edge (the edge is returned).
    """
    b = k.shape[0]
    root_cut = float(np.sqrt(chi2.ppf(level, 1)))
    side = np.repeat([-1.0, 1.0], b)
    kk, nn = np.concatenate([k, k]), np.concatenate([n, n])
    ll_max = np.concatenate([ll_hat, ll_hat])
    v_hat = np.concatenate([theta_hat, theta_hat])[:, coordinate]
    edge = np.where(side < 0, box.lower[coordinate], box.upper[coordinate])
    se = _standard_errors(x, k, n, theta_hat, spec, box)[:, coordinate]
    h = np.concatenate([se, se])
    h = np.where(np.isfinite(h) & (h > 0), h, float(np.ptp(x)) / 10.0 if coordinate == 0 else 0.3)
    free = spec.free.copy()
    free[coordinate] = False
    # the state of each side: the last point inside the cut (v_in, theta_in, g_in < 0)
    # and, once bracketed, the first outside (v_out, g_out >= 0)
    v_in, th_in = v_hat.copy(), np.concatenate([theta_hat, theta_hat])
    g_in = np.full(2 * b, -root_cut)
    v_out, g_out = v_hat.copy(), np.full(2 * b, np.nan)
    bracketed = np.zeros(2 * b, dtype=bool)
    is_open = np.zeros(2 * b, dtype=bool)

    def evaluate(rows: NDArray[np.int64], v: FloatArray) -> FloatArray:
        start = th_in[rows].copy()
        start[:, coordinate] = v
        th, ll, _ = fit_batch(x, kk[rows], nn[rows], start, spec, box, free, ftol=1e-13)
        g: FloatArray = np.sqrt(np.maximum(2.0 * (ll_max[rows] - ll), 0.0)) - root_cut
        inside = g < 0
        v_in[rows[inside]], th_in[rows[inside]], g_in[rows[inside]] = (
            v[inside],
            th[inside],
            g[inside],
        )
        return g

    # 1. bracket
    for t in (1.96, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1e9):
        rows = np.flatnonzero(~bracketed & ~is_open)
        if rows.size == 0:
            break
        v = v_hat[rows] + side[rows] * h[rows] * t
        v = np.where(side[rows] < 0, np.maximum(v, edge[rows]), np.minimum(v, edge[rows]))
        g = evaluate(rows, v)
        crossed = g >= 0
        v_out[rows[crossed]], g_out[rows[crossed]] = v[crossed], g[crossed]
        bracketed[rows[crossed]] = True
        is_open[rows[~crossed & (v == edge[rows])]] = True
    # 2. refine: Illinois regula falsi (halve the stale end's value when one end stays)
    stale = np.zeros(2 * b)
    last = np.full(2 * b, np.inf)
    for _ in range(max_refine):
        rows = np.flatnonzero(
            bracketed
            & (np.abs(last) > 1e-6)  # |root deviance - cut| < 1e-6: v within ~1e-6 SE
            & (np.abs(v_out - v_in) > 1e-9 * (1.0 + np.abs(v_hat)))
        )
        if rows.size == 0:
            break
        gi, go = g_in[rows], g_out[rows]
        v = v_in[rows] - gi * (v_out[rows] - v_in[rows]) / (go - gi)
        low = np.minimum(v_in[rows], v_out[rows])
        high = np.maximum(v_in[rows], v_out[rows])
        v = np.where(np.isfinite(v) & (v > low) & (v < high), v, 0.5 * (v_in[rows] + v_out[rows]))
        g = evaluate(rows, v)
        last[rows] = g
        out = g >= 0
        v_out[rows[out]], g_out[rows[out]] = v[out], g[out]
        g_out[rows[~out & (stale[rows] < 0)]] *= 0.5
        g_in[rows[out & (stale[rows] > 0)]] *= 0.5
        stale[rows] = np.where(out, 1.0, -1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.clip(g_in / (g_in - g_out), 0.0, 1.0)
    end = np.where(bracketed, v_in + np.where(np.isfinite(frac), frac, 0.5) * (v_out - v_in), edge)
    return end[:b], end[b:], is_open[:b], is_open[b:]


def parametric_bootstrap(
    x: FloatArray,
    n: FloatArray,
    psi_hat: FloatArray,
    theta_hat: FloatArray,
    spec: ModelSpec,
    box: SearchBox,
    n_samples: int,
    rng: np.random.Generator,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Refit ``n_samples`` binomial draws from the fitted curve ``psi_hat`` [L].

    Each replicate starts at the fit ``theta_hat`` [4]. Returns the replicates' theta
    [R, 4], their deviances [R] and converged flags [R] (Wichmann & Hill 2001b).
    """
    draws = rng.binomial(n.astype(np.int64), np.clip(psi_hat, 0.0, 1.0), size=(n_samples, x.size))
    k_star: FloatArray = draws.astype(np.float64)
    n_rep: FloatArray = np.broadcast_to(n, k_star.shape)
    theta, _, ok = fit_batch(x, k_star, n_rep, np.tile(theta_hat, (n_samples, 1)), spec, box)
    dev = deviance(model_probabilities(theta, x, spec, box.weber), k_star, n_rep)
    return theta, dev, ok

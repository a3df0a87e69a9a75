"""Dense, obviously-correct reference implementations for the tests (celerite2 style).

Every fast path of :mod:`chronoception.perception` (Kalman recursions, forward
sensitivities, Fisher information by state-space recursion) has here a slow
twin written straight from the textbook formula with an explicit N x N
covariance matrix and a Cholesky factorisation (scipy), or from a closed form:

* :func:`dense_loglik` -- zero-mean Gaussian log-likelihood, paper eq. (2), for any
  kernel (:func:`dense_sensor_covariance`: closed forms of every term kind);
* :func:`ar1_loglik`, :func:`ar1_sufficient_statistics`,
  :func:`ar1_loglik_from_statistics` -- the noise-free (sigma = 0) OU likelihood
  as an AR(1) chain, valid where the dense matrix is numerically singular, and
  :func:`ar1_fisher_spacing`, its closed-form Fisher information;
* :func:`dense_reml` / :func:`dense_gls_mean` -- restricted likelihood with an
  unknown constant mean (Harville 1977);
* :func:`dense_fisher_spacing` -- expected Fisher information about the frame
  spacing, ``1/2 tr(K^-1 dK K^-1 dK)``;
* :func:`robot_motion_reference` -- the robot world's motion law in plain numpy, the
  twin of its compiled control loop.

These cost O(N^3) and are meant for N up to a few thousand.  Nothing here is
used by the library itself.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from .arrays import FloatArray
from .perception.kernels import StateSpaceKernel

__all__ = [
    "AR1Statistics",
    "ar1_fisher_spacing",
    "ar1_loglik",
    "ar1_loglik_from_statistics",
    "ar1_loglik_terms",
    "ar1_sufficient_statistics",
    "dense_covariance",
    "dense_fisher_spacing",
    "dense_gls_mean",
    "dense_loglik",
    "dense_loglik_magnitude",
    "dense_reml",
    "dense_sensor_covariance",
    "sensor_parameters",
]

LOG_2PI = math.log(2.0 * math.pi)


def sensor_parameters(
    kernel: StateSpaceKernel, sensor: int = 0, n_sensors: int | None = None
) -> tuple[FloatArray, FloatArray, float]:
    """The parameters of one sensor's kernel.

    Parameters
    ----------
    kernel : StateSpaceKernel
        Shared or per-sensor kernel.
    sensor : int
        Index of the sensor (ignored for a shared kernel).
    n_sensors : int, optional
        Number of sensors to broadcast to; defaults to the kernel's own (or 1).

    Returns
    -------
    rates : ndarray [J]
        lambda_j.
    scales : ndarray [J]
        a_j.
    noise : float
        sigma.
    """
    m = n_sensors if n_sensors is not None else (kernel.n_sensors or 1)
    rates, scales, noise = kernel.arrays(m)
    col = 0 if kernel.is_shared else sensor
    return rates[:, col].copy(), scales[:, col].copy(), float(noise[col])


def dense_covariance(
    times: ArrayLike, rates: ArrayLike, scales: ArrayLike, noise: float
) -> FloatArray:
    """Dense covariance sum_j a_j^2 exp(-lambda_j |t_i - t_k|) + sigma^2 [i = k].

    Written out independently of :meth:`StateSpaceKernel.to_dense` so the two
    can be checked against each other.

    Parameters
    ----------
    times : array [n]
        Observation times.
    rates, scales : array [J]
        lambda_j and a_j.
    noise : float
        sigma (white noise standard deviation).

    Returns
    -------
    ndarray [n, n]
    """
    t = np.asarray(times, dtype=np.float64)
    lam = np.atleast_1d(np.asarray(rates, dtype=np.float64))
    amp = np.atleast_1d(np.asarray(scales, dtype=np.float64))
    lag = np.abs(t[:, None] - t[None, :])
    k = np.zeros_like(lag)
    for lj, aj in zip(lam, amp, strict=True):
        k += aj * aj * np.exp(-lj * lag)
    k[np.diag_indices_from(k)] += noise * noise
    return k


#: closed forms of every term kind, written independently of :mod:`.perception.terms`:
#: kind -> (k(d), dk/dd) as functions of (rate, scale, |d|)
_TERM_FORMULAS: dict[str, tuple[Any, Any]] = {
    "ou": (
        lambda lam, a, d: a * a * np.exp(-lam * d),
        lambda lam, a, d: -a * a * lam * np.exp(-lam * d),
    ),
    "matern32": (
        lambda lam, a, d: a * a * (1.0 + lam * d) * np.exp(-lam * d),
        lambda lam, a, d: -a * a * lam * lam * d * np.exp(-lam * d),
    ),
}


def _sensor_terms(
    kernel: StateSpaceKernel, sensor: int, n_sensors: int
) -> tuple[list[tuple[str, float, float]], float]:
    """[(kind, rate, scale)] of every term of one sensor's kernel, and its sigma."""
    col = 0 if kernel.is_shared else sensor
    terms = [
        (t.kind, float(t.values(n_sensors)[0, col]), float(t.values(n_sensors)[1, col]))
        for t in kernel.terms
    ]
    noise = np.broadcast_to(np.asarray(kernel.noise_sd, dtype=np.float64), (n_sensors,))
    return terms, float(noise[col])


def dense_sensor_covariance(
    times: ArrayLike, kernel: StateSpaceKernel, sensor: int = 0, n_sensors: int | None = None
) -> FloatArray:
    """Dense covariance [n, n] of one sensor's kernel (any term kinds) at ``times``.

    Sums of OU terms go through :func:`dense_covariance`; other kernels through the
    closed forms of each term kind (OU, Matern-3/2: Rasmussen & Williams 2006,
    eq. (4.17)), independently of the kernel's own ``value``.
    """
    m = n_sensors if n_sensors is not None else (kernel.n_sensors or 1)
    if kernel.is_ou:
        return dense_covariance(times, *sensor_parameters(kernel, sensor, m))
    t = np.asarray(times, dtype=np.float64)
    lag = np.abs(t[:, None] - t[None, :])
    terms, noise = _sensor_terms(kernel, sensor, m)
    k = np.zeros_like(lag)
    for kind, lam, a in terms:
        k += _TERM_FORMULAS[kind][0](lam, a, lag)
    k[np.diag_indices_from(k)] += noise * noise
    return k


def _gaussian_terms(y: FloatArray, k: FloatArray) -> tuple[float, float]:
    """(log|K|, y' K^-1 y) by Cholesky; raises LinAlgError if K is not numerically PD."""
    chol = scipy.linalg.cholesky(k, lower=True, check_finite=True)
    logdet = 2.0 * float(np.sum(np.log(np.diag(chol))))
    z = scipy.linalg.solve_triangular(chol, y, lower=True)
    return logdet, float(z @ z)


def _per_series(
    frames: ArrayLike, kernel: StateSpaceKernel, spacing: ArrayLike, magnitude: bool
) -> FloatArray:
    y = np.asarray(frames, dtype=np.float64)
    if y.ndim == 1:
        y = y[:, None]
    n, m = y.shape
    deltas = np.atleast_1d(np.asarray(spacing, dtype=np.float64))
    out = np.empty((deltas.size, m))
    grid = np.arange(n, dtype=np.float64)
    for i in range(m):
        obs = ~np.isnan(y[:, i])
        yo = y[obs, i]
        for t, delta in enumerate(deltas):
            k = dense_sensor_covariance(grid[obs] * delta, kernel, i, m)
            logdet, quad = _gaussian_terms(yo, k)
            nobs = int(obs.sum())
            if magnitude:
                out[t, i] = abs(logdet) + quad + nobs * LOG_2PI
            else:
                out[t, i] = -0.5 * (logdet + quad + nobs * LOG_2PI)
    return out if np.ndim(spacing) > 0 else out[0]


def dense_loglik(frames: ArrayLike, kernel: StateSpaceKernel, spacing: ArrayLike) -> FloatArray:
    """Zero-mean GP log-likelihood of evenly spaced frames by dense Cholesky (paper eq. (2)).

    ``log p(y) = -1/2 [log|K| + y' K^-1 y + n log 2 pi]`` for each sensor, with
    K built at the times ``k * spacing`` of the *observed* frames only (NaN =
    missing), which is the exact marginal likelihood of the observed frames.

    Parameters
    ----------
    frames : array [N, M] (or [N])
        Zero-mean frames, NaN = missing.
    kernel : StateSpaceKernel
        Shared or per-sensor kernel.
    spacing : float or array [T]
        Frame spacing(s) Delta.

    Returns
    -------
    ndarray
        [M] for a scalar ``spacing``, [T, M] for an array: the per-sensor values
        (the layout of ``log_likelihood(..., per_sensor=True)``).

    Raises
    ------
    numpy.linalg.LinAlgError
        If K is not numerically positive definite (e.g. sigma = 0 with
        lambda * Delta tiny); use :func:`ar1_loglik` there.
    """
    return _per_series(frames, kernel, spacing, magnitude=False)


def dense_loglik_magnitude(
    frames: ArrayLike, kernel: StateSpaceKernel, spacing: ArrayLike
) -> FloatArray:
    """Scale of the terms of the log-likelihood, ``|log|K|| + y'K^-1 y + n log 2 pi``.

    The log-likelihood is a difference of these terms and can be near zero, so
    rounding errors are relative to this sum, not to the value: tolerances in
    the tests are ``rtol * magnitude / 2``.  Same shapes as :func:`dense_loglik`.
    """
    return _per_series(frames, kernel, spacing, magnitude=True)


def ar1_loglik_terms(
    y: ArrayLike, rate: float, scale: float, spacing: float
) -> tuple[float, float, int]:
    """Terms of the exact noise-free OU log-likelihood as an AR(1) chain, NaN = missing.

    With sigma = 0 the frames are Markov: ``y_0 ~ N(0, a^2)`` and, for the next
    observed frame ``g`` steps later, ``y' | y ~ N(phi^g y, a^2 (1 - phi^(2g)))``
    with ``phi = exp(-lambda Delta)``.  Finite wherever the dense Cholesky
    fails (lambda Delta -> 0).

    Parameters
    ----------
    y : array [N]
        One zero-mean series.
    rate, scale, spacing : float
        lambda, a and Delta.

    Returns
    -------
    logdet : float
        ``sum_k log var_k`` (= log|K| of the observed frames).
    quad : float
        ``sum_k resid_k^2 / var_k`` (= y' K^-1 y).
    n : int
        Number of observed frames.
    """
    arr = np.asarray(y, dtype=np.float64)
    idx = np.flatnonzero(~np.isnan(arr))
    if idx.size == 0:
        return 0.0, 0.0, 0
    vals = arr[idx]
    a2 = scale * scale
    gaps = np.diff(idx).astype(np.float64)
    lam_d = rate * spacing * gaps
    phi = np.exp(-lam_d)
    var = -a2 * np.expm1(-2.0 * lam_d)  # a^2 (1 - phi^2g) without cancellation
    resid = vals[1:] - phi * vals[:-1]
    logdet = math.log(a2) + float(np.sum(np.log(var)))
    quad = float(vals[0] ** 2 / a2 + np.sum(resid**2 / var))
    return logdet, quad, int(idx.size)


def ar1_loglik(y: ArrayLike, rate: float, scale: float, spacing: float) -> float:
    """Exact noise-free OU log-likelihood ``-1/2 [logdet + quad + n log 2 pi]``.

    See :func:`ar1_loglik_terms` for the model and parameters.
    """
    logdet, quad, n = ar1_loglik_terms(y, rate, scale, spacing)
    return -0.5 * (logdet + quad + n * LOG_2PI)


def ar1_fisher_spacing(n: int, rate: float, spacing: float) -> float:
    """Closed-form Fisher information about Delta of N complete noise-free OU frames.

    Each of the N - 1 transitions ``y' | y ~ N(phi y, a^2 (1 - phi^2))`` carries
    ``I_phi = (1 + phi^2) / (1 - phi^2)^2`` about phi (the first frame carries
    none), and ``dphi / dDelta = -lambda phi``, so

    ``I(Delta) = (N - 1) lambda^2 phi^2 (1 + phi^2) / (1 - phi^2)^2``,

    independent of the amplitude a.  For lambda Delta -> 0 this is
    ``(N - 1) / (2 Delta^2)``: the Weber-law CV ``sqrt(2 / (N - 1))`` (scalar timing).
    """
    phi = math.exp(-rate * spacing)
    one_m = -math.expm1(-2.0 * rate * spacing)
    return (n - 1) * rate * rate * phi * phi * (1.0 + phi * phi) / (one_m * one_m)


class AR1Statistics(NamedTuple):
    """Sufficient statistics of a complete noise-free OU series (see :func:`ar1_sufficient_statistics`)."""

    first_sq: float
    """y_0^2."""
    head_sq: float
    """sum_{k < N-1} y_k^2."""
    diff_sq: float
    """sum_k (y_{k+1} - y_k)^2."""
    diff_cross: float
    """sum_k (y_{k+1} - y_k) y_k."""
    n: int
    """N."""


def ar1_sufficient_statistics(y: ArrayLike) -> AR1Statistics:
    """Sufficient statistics of a complete noise-free OU series for the spacing.

    The classical choice is (sum y_k^2, sum y_k y_{k+1}, end points), but
    ``sum_k (y_{k+1} - phi y_k)^2`` computed from those cancels catastrophically as
    ``phi -> 1`` (relative error ~ eps / (lambda Delta)).  Writing
    ``y_{k+1} - phi y_k = d_k + (1 - phi) y_k`` with ``d_k = y_{k+1} - y_k`` gives
    statistics whose combination has no cancellation for any lambda Delta.

    Parameters
    ----------
    y : array [N]
        One complete zero-mean series (no NaN), N >= 2.

    Returns
    -------
    AR1Statistics
    """
    arr = np.asarray(y, dtype=np.float64)
    if arr.ndim != 1 or arr.size < 2 or np.isnan(arr).any():
        raise ValueError("'y' must be a complete (no NaN) 1-D series of >= 2 frames")
    d = np.diff(arr)
    head = arr[:-1]
    return AR1Statistics(
        first_sq=float(arr[0] ** 2),
        head_sq=float(head @ head),
        diff_sq=float(d @ d),
        diff_cross=float(d @ head),
        n=int(arr.size),
    )


def ar1_loglik_from_statistics(
    stats: AR1Statistics, rate: float, scale: float, spacing: ArrayLike
) -> FloatArray:
    """Noise-free OU log-likelihood from :func:`ar1_sufficient_statistics`, O(1) per spacing.

    With ``c = 1 - phi = -expm1(-lambda Delta)``,
    ``R = sum_k (y_{k+1} - phi y_k)^2 = D + 2 c X + c^2 H`` and

    ``log p = -1/2 [N log(2 pi a^2) + (N-1) log(1 - phi^2) + (y_0^2 + R / (1 - phi^2)) / a^2]``.

    Parameters
    ----------
    stats : AR1Statistics
        From :func:`ar1_sufficient_statistics`.
    rate, scale : float
        lambda and a.
    spacing : float or array [T]
        Candidate Delta.

    Returns
    -------
    ndarray
        Same shape as ``spacing``.
    """
    delta = np.asarray(spacing, dtype=np.float64)
    c = -np.expm1(-rate * delta)
    one_m = -np.expm1(-2.0 * rate * delta)  # 1 - phi^2 without cancellation
    a2 = scale * scale
    resid = stats.diff_sq + 2.0 * c * stats.diff_cross + c * c * stats.head_sq
    n = stats.n
    out = -0.5 * (
        n * (LOG_2PI + math.log(a2))
        + (n - 1) * np.log(one_m)
        + (stats.first_sq + resid / one_m) / a2
    )
    return np.asarray(out, dtype=np.float64)


def _reml_parts(
    y: ArrayLike, times: ArrayLike, kernel: StateSpaceKernel
) -> tuple[float, float, float, float, int]:
    """(log|K|, A, B, C, n_observed) of the observed frames of one series."""
    arr = np.asarray(y, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if arr.ndim != 1 or t.shape != arr.shape:
        raise ValueError("'y' and 't' must be one-dimensional of the same length")
    obs = ~np.isnan(arr)
    k = dense_sensor_covariance(t[obs], kernel)
    chol = scipy.linalg.cholesky(k, lower=True)
    logdet = 2.0 * float(np.sum(np.log(np.diag(chol))))
    zy = scipy.linalg.solve_triangular(chol, arr[obs], lower=True)
    z1 = scipy.linalg.solve_triangular(chol, np.ones(int(obs.sum())), lower=True)
    return logdet, float(zy @ zy), float(z1 @ zy), float(z1 @ z1), int(obs.sum())


def dense_reml(y: ArrayLike, t: ArrayLike, kernel: StateSpaceKernel) -> float:
    """Restricted log-likelihood of one series with an unknown constant mean (dense).

    With A = y'K^-1 y, B = 1'K^-1 y, C = 1'K^-1 1 over the observed frames
    (Harville 1977)::

        l_R = -1/2 [log|K| + A - B^2/C + log C + (n - 1) log 2 pi]

    Parameters
    ----------
    y : array [N]
        One series, NaN = missing.
    t : array [N]
        Its timestamps (any increasing values).
    kernel : StateSpaceKernel
        A shared kernel (scalar parameters).

    Returns
    -------
    float
    """
    logdet, aa, bb, cc, n = _reml_parts(y, t, kernel)
    return -0.5 * (logdet + aa - bb * bb / cc + math.log(cc) + (n - 1) * LOG_2PI)


def dense_gls_mean(y: ArrayLike, t: ArrayLike, kernel: StateSpaceKernel) -> tuple[float, float]:
    """GLS mean ``B / C`` of one series and its variance ``1 / C`` (see :func:`dense_reml`)."""
    _, _, bb, cc, _ = _reml_parts(y, t, kernel)
    return bb / cc, 1.0 / cc


def dense_fisher_spacing(observed: ArrayLike, kernel: StateSpaceKernel, spacing: float) -> float:
    """Expected Fisher information about the spacing, ``1/2 tr(K^-1 dK K^-1 dK)``.

    K is the covariance of the observed frames at times ``t_k = k Delta`` and
    ``dK = dK/dDelta = -sum_j a_j^2 lambda_j |i - k| exp(-lambda_j |i - k| Delta)``
    for OU terms, ``|i - k| k_j'(|i - k| Delta)`` for any term (the white noise does
    not depend on Delta).

    Parameters
    ----------
    observed : bool array [N]
        Which frames are observed.
    kernel : StateSpaceKernel
        A shared kernel.
    spacing : float
        Delta.

    Returns
    -------
    float
    """
    mask = np.asarray(observed, dtype=bool)
    steps = np.flatnonzero(mask).astype(np.float64)
    lag_steps = np.abs(steps[:, None] - steps[None, :])
    if kernel.is_ou:
        rates, scales, noise = sensor_parameters(kernel)
        k = dense_covariance(steps * spacing, rates, scales, noise)
        dk = np.zeros_like(k)
        for lj, aj in zip(rates, scales, strict=True):
            dk -= aj * aj * lj * lag_steps * np.exp(-lj * lag_steps * spacing)
    else:
        # d/dDelta k(|i - k| Delta) = |i - k| k'(|i - k| Delta)
        k = dense_sensor_covariance(steps * spacing, kernel)
        terms, _ = _sensor_terms(kernel, 0, kernel.n_sensors or 1)
        dk = np.zeros_like(k)
        for kind, lam, a in terms:
            dk += lag_steps * _TERM_FORMULAS[kind][1](lam, a, lag_steps * spacing)
    cho = scipy.linalg.cho_factor(k, lower=True)
    w = scipy.linalg.cho_solve(cho, dk)
    return 0.5 * float(np.sum(w * w.T))


# ----------------------------------------------------------------------------- robot motion
class RobotMotionState(NamedTuple):
    """Positions [A, 2], headings [A], random and last turn rates [A], contacts."""

    pos: FloatArray
    heading: FloatArray
    omega_ou: FloatArray
    omega: FloatArray
    contacts: int


def robot_motion_reference(world: Any, noise: ArrayLike) -> RobotMotionState:
    """The robot world's motion law in plain numpy, ``len(noise)`` control steps from the
    world's current state (left unchanged), for :func:`worlds.robot._motion_steps`.

    Written from the module docstring of :mod:`chronoception.worlds.robot`, vectorised
    over agents and everything they may touch (furniture, other agents, walls).
    """
    from .worlds import robot as r

    noise_a = np.asarray(noise, dtype=np.float64)
    pos = world._pos.copy()
    heading = world._heading.copy()
    omega_ou = world._omega_ou.copy()
    omega = world._omega.copy()
    radius, speed = world._radius, world._speed
    n_agents, n_static = pos.shape[0], world._static_xy.shape[0]
    half_w, half_d = world._half
    inward = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    avoid = r.AVOID_MIN_M + speed * r.AVOID_TIME_S
    dt = world._dt

    def geometry(p: FloatArray) -> tuple[FloatArray, FloatArray]:
        centres = np.concatenate([world._static_xy, p])
        diff = p[:, None, :] - centres[None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        dist[np.arange(n_agents), n_static + np.arange(n_agents)] = np.inf  # not itself
        normal = diff / dist[..., None]
        clear = dist - radius[:, None] - world._circle_r[None, :]
        walls = np.stack(
            [half_w - p[:, 0], half_w + p[:, 0], half_d - p[:, 1], half_d + p[:, 1]], 1
        )
        return (
            np.concatenate([clear, walls - radius[:, None]], axis=1),
            np.concatenate([normal, np.broadcast_to(inward, (n_agents, 4, 2))], axis=1),
        )

    def reflect(h: float, n: FloatArray) -> float:
        v = np.array([math.cos(h), math.sin(h)])
        into = float(v @ n)
        if into >= 0.0:
            return h
        v = v - 2.0 * into * n
        return math.atan2(v[1], v[0])

    contacts = 0
    clear, normal = geometry(pos)
    for step_noise in noise_a:
        h = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        closeness = np.clip(1.0 - clear / avoid[:, None], 0.0, 1.0) ** 2
        weight = closeness * 0.5 * (1.0 - np.einsum("acx,ax->ac", normal, h))
        push = np.einsum("ac,acx->ax", weight, normal)
        cross = h[:, 0] * push[:, 1] - h[:, 1] * push[:, 0]
        along = 1.0 + r.AVOID_WEIGHT * np.sum(h * push, axis=1)
        turn = np.arctan2(r.AVOID_WEIGHT * cross, along)
        turn = np.where(along < 0.0, np.where(omega >= 0.0, 1.0, -1.0) * np.abs(turn), turn)
        bias = world._turn_bias  # steady turn; an agent that does not drive only turns
        omega = np.where(speed > 0.0, omega_ou + r.AVOID_GAIN_PER_S * turn + bias, bias)
        omega = np.clip(omega, -r.MAX_TURN_RATE_RAD_S, r.MAX_TURN_RATE_RAD_S)
        slow = 1.0 - (1.0 - r.SLOWDOWN_MIN) * np.max(weight, axis=1, initial=0.0)
        mid = heading + 0.5 * dt * omega
        pos = pos + (speed * slow * dt)[:, None] * np.stack([np.cos(mid), np.sin(mid)], axis=1)
        heading = np.mod(heading + dt * omega + math.pi, 2.0 * math.pi) - math.pi
        omega_ou = world._ou_phi * omega_ou + world._ou_innov * step_noise
        clear, normal = geometry(pos)
        if np.any(clear < 0.0):
            for a, c in zip(*np.nonzero(clear < 0.0), strict=True):
                other = int(c) - n_static
                pair = 0 <= other < n_agents
                if pair and other < a:
                    continue
                share = 0.5 if pair else 1.0
                push_out = share * -float(clear[a, c]) * normal[a, c]
                pos[a] += push_out
                heading[a] = reflect(float(heading[a]), normal[a, c])
                if pair:
                    pos[other] -= push_out
                    heading[other] = reflect(float(heading[other]), -normal[a, c])
                contacts += 1
            clear, normal = geometry(pos)
    return RobotMotionState(pos, heading, omega_ou, omega, contacts)

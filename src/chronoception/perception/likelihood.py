"""Public likelihood API: validated input, dispatch to the compiled Kalman core.

Sums of OU terms (``kernel.is_ou``) take the hand-written fast paths of
:mod:`.kalman`; every other kernel takes the general state-space path of
:mod:`.statespace`, fed with the kernel's own matrices (:meth:`.kernels.
StateSpaceKernel.state_space`) at each candidate spacing.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray
from . import kalman, statespace
from .kernels import StateSpaceKernel

__all__ = ["as_frames", "as_spacings", "log_likelihood", "loglik_matrix", "spacing_information"]


def as_frames(frames: ArrayLike, name: str = "frames", *, min_frames: int = 2) -> FloatArray:
    """Validate sensor frames: a float array [N, M] (a 1-D array is one sensor), NaN = missing.

    Raises ``TypeError`` for non-numeric input and ``ValueError`` for a wrong
    shape, +-inf, too few frames, or no observed value at all.
    """
    try:
        given = np.asarray(frames)
        if given.dtype.kind == "c":  # float64 would drop the imaginary parts, with a warning
            raise TypeError
        arr = np.asarray(given, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"'{name}' must be a numeric array of shape [N, M]") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(
            f"'{name}' must be two-dimensional [N frames, M sensors], got shape {arr.shape}"
        )
    n, m = arr.shape
    if m == 0:
        raise ValueError(f"'{name}' has no sensors (shape {arr.shape})")
    if n < min_frames:
        raise ValueError(f"'{name}' needs at least {min_frames} frames, got {n}")
    if np.any(np.isinf(arr)):
        raise ValueError(f"'{name}' contains +-inf; mark missing values as NaN instead")
    if np.all(np.isnan(arr)):
        raise ValueError(f"'{name}' has no observed value (all NaN)")
    return arr


def as_spacings(spacing: ArrayLike) -> FloatArray:
    """Validate candidate spacings: positive, finite, at most one-dimensional."""
    try:
        arr = np.asarray(spacing, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError("'spacing' must be a number or a 1-D array of numbers") from None
    if arr.ndim > 1:
        raise ValueError(f"'spacing' must be a scalar or one-dimensional, got shape {arr.shape}")
    arr = np.atleast_1d(arr)
    if arr.size == 0:
        raise ValueError("'spacing' must not be empty")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError("'spacing' must be finite and > 0")
    return np.ascontiguousarray(arr)


def loglik_matrix(y: FloatArray, kernel: StateSpaceKernel, spacings: FloatArray) -> FloatArray:
    """Log-likelihood [T, M] of validated frames y [N, M] (zero mean) at each spacing."""
    n, m = y.shape
    out = np.empty((spacings.shape[0], m))
    if not kernel.is_ou:
        form = kernel.state_space(m, spacings)
        if kernel.is_shared and not np.isnan(y).any():
            statespace.loglik_regular_shared(
                np.ascontiguousarray(y),
                form.h,
                form.p_inf[0],
                form.phi[0],
                form.q[0],
                float(form.r[0]),
                out,
            )
        else:
            statespace.loglik_regular(
                np.ascontiguousarray(y.T), form.h, form.p_inf, form.phi, form.q, form.r, out
            )
        return out
    rates, scales, noise = kernel.arrays(m)
    if kernel.n_terms == 1 and n >= 2 and not np.any(noise) and not np.isnan(y).any():
        out[:] = noise_free_loglik(y, rates[0], scales[0] ** 2, spacings)
    elif kernel.n_terms == 1:
        if kernel.is_shared and not np.isnan(y).any():
            kalman._ou_loglik_shared(
                np.ascontiguousarray(y),
                float(rates[0, 0]),
                float(scales[0, 0] ** 2),
                float(noise[0] ** 2),
                spacings,
                out,
            )
        else:
            # complete frames: the recursion frame-major; with gaps: sensor-major
            complete = not np.isnan(y).any()
            per_sensor = (
                kalman._ou_loglik_per_sensor_complete if complete else kalman._ou_loglik_per_sensor
            )
            per_sensor(
                np.ascontiguousarray(y if complete else y.T),
                np.ascontiguousarray(rates[0]),
                np.ascontiguousarray(scales[0] ** 2),
                noise**2,
                spacings,
                out,
            )
    else:
        kalman._sum_ou_loglik(
            np.ascontiguousarray(y.T),
            rates,
            scales**2,
            noise**2,
            spacings,
            np.ones(max(n - 1, 0)),
            out,
        )
    return out


def spacing_information(
    observedT: NDArray[np.bool_], kernel: StateSpaceKernel, spacing: float
) -> FloatArray:
    """Expected Fisher information I(Delta) about the frame spacing of each sensor [M].

    ``observedT`` [M, N] marks observed frames of M sensors and ``kernel`` is for
    these M sensors.  Exact for the state-space model (Cavanaugh & Shumway 1996):
    sums of OU terms take :func:`.kalman.fisher_spacing`, other kernels
    :func:`.statespace.fisher_spacing`.  A shared kernel with no missing frame
    needs one filter for all sensors.
    """
    m = observedT.shape[0]
    obs = np.ascontiguousarray(observedT)
    if kernel.is_shared and obs.all():
        one = _spacing_information(obs[:1], kernel, spacing)[0]
        return np.full(m, one)
    return _spacing_information(obs, kernel, spacing)


def _spacing_information(
    obs: NDArray[np.bool_], kernel: StateSpaceKernel, spacing: float
) -> FloatArray:
    m = obs.shape[0]
    out = np.empty(m)
    if kernel.is_ou:
        rates, scales, noise = kernel.arrays(m)
        kalman.fisher_spacing_batch(obs, rates, scales, noise, spacing, out)
        return out
    form = kernel.state_space(m, [spacing], gap_derivatives=True)
    assert form.dphi_dgap is not None and form.dq_dgap is not None
    statespace.fisher_spacing_batch(
        obs,
        form.h,
        form.p_inf,
        np.ascontiguousarray(form.phi[:, 0]),
        np.ascontiguousarray(form.q[:, 0]),
        np.ascontiguousarray(form.dphi_dgap[:, 0]),
        np.ascontiguousarray(form.dq_dgap[:, 0]),
        form.r,
        out,
    )
    return out


def noise_free_loglik(
    y: FloatArray, rate: FloatArray, scale2: FloatArray, spacings: FloatArray
) -> FloatArray:
    """sigma = 0: the OU likelihood from sufficient statistics, O(M) per candidate after one pass.

    With no noise the frames are an AR(1) chain: y_0 ~ N(0, a^2) and
    y_{k+1} | y_k ~ N(phi y_k, a^2 (1 - phi^2)), so the data enter only through
    sum (y_{k+1} - y_k)^2, sum (y_{k+1} - y_k) y_k, sum y_k^2 and y_0 (the AR(1) likelihood, Box & Jenkins
    1976, sec. 7.1; :func:`chronoception.testing.ar1_loglik_from_statistics` is its reference).
    """
    n = y.shape[0]
    head = y[:-1]
    diff = y[1:] - head
    first2 = y[0] ** 2
    # y_{k+1} - phi y_k = d_k + c y_k with d_k = y_{k+1} - y_k and c = 1 - phi: summed in
    # this form the residual keeps full precision as phi -> 1 (lambda Delta -> 0)
    sum_dd = np.einsum("ki,ki->i", diff, diff)
    sum_dy = np.einsum("ki,ki->i", diff, head)
    sum_yy = np.einsum("ki,ki->i", head, head)
    lam_d = spacings[:, None] * rate[None, :]
    c = -np.expm1(-lam_d)
    one_m_phi2 = -np.expm1(-2.0 * lam_d)
    resid = sum_dd + 2.0 * c * sum_dy + c * c * sum_yy  # sum (y_{k+1} - phi y_k)^2
    ll: FloatArray = -0.5 * (
        n * kalman.LOG_2PI
        + n * np.log(scale2)
        + (n - 1) * np.log(one_m_phi2)
        + (first2 + resid / one_m_phi2) / scale2
    )
    return ll


def log_likelihood(
    frames: ArrayLike, kernel: StateSpaceKernel, spacing: ArrayLike, *, per_sensor: bool = False
) -> float | FloatArray:
    """Exact zero-mean GP log-likelihood of evenly spaced frames (paper eq. (2)).

    Kernel a^2 exp(-lambda |d|) + sigma^2 [d = 0] (or any state-space kernel:
    sums of OU terms, Matern-3/2, ...) for N evenly spaced frames of M independent
    sensors, computed by the Kalman recursion in O(N) per series, vectorised over
    candidate spacings and sensors; no N x N matrix is formed.  NaN frames are skipped exactly (the marginal
    likelihood of the observed ones).

    Parameters
    ----------
    frames : array [N, M] (or [N] for one sensor)
        Centred sensor frames (subtract the calibrated mean first).  NaN = missing.
    kernel : StateSpaceKernel
        OUKernel, OUSumKernel, Matern32Kernel, ...; shared (scalar parameters) or
        per-sensor (arrays of length M).
    spacing : float or array [T]
        Candidate time between consecutive frames, Delta = tau / (N - 1).
    per_sensor : bool
        Return the per-sensor terms instead of their sum.

    Returns
    -------
    float or ndarray
        For an array ``spacing``: shape [T] (``per_sensor``: [T, M]).  For a scalar
        ``spacing``: a float (``per_sensor``: [M]).
    """
    if not isinstance(kernel, StateSpaceKernel):
        raise TypeError(
            f"'kernel' must be a StateSpaceKernel (OUKernel, OUSumKernel, Matern32Kernel, ...), "
            f"got {type(kernel).__name__}"
        )
    y = as_frames(frames, min_frames=1)
    scalar = np.ndim(spacing) == 0
    spacings = as_spacings(spacing)
    out = loglik_matrix(y, kernel, spacings)
    if per_sensor:
        return out[0] if scalar else out
    total = out.sum(axis=1)
    return float(total[0]) if scalar else total

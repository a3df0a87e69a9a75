"""State-space covariance kernels: the Ornstein-Uhlenbeck kernel and sums of OU terms.

A kernel here is a stationary covariance of the form (paper eq. (4), label eq:OU,
generalised to J terms and a free amplitude)

    K(d) = sum_j a_j^2 exp(-lambda_j |d|) + sigma^2 [d = 0]

Each exponential term is an AR(1) / OU state, so the whole kernel is a linear
Gaussian state-space model with a diagonal transition matrix
``Phi = diag(exp(-lambda_j * Delta))``, process noise
``Q = diag(a_j^2 (1 - exp(-2 lambda_j Delta)))``, observation ``y = sum_j x_j + v``
with ``var(v) = sigma^2`` and stationary initial covariance ``diag(a_j^2)``.
That is what makes the likelihood exact in O(N) (see :mod:`.kalman`).

Every parameter may be a scalar (shared by all sensors) or an array of length M
(one value per sensor).  :meth:`StateSpaceKernel.arrays` broadcasts them to the
``[J, M]`` / ``[M]`` arrays the numerical core works on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

__all__ = ["OUKernel", "OUSumKernel", "StateSpaceKernel", "kernel_from_dict", "kernel_from_spec"]


def _as_param(value: ArrayLike, name: str, *, allow_zero: bool) -> float | FloatArray:
    """Validate one kernel parameter: a finite scalar or a 1-D array, > 0 (or >= 0)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(
            f"kernel parameter '{name}' must be a number or an array of numbers"
        ) from None
    if arr.ndim > 1:
        raise ValueError(
            f"kernel parameter '{name}' must be a scalar or one-dimensional, got shape {arr.shape}"
        )
    if arr.size == 0:
        raise ValueError(f"kernel parameter '{name}' must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"kernel parameter '{name}' must be finite")
    if allow_zero and np.any(arr < 0):
        raise ValueError(f"kernel parameter '{name}' must be >= 0, got {arr.min():g}")
    if not allow_zero and np.any(arr <= 0):
        raise ValueError(f"kernel parameter '{name}' must be > 0, got {arr.min():g}")
    if arr.ndim == 0:
        return float(arr)
    return arr


def _length(x: float | FloatArray) -> int | None:
    return None if np.ndim(x) == 0 else int(np.shape(x)[0])


class StateSpaceKernel:
    """Base class of kernels with a diagonal state-space form (sums of OU terms).

    Subclasses provide ``rates`` and ``scales`` (sequences of J per-term
    parameters, each a scalar or an ``[M]`` array) and ``noise``.
    """

    @property
    def term_rates(self) -> tuple[float | FloatArray, ...]:
        raise NotImplementedError  # pragma: no cover - abstract

    @property
    def term_scales(self) -> tuple[float | FloatArray, ...]:
        raise NotImplementedError  # pragma: no cover - abstract

    @property
    def noise_sd(self) -> float | FloatArray:
        raise NotImplementedError  # pragma: no cover - abstract

    @property
    def n_terms(self) -> int:
        """Number J of OU terms (state dimension)."""
        return len(self.term_rates)

    @property
    def n_sensors(self) -> int | None:
        """Number of sensors the per-sensor parameters are for, or None if all scalar."""
        lengths = {
            n
            for n in (_length(p) for p in (*self.term_rates, *self.term_scales, self.noise_sd))
            if n is not None
        }
        if len(lengths) > 1:
            raise ValueError(f"kernel parameters have inconsistent lengths {sorted(lengths)}")
        return lengths.pop() if lengths else None

    @property
    def is_shared(self) -> bool:
        """True if every parameter is a scalar (one kernel for all sensors)."""
        return self.n_sensors is None

    def arrays(self, n_sensors: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Broadcast to ``rates [J, M]``, ``scales [J, M]``, ``noise [M]`` (standard deviations)."""
        m = self.n_sensors
        if m is not None and m != n_sensors:
            raise ValueError(
                f"kernel has per-sensor parameters for {m} sensors but the frames have {n_sensors}"
            )
        rates = np.empty((self.n_terms, n_sensors))
        scales = np.empty((self.n_terms, n_sensors))
        for j, (r, s) in enumerate(zip(self.term_rates, self.term_scales, strict=True)):
            rates[j] = r
            scales[j] = s
        noise = np.broadcast_to(np.asarray(self.noise_sd, dtype=np.float64), (n_sensors,)).copy()
        return rates, scales, noise

    def value(self, lag: ArrayLike) -> FloatArray:
        """Covariance at ``lag`` (same units as 1/rate): sum_j a_j^2 exp(-lambda_j |d|) + sigma^2 [d=0].

        With per-sensor parameters the result has a trailing sensor axis.
        """
        d = np.abs(np.asarray(lag, dtype=np.float64))[..., None]
        m = self.n_sensors or 1
        rates, scales, noise = self.arrays(m)
        out = np.zeros((*d.shape[:-1], m))
        for j in range(self.n_terms):
            out += scales[j] ** 2 * np.exp(-rates[j] * d)
        out += np.where(d == 0.0, noise**2, 0.0)
        return out[..., 0] if self.is_shared else out

    def to_dense(self, times: ArrayLike) -> FloatArray:
        """Dense covariance matrix at ``times`` ([N, N], or [M, N, N] if per-sensor).

        The slow, obviously-correct reference for tests; never used by the fast path.
        """
        t = np.asarray(times, dtype=np.float64)
        lags = t[:, None] - t[None, :]
        k = self.value(lags)
        return k if self.is_shared else np.moveaxis(k, -1, 0)

    def variance(self) -> float | FloatArray:
        """Marginal variance K(0) of one frame."""
        v = self.value(0.0)
        return float(v) if np.ndim(v) == 0 else v

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (lists for per-sensor arrays)."""

        def enc(x: float | FloatArray) -> float | list[float]:
            return float(x) if np.ndim(x) == 0 else [float(v) for v in np.asarray(x)]

        return {
            "family": "ou" if self.n_terms == 1 else f"ou{self.n_terms}",
            "rates": [enc(r) for r in self.term_rates],
            "scales": [enc(s) for s in self.term_scales],
            "noise": enc(self.noise_sd),
        }

    def select(self, sensors: ArrayLike) -> StateSpaceKernel:
        """The kernel restricted to a subset of sensors (no-op for shared kernels)."""
        if self.is_shared:
            return self
        idx = np.asarray(sensors, dtype=np.intp)
        rates, scales, noise = self.arrays(self.n_sensors or 0)
        return OUSumKernel(rates=rates[:, idx], scales=scales[:, idx], noise=noise[idx]).simplify()

    def simplify(self) -> StateSpaceKernel:
        """An :class:`OUKernel` when J = 1, else self."""
        if self.n_terms == 1 and not isinstance(self, OUKernel):
            return OUKernel(rate=self.term_rates[0], noise=self.noise_sd, scale=self.term_scales[0])
        return self

    def __add__(self, other: object) -> OUSumKernel:
        """Sum of two state-space kernels: terms are concatenated, noise variances add."""
        if not isinstance(other, StateSpaceKernel):
            return NotImplemented
        noise = np.sqrt(np.asarray(self.noise_sd) ** 2 + np.asarray(other.noise_sd) ** 2)
        return OUSumKernel(
            rates=[*self.term_rates, *other.term_rates],
            scales=[*self.term_scales, *other.term_scales],
            noise=noise,
        )


@dataclass(frozen=True, eq=False)
class OUKernel(StateSpaceKernel):
    """Ornstein-Uhlenbeck kernel a^2 exp(-lambda |d|) + sigma^2 [d = 0] (paper eq. (4)).

    Parameters
    ----------
    rate : float or array [M]
        lambda, in 1/s (or 1/unit of the spacing): how fast the world changes.
    noise : float or array [M]
        sigma, the standard deviation of the white measurement noise (>= 0).
    scale : float or array [M]
        a, the amplitude of the OU component (the paper fixes a = 1 on
        standardised data).
    """

    rate: float | FloatArray
    noise: float | FloatArray = 0.0
    scale: float | FloatArray = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate", _as_param(self.rate, "rate", allow_zero=False))
        object.__setattr__(self, "noise", _as_param(self.noise, "noise", allow_zero=True))
        object.__setattr__(self, "scale", _as_param(self.scale, "scale", allow_zero=False))
        _ = self.n_sensors  # raises on inconsistent lengths

    @property
    def term_rates(self) -> tuple[float | FloatArray, ...]:
        return (self.rate,)

    @property
    def term_scales(self) -> tuple[float | FloatArray, ...]:
        return (self.scale,)

    @property
    def noise_sd(self) -> float | FloatArray:
        return self.noise

    def __repr__(self) -> str:
        def fmt(x: float | FloatArray) -> str:
            return f"{x:.4g}" if np.ndim(x) == 0 else f"array[{np.size(x)}]"

        return f"OUKernel(rate={fmt(self.rate)}, noise={fmt(self.noise)}, scale={fmt(self.scale)})"


@dataclass(frozen=True, eq=False)
class OUSumKernel(StateSpaceKernel):
    """Sum of J OU terms plus white noise: sum_j a_j^2 exp(-lambda_j |d|) + sigma^2 [d = 0].

    Robot ranges are rough at short lags with a slow tail; one exponential cannot
    follow both, two usually can.  Still a state-space model (J states), so the
    same Kalman core gives the exact likelihood in O(N J^2).

    Parameters
    ----------
    rates : sequence of J floats or arrays [M], or an array [J] / [J, M]
        lambda_j in 1/s.
    scales : same shape as ``rates``
        a_j.
    noise : float or array [M]
        sigma.
    """

    rates: Sequence[float | FloatArray] | FloatArray
    scales: Sequence[float | FloatArray] | FloatArray
    noise: float | FloatArray = 0.0

    def __post_init__(self) -> None:
        rates = tuple(
            _as_param(r, f"rates[{j}]", allow_zero=False) for j, r in enumerate(self.rates)
        )
        scales = tuple(
            _as_param(s, f"scales[{j}]", allow_zero=False) for j, s in enumerate(self.scales)
        )
        if len(rates) == 0:
            raise ValueError("OUSumKernel needs at least one term")
        if len(rates) != len(scales):
            raise ValueError(f"OUSumKernel got {len(rates)} rates but {len(scales)} scales")
        object.__setattr__(self, "rates", rates)
        object.__setattr__(self, "scales", scales)
        object.__setattr__(self, "noise", _as_param(self.noise, "noise", allow_zero=True))
        _ = self.n_sensors

    @property
    def term_rates(self) -> tuple[float | FloatArray, ...]:
        return tuple(self.rates)

    @property
    def term_scales(self) -> tuple[float | FloatArray, ...]:
        return tuple(self.scales)

    @property
    def noise_sd(self) -> float | FloatArray:
        return self.noise


def kernel_from_dict(data: dict[str, Any]) -> StateSpaceKernel:
    """Inverse of :meth:`StateSpaceKernel.to_dict`."""
    try:
        rates = [np.asarray(r, dtype=np.float64) for r in data["rates"]]
        scales = [np.asarray(s, dtype=np.float64) for s in data["scales"]]
        noise = np.asarray(data["noise"], dtype=np.float64)
    except (KeyError, TypeError) as exc:
        raise ValueError(f"kernel description is missing or has a malformed field: {exc}") from None

    def dec(x: FloatArray) -> float | FloatArray:
        return float(x) if x.ndim == 0 else x

    return OUSumKernel(
        rates=[dec(r) for r in rates], scales=[dec(s) for s in scales], noise=dec(noise)
    ).simplify()


def kernel_from_spec(spec: str) -> StateSpaceKernel:
    """Parse a kernel written on a command line.

    ``"rate=0.65,noise=0.2,scale=1"`` (an OU kernel; ``ou:`` prefix optional) or
    ``"ou2:rates=0.5/3,scales=1/0.5,noise=0.3"`` (a sum of OU terms, values of the
    terms separated by ``/``).  Missing ``noise`` is 0, missing ``scale`` 1.
    """
    text = spec.strip()
    family, _, body = text.partition(":") if ":" in text else ("ou", "", text)
    family = family.strip().lower()
    fields: dict[str, str] = {}
    for part in filter(None, (p.strip() for p in body.split(","))):
        key, eq, value = part.partition("=")
        if not eq:
            raise ValueError(f"kernel spec {spec!r}: expected key=value pairs, got {part!r}")
        fields[key.strip().lower()] = value.strip()

    def num(text: str, key: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise ValueError(
                f"kernel spec {spec!r}: {key} must be a number, got {text!r}"
            ) from None

    if family == "ou":
        unknown = set(fields) - {"rate", "noise", "scale"}
        if unknown or "rate" not in fields:
            raise ValueError(
                f"kernel spec {spec!r}: an OU kernel takes rate=..., noise=..., scale=... (rate required)"
            )
        return OUKernel(
            rate=num(fields["rate"], "rate"),
            noise=num(fields.get("noise", "0"), "noise"),
            scale=num(fields.get("scale", "1"), "scale"),
        )
    if family.startswith("ou") and family[2:].isdigit():
        unknown = set(fields) - {"rates", "noise", "scales"}
        if unknown or "rates" not in fields or "scales" not in fields:
            raise ValueError(
                f"kernel spec {spec!r}: a sum of OU terms takes rates=a/b, scales=c/d, noise=..."
            )
        rates = [num(v, "rates") for v in fields["rates"].split("/")]
        scales = [num(v, "scales") for v in fields["scales"].split("/")]
        if len(rates) != int(family[2:]) or len(scales) != len(rates):
            raise ValueError(f"kernel spec {spec!r}: {family} needs {family[2:]} rates and scales")
        return OUSumKernel(rates=rates, scales=scales, noise=num(fields.get("noise", "0"), "noise"))
    raise ValueError(
        f"kernel spec {spec!r}: unknown family {family!r} (expected ou or ouJ, e.g. ou2)"
    )

"""State-space covariance kernels: sums of terms plus white noise, and their registry.

A kernel here is a stationary covariance (paper eq. (4), label eq:OU, generalised
to J terms and free amplitudes)

    K(d) = sum_j k_j(d) + sigma^2 [d = 0],

each term ``k_j`` a linear-Gaussian state-space model (:mod:`.terms`: the
Ornstein-Uhlenbeck term a^2 exp(-lambda |d|) of the paper, or a Matern-3/2
term).  The terms' states are independent, so the kernel is one state-space
model with their blocks on the diagonal, which is what makes the likelihood
exact in O(N) (:mod:`.kalman`, :mod:`.statespace`).

Every parameter may be a scalar (shared by all sensors) or an array of length M
(one value per sensor).  As in scikit-learn's kernels, a kernel exposes its
log-parameters as ``theta`` (``[P]`` shared, ``[M, P]`` per sensor; each term's
in order, log sigma last) with ``theta_names``, builds a copy from new ones with
:meth:`StateSpaceKernel.with_theta`, and says where a calibration searches
(:meth:`StateSpaceKernel.log_bounds`).

Kernel families (a name for a list of term kinds: ``ou``, ``ou2``, ``matern32``)
are registered in :data:`.kernel_families.KERNEL_FAMILIES`; ``calibrate(kernel=...)``
and the CLI's ``calibrate --kernel`` take their choices from there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray
from .terms import (
    Matern32Term,
    OUTerm,
    Param,
    StateSpaceForm,
    Term,
    as_param,
    noise_bounds,
    param_length,
    state_space_form,
    term_from_dict,
)

__all__ = [
    "Matern32Kernel",
    "OUKernel",
    "OUSumKernel",
    "StateSpaceKernel",
    "SumKernel",
    "kernel_from_dict",
]


class StateSpaceKernel:
    """Base class of kernels that are a sum of state-space terms plus white noise.

    Subclasses provide ``terms`` (a tuple of :class:`.terms.Term`) and ``noise_sd``.
    """

    #: the components, in order (a field or a property of each subclass).  Kernels are
    #: immutable, so their structure (kinds, number of sensors) is computed once.
    terms: tuple[Term, ...]

    @property
    def noise_sd(self) -> Param:
        raise NotImplementedError  # pragma: no cover - abstract

    # -- structure ----------------------------------------------------------------
    @property
    def n_terms(self) -> int:
        """Number J of terms."""
        return len(self.terms)

    @cached_property
    def kinds(self) -> tuple[str, ...]:
        """The terms' kinds, in order (``"ou"``, ``"matern32"``)."""
        return tuple(t.kind for t in self.terms)

    @cached_property
    def is_ou(self) -> bool:
        """True for a sum of OU terms (the compiled fast paths of :mod:`.kalman` apply)."""
        return all(k == "ou" for k in self.kinds)

    @property
    def family(self) -> str:
        """``ou`` / ``ouJ`` for J OU terms, else the kinds joined by ``+`` (``matern32``)."""
        if self.is_ou:
            return "ou" if self.n_terms == 1 else f"ou{self.n_terms}"
        return "+".join(self.kinds)

    @property
    def state_dim(self) -> int:
        """Dimension S of the state (sum of the terms')."""
        return sum(t.state_dim for t in self.terms)

    @property
    def term_rates(self) -> tuple[Param, ...]:
        """The ``rate`` (lambda_j, 1/s) of every term."""
        return tuple(t.parameters[0] for t in self.terms)

    @property
    def term_scales(self) -> tuple[Param, ...]:
        """The ``scale`` (a_j) of every term."""
        return tuple(t.parameters[1] for t in self.terms)

    @cached_property
    def n_sensors(self) -> int | None:
        """Number of sensors the per-sensor parameters are for, or None if all scalar."""
        lengths = {n for n in (t.n_sensors for t in self.terms) if n is not None}
        noise_len = param_length(self.noise_sd)
        if noise_len is not None:
            lengths.add(noise_len)
        if len(lengths) > 1:
            raise ValueError(f"kernel parameters have inconsistent lengths {sorted(lengths)}")
        return lengths.pop() if lengths else None

    @property
    def is_shared(self) -> bool:
        """True if every parameter is a scalar (one kernel for all sensors)."""
        return self.n_sensors is None

    def _check_sensors(self, n_sensors: int) -> None:
        m = self.n_sensors
        if m is not None and m != n_sensors:
            raise ValueError(
                f"kernel has per-sensor parameters for {m} sensors but the frames have {n_sensors}"
            )

    def arrays(self, n_sensors: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Broadcast a sum of OU terms to ``rates [J, M]``, ``scales [J, M]``, ``noise [M]``.

        The layout of the OU fast paths; other kernels use :meth:`parameter_values`.
        """
        if not self.is_ou:
            raise ValueError(
                f"a {self.family} kernel is not a sum of OU terms; use parameter_values()"
            )
        self._check_sensors(n_sensors)
        rates = np.empty((self.n_terms, n_sensors))
        scales = np.empty((self.n_terms, n_sensors))
        for j, (r, s) in enumerate(zip(self.term_rates, self.term_scales, strict=True)):
            rates[j] = r
            scales[j] = s
        noise = np.broadcast_to(np.asarray(self.noise_sd, dtype=np.float64), (n_sensors,)).copy()
        return rates, scales, noise

    # -- parameters (scikit-learn style) -----------------------------------------
    @property
    def theta_names(self) -> tuple[str, ...]:
        """Names of the entries of ``theta``: ``rate_1, scale_1, ..., noise``."""
        names = [f"{n}_{j + 1}" for j, t in enumerate(self.terms) for n in t.parameter_names]
        return (*names, "noise")

    @property
    def n_parameters(self) -> int:
        """P, the length of ``theta`` per sensor."""
        return sum(len(t.parameter_names) for t in self.terms) + 1

    @property
    def rate_indices(self) -> tuple[int, ...]:
        """Position in ``theta`` of every term's log rate."""
        out, p = [], 0
        for t in self.terms:
            out.append(p)
            p += len(t.parameter_names)
        return tuple(out)

    @property
    def parameter_groups(self) -> dict[str, list[int]]:
        """Positions in ``theta`` of each parameter name across terms (``rate``, ``scale``,
        ..., ``noise``), in order of first appearance."""
        groups: dict[str, list[int]] = {}
        p = 0
        for t in self.terms:
            for name in t.parameter_names:
                groups.setdefault(name, []).append(p)
                p += 1
        groups["noise"] = [p]
        return groups

    @property
    def amplitude_mask(self) -> NDArray[np.bool_]:
        """[P] True for parameters in data units (amplitudes and sigma)."""
        mask = [n in t.amplitude_parameters for t in self.terms for n in t.parameter_names]
        return np.array([*mask, True], dtype=bool)

    def parameter_values(self, n_sensors: int) -> FloatArray:
        """Natural parameter values ``[P, n_sensors]`` in ``theta`` order."""
        self._check_sensors(n_sensors)
        rows = [t.values(n_sensors) for t in self.terms]
        noise = np.broadcast_to(np.asarray(self.noise_sd, dtype=np.float64), (n_sensors,))
        return np.concatenate([*rows, noise[None, :]])

    @property
    def theta(self) -> FloatArray:
        """Log-parameters, ``[P]`` (shared) or ``[M, P]`` (per sensor); -inf for sigma = 0."""
        m = self.n_sensors
        with np.errstate(divide="ignore"):
            vals = np.log(self.parameter_values(m or 1))
        return vals[:, 0] if m is None else vals.T.copy()

    def with_theta(self, theta: ArrayLike) -> StateSpaceKernel:
        """A kernel of the same terms with log-parameters ``theta`` ([P] or [M, P])."""
        th = np.asarray(theta, dtype=np.float64)
        if th.ndim not in (1, 2) or th.shape[-1] != self.n_parameters:
            raise ValueError(
                f"'theta' must have shape [{self.n_parameters}] or [M, {self.n_parameters}], "
                f"got {th.shape}"
            )
        return self.with_parameter_values(np.exp(th.T))

    def with_parameter_values(self, values: ArrayLike) -> StateSpaceKernel:
        """A kernel of the same terms from natural values ``[P]`` (shared) or ``[P, M]``."""
        vals = np.asarray(values, dtype=np.float64)
        if vals.shape[0] != self.n_parameters:
            raise ValueError(f"expected {self.n_parameters} parameter values, got {vals.shape[0]}")

        def dec(x: FloatArray) -> Param:
            return float(x) if x.ndim == 0 else x

        terms, p = [], 0
        for t in self.terms:
            npt = len(t.parameter_names)
            terms.append(type(t).from_values([dec(vals[p + k]) for k in range(npt)]))
            p += npt
        return SumKernel(terms=terms, noise=dec(vals[-1])).simplify()

    def log_bounds(self, duration_s: float, min_gap_s: float) -> list[tuple[float, float]]:
        """Calibration search box of ``theta`` on standardised data (log scale)."""
        out: list[tuple[float, float]] = []
        for t in self.terms:
            out.extend(
                (math.log(lo), math.log(hi)) for lo, hi in t.parameter_bounds(duration_s, min_gap_s)
            )
        lo, hi = noise_bounds()
        out.append((math.log(lo), math.log(hi)))
        return out

    def start_theta(self, rate: float, noise_fraction: float) -> FloatArray:
        """Log-parameters of a starting point for the calibration (standardised data).

        Terms a decade apart around ``rate``, equal shares of the variance
        ``1 - noise_fraction^2``, and sigma = ``noise_fraction``.
        """
        nj = self.n_terms
        out: list[float] = []
        for j, t in enumerate(self.terms):
            share = (1.0 - noise_fraction**2) / nj
            out.extend(type(t).start_theta(rate * 10.0 ** (j - (nj - 1) / 2.0), share))
        out.append(math.log(noise_fraction))
        return np.array(out, dtype=np.float64)

    def state_space(
        self,
        n_sensors: int,
        gaps: ArrayLike,
        *,
        derivatives: bool = False,
        gap_derivatives: bool = False,
    ) -> StateSpaceForm:
        """The state-space model at ``gaps``: batch B = 1 if shared, else ``n_sensors``."""
        self._check_sensors(n_sensors)
        values = self.parameter_values(1 if self.is_shared else n_sensors)
        return state_space_form(
            [type(t) for t in self.terms],
            values,
            gaps,
            derivatives=derivatives,
            gap_derivatives=gap_derivatives,
        )

    # -- the covariance (dense reference) ----------------------------------------
    def value(self, lag: ArrayLike) -> FloatArray:
        """Covariance at ``lag`` (same units as 1/rate): sum_j k_j(|d|) + sigma^2 [d=0].

        With per-sensor parameters the result has a trailing sensor axis.
        """
        d = np.abs(np.asarray(lag, dtype=np.float64))[..., None]
        m = self.n_sensors or 1
        out = np.zeros((*d.shape[:-1], m))
        for t in self.terms:
            out += type(t).covariance(t.values(m), d)
        noise = np.broadcast_to(np.asarray(self.noise_sd, dtype=np.float64), (m,))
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

    def reference_rate(self, n_sensors: int) -> float:
        """A typical rate (1/s): the median over sensors of the variance-weighted term rates."""
        m = n_sensors
        rates = np.stack([t.values(m)[0] for t in self.terms])
        w = np.stack([np.broadcast_to(np.asarray(t.variance()), (m,)) for t in self.terms])
        return float(np.median((rates * w).sum(axis=0) / w.sum(axis=0)))

    # -- composition, subsets, serialisation --------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (lists for per-sensor arrays).

        Sums of OU terms keep the original layout (``rates``, ``scales``, ``noise``)
        so calibration files stay readable by older versions; other kernels list
        their terms.
        """

        def enc(x: Param) -> float | list[float]:
            return float(x) if np.ndim(x) == 0 else [float(v) for v in np.asarray(x)]

        if self.is_ou:
            return {
                "family": self.family,
                "rates": [enc(r) for r in self.term_rates],
                "scales": [enc(s) for s in self.term_scales],
                "noise": enc(self.noise_sd),
            }
        return {
            "family": self.family,
            "terms": [t.to_dict() for t in self.terms],
            "noise": enc(self.noise_sd),
        }

    def select(self, sensors: ArrayLike) -> StateSpaceKernel:
        """The kernel restricted to a subset of sensors (no-op for shared kernels)."""
        if self.is_shared:
            return self
        idx = np.asarray(sensors, dtype=np.intp)
        m = self.n_sensors or 0
        if idx.shape == (m,) and np.array_equal(idx, np.arange(m)):
            return self
        noise = np.broadcast_to(np.asarray(self.noise_sd, dtype=np.float64), (m,))[idx]
        return SumKernel(terms=[t.select(idx, m) for t in self.terms], noise=noise).simplify()

    def simplify(self) -> StateSpaceKernel:
        """The most specific class for these terms (OUKernel, OUSumKernel, Matern32Kernel)."""
        terms, noise = self.terms, self.noise_sd
        if self.is_ou:
            if self.n_terms == 1:
                if isinstance(self, OUKernel):
                    return self
                return OUKernel(rate=self.term_rates[0], noise=noise, scale=self.term_scales[0])
            if isinstance(self, OUSumKernel):
                return self
            return OUSumKernel(
                rates=list(self.term_rates), scales=list(self.term_scales), noise=noise
            )
        if self.kinds == ("matern32",) and not isinstance(self, Matern32Kernel):
            return Matern32Kernel(rate=self.term_rates[0], noise=noise, scale=self.term_scales[0])
        if isinstance(self, SumKernel | Matern32Kernel):
            return self
        return SumKernel(terms=list(terms), noise=noise)

    def __add__(self, other: object) -> StateSpaceKernel:
        """Sum of two state-space kernels: terms are concatenated, noise variances add."""
        if not isinstance(other, StateSpaceKernel):
            return NotImplemented
        noise = np.sqrt(np.asarray(self.noise_sd) ** 2 + np.asarray(other.noise_sd) ** 2)
        if self.is_ou and other.is_ou:
            return OUSumKernel(
                rates=[*self.term_rates, *other.term_rates],
                scales=[*self.term_scales, *other.term_scales],
                noise=noise,
            )
        return SumKernel(terms=[*self.terms, *other.terms], noise=noise)

    def __repr__(self) -> str:
        def fmt(x: Param) -> str:
            return f"{x:.4g}" if np.ndim(x) == 0 else f"array[{np.size(x)}]"

        inner = ", ".join(
            f"{t.kind}({', '.join(f'{n}={fmt(v)}' for n, v in zip(t.parameter_names, t.parameters, strict=True))})"
            for t in self.terms
        )
        return f"{type(self).__name__}({inner}, noise={fmt(self.noise_sd)})"


@dataclass(frozen=True, eq=False, repr=False)
class _OneTermKernel(StateSpaceKernel):
    """A kernel of one term of ``term_type`` (parameters rate, scale) plus white noise."""

    term_type: ClassVar[type[Term]]

    rate: Param
    noise: Param = 0.0
    scale: Param = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate", as_param(self.rate, "rate", allow_zero=False))
        object.__setattr__(self, "noise", as_param(self.noise, "noise", allow_zero=True))
        object.__setattr__(self, "scale", as_param(self.scale, "scale", allow_zero=False))
        _ = self.n_sensors  # raises on inconsistent lengths

    @cached_property
    def terms(self) -> tuple[Term, ...]:  # type: ignore[override]
        return (self.term_type(rate=self.rate, scale=self.scale),)  # type: ignore[call-arg]

    @property
    def noise_sd(self) -> Param:
        return self.noise


@dataclass(frozen=True, eq=False, repr=False)
class OUKernel(_OneTermKernel):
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

    term_type: ClassVar[type[Term]] = OUTerm

    @property
    def term_rates(self) -> tuple[Param, ...]:
        return (self.rate,)

    @property
    def term_scales(self) -> tuple[Param, ...]:
        return (self.scale,)

    def __repr__(self) -> str:
        def fmt(x: Param) -> str:
            return f"{x:.4g}" if np.ndim(x) == 0 else f"array[{np.size(x)}]"

        return f"OUKernel(rate={fmt(self.rate)}, noise={fmt(self.noise)}, scale={fmt(self.scale)})"


@dataclass(frozen=True, eq=False, repr=False)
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

    rates: Sequence[Param] | FloatArray
    scales: Sequence[Param] | FloatArray
    noise: Param = 0.0

    def __post_init__(self) -> None:
        rates = tuple(
            as_param(r, f"rates[{j}]", allow_zero=False) for j, r in enumerate(self.rates)
        )
        scales = tuple(
            as_param(s, f"scales[{j}]", allow_zero=False) for j, s in enumerate(self.scales)
        )
        if len(rates) == 0:
            raise ValueError("OUSumKernel needs at least one term")
        if len(rates) != len(scales):
            raise ValueError(f"OUSumKernel got {len(rates)} rates but {len(scales)} scales")
        object.__setattr__(self, "rates", rates)
        object.__setattr__(self, "scales", scales)
        object.__setattr__(self, "noise", as_param(self.noise, "noise", allow_zero=True))
        _ = self.n_sensors

    @cached_property
    def terms(self) -> tuple[Term, ...]:  # type: ignore[override]
        return tuple(OUTerm(rate=r, scale=s) for r, s in zip(self.rates, self.scales, strict=True))

    @property
    def term_rates(self) -> tuple[Param, ...]:
        return tuple(self.rates)

    @property
    def term_scales(self) -> tuple[Param, ...]:
        return tuple(self.scales)

    @property
    def noise_sd(self) -> Param:
        return self.noise


@dataclass(frozen=True, eq=False, repr=False)
class Matern32Kernel(_OneTermKernel):
    """Matern-3/2 kernel a^2 (1 + lambda |d|) exp(-lambda |d|) + sigma^2 [d = 0].

    Smoother than OU at short lags (a once-differentiable path), still exact in
    O(N) as a two-state model (:class:`.terms.Matern32Term`).

    Parameters
    ----------
    rate : float or array [M]
        lambda in 1/s (= sqrt(3) / length scale).
    noise : float or array [M]
        sigma (>= 0).
    scale : float or array [M]
        a.
    """

    term_type: ClassVar[type[Term]] = Matern32Term


@dataclass(frozen=True, eq=False, repr=False)
class SumKernel(StateSpaceKernel):
    """Any sum of state-space terms plus white noise (e.g. an OU and a Matern-3/2 term).

    Parameters
    ----------
    terms : sequence of Term
        The components (:class:`.terms.OUTerm`, :class:`.terms.Matern32Term`, ...).
    noise : float or array [M]
        sigma (>= 0).
    """

    terms: Sequence[Term]  # type: ignore[assignment]
    noise: Param = 0.0

    def __post_init__(self) -> None:
        terms = tuple(self.terms)
        if len(terms) == 0:
            raise ValueError("a kernel needs at least one term")
        if not all(isinstance(t, Term) for t in terms):
            raise TypeError("'terms' must be kernel terms (OUTerm, Matern32Term, ...)")
        object.__setattr__(self, "terms", terms)
        object.__setattr__(self, "noise", as_param(self.noise, "noise", allow_zero=True))
        _ = self.n_sensors

    @property
    def noise_sd(self) -> Param:
        return self.noise


# ----------------------------------------------------------------------------- files
def kernel_from_dict(data: dict[str, Any]) -> StateSpaceKernel:
    """Inverse of :meth:`StateSpaceKernel.to_dict` (both layouts)."""
    if isinstance(data, dict) and "terms" in data:
        try:
            terms = [term_from_dict(t) for t in data["terms"]]
            noise = np.asarray(data["noise"], dtype=np.float64)
        except (KeyError, TypeError) as exc:
            raise ValueError(
                f"kernel description is missing or has a malformed field: {exc}"
            ) from None
        return SumKernel(terms=terms, noise=float(noise) if noise.ndim == 0 else noise).simplify()
    try:
        rates = [np.asarray(r, dtype=np.float64) for r in data["rates"]]
        scales = [np.asarray(s, dtype=np.float64) for s in data["scales"]]
        noise = np.asarray(data["noise"], dtype=np.float64)
    except (KeyError, TypeError) as exc:
        raise ValueError(f"kernel description is missing or has a malformed field: {exc}") from None

    def dec(x: FloatArray) -> Param:
        return float(x) if x.ndim == 0 else x

    return OUSumKernel(
        rates=[dec(r) for r in rates], scales=[dec(s) for s in scales], noise=dec(noise)
    ).simplify()

"""Kernel terms: stationary covariances that are linear-Gaussian state-space models.

A kernel is a sum of terms plus white noise, ``K(d) = sum_j k_j(d) + sigma^2 [d = 0]``
(paper eq. (4), label eq:OU, generalised).  Each term here is the output of a
linear time-invariant stochastic differential equation (Hartikainen & Sarkka
2010; Sarkka & Solin 2019, ch. 12), so sampled at gaps ``d`` it is the
linear-Gaussian state-space model

    x_{k+1} = Phi(d_k) x_k + w_k,   w_k ~ N(0, Q(d_k)),
    f_k     = h' x_k,               x_0 ~ N(0, P_inf),

with ``Q(d) = P_inf - Phi(d) P_inf Phi(d)'`` (the state stays stationary) and
``k_j(d) = h' Phi(d) P_inf h``.  That is the whole contract a term fulfils
(celerite2's terms play the same role for its semi-separable solver,
Foreman-Mackey et al. 2017):

* ``kind``, ``parameter_names``, ``amplitude_parameters``, ``state_dim`` and
  ``observation`` (h) describe it; its parameters are fields (scalars or
  ``[M]`` arrays, one value per sensor), ``rate`` (1/s, sets its time scale)
  and ``scale`` (its amplitude, in data units) first;
* :meth:`Term.covariance` is its value at a lag (the dense reference);
* :meth:`Term.stationary_covariance`, :meth:`Term.discretise`,
  :meth:`Term.log_parameter_derivatives` and :meth:`Term.gap_derivatives` give
  ``P_inf``, ``Phi(d)``, ``Q(d)`` and their derivatives by the term's own
  log-parameters and by the gap, vectorised over a batch of parameter sets;
* :meth:`Term.parameter_bounds` and :meth:`Term.start_theta` say where the
  calibration searches and starts (scikit-learn's ``theta`` / ``bounds``: every
  parameter is searched on a log scale).

These matrices are computed here in numpy, once per unique gap (regular
sampling: a handful), and consumed by the compiled general recursions of
:mod:`.statespace`.  Sums of OU terms also have hand-written compiled fast paths
(:mod:`.kalman`), chosen by ``kind == "ou"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ..arrays import FloatArray

Param = float | FloatArray

__all__ = [
    "TERM_KINDS",
    "Matern32Term",
    "OUTerm",
    "StateSpaceForm",
    "Term",
    "as_param",
    "noise_bounds",
    "state_space_form",
    "term_from_dict",
]


def as_param(value: ArrayLike, name: str, *, allow_zero: bool) -> Param:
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


def param_length(x: Param) -> int | None:
    """Number of sensors of a parameter (None for a scalar)."""
    return None if np.ndim(x) == 0 else int(np.shape(x)[0])


def noise_bounds() -> tuple[float, float]:
    """Search range of the white-noise standard deviation sigma (standardised data)."""
    return (1e-4, 1e1)


@dataclass(frozen=True, eq=False)
class Term:
    """One state-space component of a kernel (see the module docstring for the contract).

    Subclasses are frozen dataclasses whose fields are the parameters named in
    ``parameter_names`` (``rate`` and ``scale`` first); each value is a scalar
    (shared by all sensors) or an ``[M]`` array (one per sensor).  The numerical
    methods are class methods on a ``values`` array ``[p, B]`` (natural units, in
    ``parameter_names`` order, B parameter sets) so the likelihood code can
    evaluate them straight from a log-parameter vector.
    """

    kind: ClassVar[str]
    parameter_names: ClassVar[tuple[str, ...]]
    #: parameters in data units (multiplied by a sensor's spread when the calibration
    #: goes back from standardised data); the others are rates or dimensionless
    amplitude_parameters: ClassVar[frozenset[str]] = frozenset({"scale"})
    state_dim: ClassVar[int]
    #: h, the observation vector: f = h' x
    observation: ClassVar[tuple[float, ...]]

    def __post_init__(self) -> None:
        for name in self.parameter_names:
            object.__setattr__(
                self, name, as_param(getattr(self, name), f"{self.kind}.{name}", allow_zero=False)
            )
        _ = self.n_sensors  # raises on inconsistent lengths

    # -- parameters ------------------------------------------------------------
    @property
    def parameters(self) -> tuple[Param, ...]:
        """Parameter values in ``parameter_names`` order (scalars or [M] arrays)."""
        return tuple(getattr(self, name) for name in self.parameter_names)

    @cached_property
    def n_sensors(self) -> int | None:
        """Number of sensors the per-sensor parameters are for, or None if all scalar."""
        lengths = {n for n in (param_length(p) for p in self.parameters) if n is not None}
        if len(lengths) > 1:
            raise ValueError(f"{self.kind} term parameters have inconsistent lengths")
        return lengths.pop() if lengths else None

    def values(self, n_sensors: int) -> FloatArray:
        """Parameters broadcast to ``[p, n_sensors]`` (natural units)."""
        m = self.n_sensors
        if m is not None and m != n_sensors:
            raise ValueError(
                f"kernel has per-sensor parameters for {m} sensors but the frames have {n_sensors}"
            )
        out = np.empty((len(self.parameter_names), n_sensors))
        for p, value in enumerate(self.parameters):
            out[p] = value
        return out

    @property
    def theta(self) -> FloatArray:
        """Log-parameters: ``[p]`` for a shared term, ``[M, p]`` for a per-sensor one."""
        m = self.n_sensors
        vals = np.log(self.values(m or 1))
        return vals[:, 0] if m is None else vals.T.copy()

    def with_theta(self, theta: ArrayLike) -> Term:
        """A copy with log-parameters ``theta`` (``[p]`` or ``[M, p]``)."""
        th = np.asarray(theta, dtype=np.float64)
        if th.shape[-1] != len(self.parameter_names) or th.ndim > 2:
            raise ValueError(
                f"'theta' must have shape [{len(self.parameter_names)}] or [M, "
                f"{len(self.parameter_names)}], got {th.shape}"
            )
        vals = np.exp(th)
        if th.ndim == 1:
            return type(self)(*(float(v) for v in vals))
        return type(self)(*(vals[:, p] for p in range(vals.shape[1])))

    @classmethod
    def from_values(cls, values: Sequence[Param]) -> Term:
        """A term from parameter values in ``parameter_names`` order."""
        return cls(*values)

    def select(self, sensors: ArrayLike, n_sensors: int) -> Term:
        """The term restricted to ``sensors`` (parameters broadcast to ``n_sensors`` first)."""
        idx = np.asarray(sensors, dtype=np.intp)
        vals = self.values(n_sensors)[:, idx]
        return type(self)(*(vals[p] for p in range(vals.shape[0])))

    def variance(self) -> Param:
        """k_j(0), the term's marginal variance."""
        v = self.covariance(self.values(self.n_sensors or 1), np.zeros((1, 1)))[0]
        return float(v[0]) if self.n_sensors is None else v

    def value(self, lag: ArrayLike) -> FloatArray:
        """Covariance at ``lag``; a trailing sensor axis when per-sensor."""
        d = np.abs(np.asarray(lag, dtype=np.float64))[..., None]
        out = self.covariance(self.values(self.n_sensors or 1), d)
        return out[..., 0] if self.n_sensors is None else out

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": ..., name: value or list}``."""

        def enc(x: Param) -> float | list[float]:
            return float(x) if np.ndim(x) == 0 else [float(v) for v in np.asarray(x)]

        return {"kind": self.kind, **{n: enc(getattr(self, n)) for n in self.parameter_names}}

    # -- the contract (class level, vectorised over B parameter sets) -----------
    @classmethod
    def covariance(cls, values: FloatArray, lag: FloatArray) -> FloatArray:
        """k_j(|lag|) for ``values`` [p, B]; ``lag`` broadcasts against [..., B]."""
        raise NotImplementedError  # pragma: no cover - abstract

    @classmethod
    def stationary_covariance(cls, values: FloatArray) -> FloatArray:
        """P_inf [B, s, s]."""
        raise NotImplementedError  # pragma: no cover - abstract

    @classmethod
    def discretise(cls, values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Phi(d) and Q(d), each [B, G, s, s], at gaps ``d`` [G] (>= 0)."""
        raise NotImplementedError  # pragma: no cover - abstract

    @classmethod
    def log_parameter_derivatives(
        cls, values: FloatArray, gaps: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """dPhi, dQ [B, G, p, s, s] and dP_inf [B, p, s, s] by each log-parameter."""
        raise NotImplementedError  # pragma: no cover - abstract

    @classmethod
    def gap_derivatives(cls, values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        """dPhi/dd and dQ/dd [B, G, s, s] (for the Fisher information about the spacing)."""
        raise NotImplementedError  # pragma: no cover - abstract

    @classmethod
    def parameter_bounds(cls, duration_s: float, min_gap_s: float) -> list[tuple[float, float]]:
        """Calibration search range of each parameter (natural units, standardised data).

        Rates from 0.05 / record (slower is not identified on this record) to 50 /
        smallest gap (faster is white noise at this sampling); amplitudes 1e-3..1e2
        of the sensor's spread.
        """
        rate = (0.05 / duration_s, 50.0 / min_gap_s)
        return [rate if n == "rate" else (1e-3, 1e2) for n in cls.parameter_names]

    @classmethod
    def start_theta(cls, rate: float, variance: float) -> list[float]:
        """Log-parameters of a starting point with this rate and variance k_j(0)."""
        return [math.log(rate), 0.5 * math.log(variance)]


def _gap_terms(
    values: FloatArray, gaps: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """What every (rate, scale) term's transition at gaps [G] is built from, for a batch
    of B parameter sets: (a^2 [B, 1], lambda [B, 1], u = lambda d [B, G], e^-u [B, G])."""
    lam = values[0][:, None]
    u = lam * gaps[None, :]
    return (values[1] ** 2)[:, None], lam, u, np.exp(-u)


@dataclass(frozen=True, eq=False)
class OUTerm(Term):
    """Ornstein-Uhlenbeck term ``a^2 exp(-lambda |d|)`` (paper eq. (4)): a one-state AR(1).

    ``Phi = exp(-lambda d)``, ``Q = a^2 (1 - Phi^2)``, ``P_inf = a^2``, h = 1
    (Uhlenbeck & Ornstein 1930).

    Parameters
    ----------
    rate : float or array [M]
        lambda in 1/s.
    scale : float or array [M]
        a, the amplitude.
    """

    kind: ClassVar[str] = "ou"
    parameter_names: ClassVar[tuple[str, ...]] = ("rate", "scale")
    state_dim: ClassVar[int] = 1
    observation: ClassVar[tuple[float, ...]] = (1.0,)

    rate: Param
    scale: Param = 1.0

    @classmethod
    def covariance(cls, values: FloatArray, lag: FloatArray) -> FloatArray:
        out: FloatArray = values[1] ** 2 * np.exp(-values[0] * lag)
        return out

    @classmethod
    def stationary_covariance(cls, values: FloatArray) -> FloatArray:
        out: FloatArray = (values[1] ** 2)[:, None, None].copy()
        return out

    @classmethod
    def discretise(cls, values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        a2, _, u, phi = _gap_terms(values, gaps)
        q = -a2 * np.expm1(-2.0 * u)  # a^2 (1 - phi^2), accurate for small lambda d
        return phi[..., None, None], q[..., None, None]

    @classmethod
    def log_parameter_derivatives(
        cls, values: FloatArray, gaps: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        a2, _, u, phi = _gap_terms(values, gaps)
        b, g = u.shape
        dphi = np.zeros((b, g, 2, 1, 1))
        dq = np.zeros((b, g, 2, 1, 1))
        dphi[:, :, 0, 0, 0] = -u * phi  # d phi / d log lambda
        dq[:, :, 0, 0, 0] = 2.0 * a2 * u * phi * phi
        dq[:, :, 1, 0, 0] = -2.0 * a2 * np.expm1(-2.0 * u)  # d q / d log a = 2 q
        dp = np.zeros((b, 2, 1, 1))
        dp[:, 1, 0, 0] = 2.0 * values[1] ** 2
        return dphi, dq, dp

    @classmethod
    def gap_derivatives(cls, values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        a2, lam, _, phi = _gap_terms(values, gaps)
        return (-lam * phi)[..., None, None], (2.0 * a2 * lam * phi * phi)[..., None, None]


def _gammainc3(x: FloatArray) -> FloatArray:
    """Regularised lower incomplete gamma P(3, x) = 1 - e^-x (1 + x + x^2/2), x >= 0.

    The closed form cancels catastrophically for small x (P(3, x) ~ x^3 / 6); there the
    series P(a, x) = e^-x x^a sum_k x^k / Gamma(a + k + 1) (Abramowitz & Stegun 6.5.29)
    has positive terms only.  Both are accurate to a few ulp on their side of x = 2.
    """
    small = np.minimum(x, 2.0)
    term = small**3 / 6.0
    total = term.copy()
    for k in range(1, 40):  # ratio x / (3 + k) <= 1/2: 40 terms reach 1e-17
        term = term * small / (3.0 + k)
        total = total + term
    series = total * np.exp(-small)
    closed = -np.expm1(-x) - np.exp(-x) * x * (1.0 + 0.5 * x)
    out: FloatArray = np.where(x < 2.0, series, closed)
    return out


@dataclass(frozen=True, eq=False)
class Matern32Term(Term):
    """Matern-3/2 term ``a^2 (1 + lambda |d|) exp(-lambda |d|)``: a two-state model.

    Once mean-square differentiable, so smoother than an OU term at short lags
    (Rasmussen & Williams 2006, eq. (4.17), with lambda = sqrt(3) / length
    scale).  The state is (f, f'), driven by white noise through
    ``F = [[0, 1], [-lambda^2, -2 lambda]]`` (Hartikainen & Sarkka 2010), so

        Phi(d) = e^{-u} [[1 + u, d], [-lambda u, 1 - u]],   u = lambda d,
        P_inf  = a^2 diag(1, lambda^2),   h = (1, 0),

    and ``Q = P_inf - Phi P_inf Phi'`` in closed form (written so that no entry
    cancels for small u: ``Q_00 = a^2 P(3, 2u)``, the incomplete gamma ratio).
    celerite2's ``Matern32Term(sigma=a, rho=sqrt(3)/lambda)`` is the same kernel
    (approximated there by a complex term).

    Parameters
    ----------
    rate : float or array [M]
        lambda in 1/s (= sqrt(3) / length scale).
    scale : float or array [M]
        a, the amplitude.
    """

    kind: ClassVar[str] = "matern32"
    parameter_names: ClassVar[tuple[str, ...]] = ("rate", "scale")
    state_dim: ClassVar[int] = 2
    observation: ClassVar[tuple[float, ...]] = (1.0, 0.0)

    rate: Param
    scale: Param = 1.0

    @classmethod
    def covariance(cls, values: FloatArray, lag: FloatArray) -> FloatArray:
        u = values[0] * lag
        out: FloatArray = values[1] ** 2 * (1.0 + u) * np.exp(-u)
        return out

    @classmethod
    def stationary_covariance(cls, values: FloatArray) -> FloatArray:
        a2 = values[1] ** 2
        out = np.zeros((a2.size, 2, 2))
        out[:, 0, 0] = a2
        out[:, 1, 1] = a2 * values[0] ** 2
        return out

    @classmethod
    def discretise(cls, values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        a2, lam, u, e1 = _gap_terms(values, gaps)
        e2 = e1 * e1
        phi = np.empty((*u.shape, 2, 2))
        phi[..., 0, 0] = (1.0 + u) * e1
        phi[..., 0, 1] = gaps[None, :] * e1
        phi[..., 1, 0] = -lam * u * e1
        phi[..., 1, 1] = (1.0 - u) * e1
        q = np.empty_like(phi)
        q[..., 0, 0] = a2 * _gammainc3(2.0 * u)
        q[..., 0, 1] = q[..., 1, 0] = 2.0 * a2 * lam * u * u * e2
        q[..., 1, 1] = a2 * lam * lam * (-np.expm1(-2.0 * u) + 2.0 * u * (1.0 - u) * e2)
        return phi, q

    @classmethod
    def log_parameter_derivatives(
        cls, values: FloatArray, gaps: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        a2, lam, u, e1 = _gap_terms(values, gaps)
        e2 = e1 * e1
        _, q = cls.discretise(values, gaps)
        b, g = u.shape
        dphi = np.zeros((b, g, 2, 2, 2))
        # d Phi / d log lambda (at fixed d); Phi does not depend on a
        dphi[:, :, 0, 0, 0] = -u * u * e1
        dphi[:, :, 0, 0, 1] = -u * gaps[None, :] * e1
        dphi[:, :, 0, 1, 0] = -lam * u * (2.0 - u) * e1
        dphi[:, :, 0, 1, 1] = -u * (2.0 - u) * e1
        dq = np.zeros((b, g, 2, 2, 2))
        dq[:, :, 0, 0, 0] = 4.0 * a2 * u**3 * e2
        dq[:, :, 0, 0, 1] = dq[:, :, 0, 1, 0] = 2.0 * a2 * lam * u * u * (3.0 - 2.0 * u) * e2
        dq[:, :, 0, 1, 1] = 2.0 * q[..., 1, 1] + 4.0 * a2 * lam * lam * u * (1.0 - u) ** 2 * e2
        dq[:, :, 1] = 2.0 * q  # Q is proportional to a^2
        dp = np.zeros((b, 2, 2, 2))
        p_inf = cls.stationary_covariance(values)
        dp[:, 0, 1, 1] = 2.0 * p_inf[:, 1, 1]
        dp[:, 1] = 2.0 * p_inf
        return dphi, dq, dp

    @classmethod
    def gap_derivatives(cls, values: FloatArray, gaps: FloatArray) -> tuple[FloatArray, FloatArray]:
        a2, lam, u, e1 = _gap_terms(values, gaps)
        e2 = e1 * e1
        dphi = np.empty((*u.shape, 2, 2))  # F Phi(d)
        dphi[..., 0, 0] = -lam * u * e1
        dphi[..., 0, 1] = (1.0 - u) * e1
        dphi[..., 1, 0] = -lam * lam * (1.0 - u) * e1
        dphi[..., 1, 1] = -lam * (2.0 - u) * e1
        dq = np.empty_like(dphi)
        dq[..., 0, 0] = 4.0 * a2 * lam * u * u * e2
        dq[..., 0, 1] = dq[..., 1, 0] = 4.0 * a2 * lam * lam * u * (1.0 - u) * e2
        dq[..., 1, 1] = 4.0 * a2 * lam**3 * (1.0 - u) ** 2 * e2
        return dphi, dq


#: term kinds by name (for :func:`term_from_dict`)
TERM_KINDS: dict[str, type[Term]] = {"ou": OUTerm, "matern32": Matern32Term}


def term_from_dict(data: dict[str, Any]) -> Term:
    """Inverse of :meth:`Term.to_dict`."""
    kind = data.get("kind") if isinstance(data, dict) else None
    if kind not in TERM_KINDS:
        raise ValueError(f"unknown kernel term kind {kind!r} (known: {', '.join(TERM_KINDS)})")
    cls = TERM_KINDS[str(kind)]
    try:
        vals = [np.asarray(data[n], dtype=np.float64) for n in cls.parameter_names]
    except (KeyError, TypeError) as exc:
        raise ValueError(
            f"kernel term {kind!r} is missing or has a malformed field: {exc}"
        ) from None
    return cls.from_values([float(v) if v.ndim == 0 else v for v in vals])


@dataclass(frozen=True)
class StateSpaceForm:
    """A kernel's state-space model at gaps ``d`` [G], for B parameter sets (sensors).

    The terms' blocks sit on the diagonal (their states are independent), h is their
    observation vectors end to end, and ``r`` is the white-noise variance sigma^2.
    Derivatives are by the kernel's log-parameters in ``theta`` order (each term's,
    then log sigma), or by the gap; None when not requested.
    """

    h: FloatArray
    """[S] observation vector."""
    p_inf: FloatArray
    """[B, S, S] stationary covariance."""
    phi: FloatArray
    """[B, G, S, S] transition matrices."""
    q: FloatArray
    """[B, G, S, S] process-noise covariances."""
    r: FloatArray
    """[B] observation-noise variance."""
    dphi: FloatArray | None = None
    """[B, G, P, S, S] d Phi / d theta_p."""
    dq: FloatArray | None = None
    """[B, G, P, S, S] d Q / d theta_p."""
    dp_inf: FloatArray | None = None
    """[B, P, S, S] d P_inf / d theta_p."""
    dr: FloatArray | None = None
    """[B, P] d r / d theta_p (2 sigma^2 at log sigma, else 0)."""
    dphi_dgap: FloatArray | None = None
    """[B, G, S, S] d Phi / d d."""
    dq_dgap: FloatArray | None = None
    """[B, G, S, S] d Q / d d."""


def state_space_form(
    term_types: Sequence[type[Term]],
    values: FloatArray,
    gaps: ArrayLike,
    *,
    derivatives: bool = False,
    gap_derivatives: bool = False,
) -> StateSpaceForm:
    """Assemble the state-space model of ``sum_j term_j + white noise``.

    Parameters
    ----------
    term_types : sequence of Term classes
        The kernel's terms, in order.
    values : array [P, B]
        Natural parameter values in ``theta`` order (each term's, then sigma).
    gaps : array [G]
        Gaps (>= 0) at which Phi and Q are wanted.
    derivatives, gap_derivatives : bool
        Also the derivatives by the log-parameters / by the gap.
    """
    d = np.ascontiguousarray(np.atleast_1d(np.asarray(gaps, dtype=np.float64)))
    b = values.shape[1]
    n_par = values.shape[0]
    sizes = [t.state_dim for t in term_types]
    s_tot = int(sum(sizes))
    g = d.size
    h = np.concatenate([np.asarray(t.observation, dtype=np.float64) for t in term_types])
    p_inf = np.zeros((b, s_tot, s_tot))
    phi = np.zeros((b, g, s_tot, s_tot))
    q = np.zeros((b, g, s_tot, s_tot))
    dphi = np.zeros((b, g, n_par, s_tot, s_tot)) if derivatives else None
    dq = np.zeros_like(dphi) if dphi is not None else None
    dp_inf = np.zeros((b, n_par, s_tot, s_tot)) if derivatives else None
    dphi_dgap = np.zeros_like(phi) if gap_derivatives else None
    dq_dgap = np.zeros_like(phi) if gap_derivatives else None
    row = 0
    col = 0
    for term, size in zip(term_types, sizes, strict=True):
        npt = len(term.parameter_names)
        vals = values[col : col + npt]
        blk = slice(row, row + size)
        p_inf[:, blk, blk] = term.stationary_covariance(vals)
        phi[:, :, blk, blk], q[:, :, blk, blk] = term.discretise(vals, d)
        if dphi is not None and dq is not None and dp_inf is not None:
            tphi, tq, tp = term.log_parameter_derivatives(vals, d)
            dphi[:, :, col : col + npt, blk, blk] = tphi
            dq[:, :, col : col + npt, blk, blk] = tq
            dp_inf[:, col : col + npt, blk, blk] = tp
        if dphi_dgap is not None and dq_dgap is not None:
            dphi_dgap[:, :, blk, blk], dq_dgap[:, :, blk, blk] = term.gap_derivatives(vals, d)
        row += size
        col += npt
    if col != n_par - 1:
        raise ValueError(f"'values' has {n_par} rows but the terms need {col} + 1 (noise)")
    r = values[-1] ** 2
    dr = None
    if derivatives:
        dr = np.zeros((b, n_par))
        dr[:, -1] = 2.0 * r
    return StateSpaceForm(h, p_inf, phi, q, r, dphi, dq, dp_inf, dr, dphi_dgap, dq_dgap)

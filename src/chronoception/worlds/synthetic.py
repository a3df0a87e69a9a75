"""A synthetic world that draws exact samples of a state-space GP (the paper's assumption).

Each OU term is an AR(1) process at any spacing (the OU process is Markov, Doob
1942), so frames are exact draws of the Gaussian process, for any timestamps, in
O(N M J): ``x <- phi x + a sqrt(1 - phi^2) z``.  Any other state-space kernel
(a Matern-3/2 term, sums of terms) is drawn just as exactly from its own
transition and process noise, ``x <- Phi x + chol(Q) z``
(:func:`chronoception.perception.statespace.simulate`).  Used for validation
against a known truth, for demos and as the default world of the timing task:
:class:`OUWorldConfig` (registered as ``"ou"``) builds an :class:`OUWorld`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike

from ..arrays import FloatArray
from ..perception import statespace
from ..perception.calibration_result import per_sensor_means
from ..perception.kernel_families import kernel_from_spec
from ..perception.kernels import OUKernel, StateSpaceKernel
from .base import FixedRateWorld

__all__ = ["OUWorld", "OUWorldConfig", "sample_ou_frames"]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _ou_paths(
    state: FloatArray,
    dts: FloatArray,
    rates: FloatArray,
    scales: FloatArray,
    shocks: FloatArray,
    out: FloatArray,
) -> None:
    """Advance J x M OU states through gaps ``dts`` [K]; row k of ``out`` [<=K, M] gets the
    sum over terms after gap k.  Exact AR(1) steps: x <- phi x + a sqrt(1 - phi^2) z."""
    nj, m = state.shape
    n_out = out.shape[0]
    for k in range(dts.shape[0]):
        d = dts[k]
        if d > 0.0:
            for j in range(nj):
                for i in range(m):
                    lam_d = rates[j, i] * d
                    state[j, i] = (
                        math.exp(-lam_d) * state[j, i]
                        + scales[j, i] * math.sqrt(-math.expm1(-2.0 * lam_d)) * shocks[k, j, i]
                    )
        if k < n_out:
            for i in range(m):
                acc = 0.0
                for j in range(nj):
                    acc += state[j, i]
                out[k, i] = acc


def _psd_factor(mats: FloatArray) -> FloatArray:
    """L with L L' = A for a batch of symmetric PSD matrices [..., S, S] (Cholesky, or
    the eigen-decomposition where A is singular to rounding, e.g. Q at a tiny gap)."""
    try:
        out = np.asarray(np.linalg.cholesky(mats), dtype=np.float64)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(mats)
        out = np.asarray(v * np.sqrt(np.maximum(w, 0.0))[..., None, :], dtype=np.float64)
    return out


class _StateSpacePaths:
    """Exact paths of a kernel that is not a sum of OU terms (state [S, M])."""

    def __init__(self, kernel: StateSpaceKernel, n_sensors: int) -> None:
        self.kernel = kernel
        self.n_sensors = n_sensors
        form = kernel.state_space(n_sensors, [])
        self.h = form.h
        self.chol_inf = _psd_factor(form.p_inf)  # [B, S, S]

    def start(self, rng: np.random.Generator) -> FloatArray:
        """A draw from the stationary distribution, [S, M]."""
        z = rng.standard_normal((self.h.size, self.n_sensors))
        if self.chol_inf.shape[0] == 1:
            out: FloatArray = self.chol_inf[0] @ z
            return out
        per_sensor: FloatArray = np.einsum("mab,bm->am", self.chol_inf, z)
        return per_sensor

    def advance(
        self, state: FloatArray, dts: FloatArray, shocks: FloatArray, out: FloatArray
    ) -> None:
        """Move ``state`` through the gaps ``dts`` [K] (see :func:`.statespace.simulate`)."""
        positive = dts > 0.0
        gaps, inverse = np.unique(dts[positive], return_inverse=True)
        idx = np.full(dts.size, -1, dtype=np.intp)
        idx[positive] = inverse
        form = self.kernel.state_space(self.n_sensors, gaps)
        statespace.simulate(state, idx, self.h, form.phi, _psd_factor(form.q), shocks, out)


def sample_ou_frames(
    kernel: StateSpaceKernel,
    timestamps: ArrayLike,
    n_sensors: int,
    mean: ArrayLike = 0.0,
    seed: int | np.random.Generator | None = None,
) -> FloatArray:
    """Exact draw of M independent GP series with ``kernel`` at ``timestamps``.

    Returns frames [N, M] = mean + sum_j f_j + noise, each f_j an exact path of
    the kernel's term j (an OU path for OU terms) started from its stationary
    distribution.  Any :class:`StateSpaceKernel` is accepted (the name is historical).
    """
    t = np.asarray(timestamps, dtype=np.float64)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)):
        raise ValueError("'timestamps' must be a non-empty, finite, non-decreasing 1-D array")
    if not isinstance(n_sensors, int | np.integer) or n_sensors < 1:
        raise ValueError(f"'n_sensors' must be a positive integer, got {n_sensors!r}")
    rng = np.random.default_rng(seed)  # a Generator is returned as it is
    mu = np.broadcast_to(np.asarray(mean, dtype=np.float64), (n_sensors,))
    n = t.size
    out = np.empty((n, n_sensors))
    dts = np.concatenate([[0.0], np.diff(t)])
    if kernel.is_ou:
        rates, scales, noise = kernel.arrays(int(n_sensors))
        state = scales * rng.standard_normal(scales.shape)  # [J, M] stationary start
        _ou_paths(state, dts, rates, scales, rng.standard_normal((n, *scales.shape)), out)
    else:
        paths = _StateSpacePaths(kernel, int(n_sensors))
        state = paths.start(rng)
        paths.advance(state, dts, rng.standard_normal((n, *state.shape)), out)
        noise = kernel.parameter_values(int(n_sensors))[-1]
    out += noise * rng.standard_normal((n, n_sensors))
    out += mu
    return out


class OUWorld(FixedRateWorld):
    """A world whose M sensors are independent GPs with a state-space kernel.

    Parameters
    ----------
    kernel : StateSpaceKernel
        The true kernel (OUKernel, OUSumKernel, Matern32Kernel, ...; shared or per sensor).
    n_sensors : int
        M.
    rate_hz : float
        Scan rate; frames are taken at t = k / rate_hz since :meth:`reset`.
    mean : float or array [M]
        Sensor means.
    """

    def __init__(
        self,
        kernel: StateSpaceKernel,
        n_sensors: int,
        rate_hz: float = 20.0,
        mean: ArrayLike = 0.0,
    ) -> None:
        if not isinstance(kernel, StateSpaceKernel):
            raise TypeError("'kernel' must be a StateSpaceKernel (OUKernel, Matern32Kernel, ...)")
        if not isinstance(n_sensors, int | np.integer) or n_sensors < 1:
            raise ValueError(f"'n_sensors' must be a positive integer, got {n_sensors!r}")
        if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"'rate_hz' must be a positive number, got {rate_hz!r}")
        self.kernel = kernel
        self._n_sensors = int(n_sensors)
        self._rate_hz = float(rate_hz)
        self._paths: _StateSpacePaths | None = None
        if kernel.is_ou:
            self._rates, self._scales, self._noise = kernel.arrays(self._n_sensors)
        else:
            self._paths = _StateSpacePaths(kernel, self._n_sensors)
            self._noise = kernel.parameter_values(self._n_sensors)[-1]
        self.mean = per_sensor_means(mean, self._n_sensors)
        if not np.isfinite(self.mean).all():
            raise ValueError(f"'mean' must be finite, got {mean!r}")  # else every frame is NaN
        self.reset(None)

    def reset(self, seed: int | np.random.Generator | None = None) -> None:
        """Start a new stationary path; the clock restarts at 0."""
        self._rng = np.random.default_rng(seed)  # a Generator is returned as it is
        if self._paths is None:
            self._state = self._scales * self._rng.standard_normal(self._scales.shape)
        else:
            self._state = self._paths.start(self._rng)
        self._restart_clock()

    def advance(self, duration_s: float) -> tuple[FloatArray, FloatArray]:
        """Move forward ``duration_s`` seconds; return (timestamps [n], frames [n, M]) of the scans taken."""
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"'duration_s' must be a finite number >= 0, got {duration_s!r}")
        end = self._state_time + duration_s
        idx = self._scans_until(end)
        times = idx / self._rate_hz
        # gaps: to each scan in turn, then on to the end of the requested span
        dts = np.diff(np.concatenate([[self._state_time], times, [end]]))
        frames = np.empty((idx.size, self._n_sensors))
        shocks = self._rng.standard_normal((dts.size, *self._state.shape))
        if self._paths is None:
            _ou_paths(self._state, dts, self._rates, self._scales, shocks, frames)
        else:
            self._paths.advance(self._state, dts, shocks, frames)
        frames += self.mean + self._noise * self._rng.standard_normal((idx.size, self._n_sensors))
        self._state_time = end
        return times, frames


@dataclass(frozen=True)
class OUWorldConfig:
    """Synthetic OU sensors (the paper's model, eq. (4)); defaults: the paper's tab:hypEst."""

    rate: float = 0.65
    """OU rate lambda [1/s] (paper appendix: 0.65)."""
    noise: float = 0.2
    """Observation noise sd sigma (paper appendix: 0.2)."""
    scale: float = 1.0
    """OU amplitude a (the paper fixes 1 on standardised data)."""
    n_sensors: int = 15
    """M: sensors read (paper: ~15 of 365 LIDAR beams were enough)."""
    rate_hz: float = 20.0
    """Scan rate [Hz] (a typical 2-D LIDAR's 10-40 Hz). A k-step interval then holds
    6k + 1 real frames (7 to 49), all used by the GP timer's N = 60. Higher rates give
    more frames and a sharper estimate but cost more world time per step."""
    mean: float = 0.0
    """Mean of every sensor."""
    kernel_spec: str | None = None
    """The true kernel written as on a command line (``kernel_from_spec``, e.g. a sum of
    OU terms ``"ou2:rates=0.5/3,scales=1/0.5,noise=0.3"``); None: the OU kernel of
    ``rate``, ``noise`` and ``scale``."""

    def __post_init__(self) -> None:
        for label, value in (("rate", self.rate), ("scale", self.scale), ("rate_hz", self.rate_hz)):
            if not value > 0.0:
                raise ValueError(f"world {label} must be > 0, got {value}")
        if not self.noise >= 0.0:
            raise ValueError(f"world noise must be >= 0, got {self.noise}")
        if self.n_sensors < 1:
            raise ValueError(f"world n_sensors must be >= 1, got {self.n_sensors}")
        if not math.isfinite(self.mean):
            raise ValueError(f"world mean must be finite, got {self.mean}")
        if self.kernel_spec is not None:
            kernel_from_spec(self.kernel_spec)  # a bad spec fails here, in one line

    @property
    def kernel(self) -> StateSpaceKernel:
        """The true kernel of every sensor."""
        if self.kernel_spec is not None:
            return kernel_from_spec(self.kernel_spec)
        return OUKernel(rate=self.rate, noise=self.noise, scale=self.scale)

    def build(self) -> OUWorld:
        """A new (not yet reset) world."""
        return OUWorld(
            kernel=self.kernel, n_sensors=self.n_sensors, rate_hz=self.rate_hz, mean=self.mean
        )

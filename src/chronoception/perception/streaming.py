"""Streaming perception: the posterior over elapsed time after every frame.

One Kalman filter per (candidate spacing, sensor) is advanced by each new frame,
O(M x candidates x S^2) per frame (S the kernel's state dimension) and no history
kept but the observation mask (for the Cramer-Rao bound on request).  The filter
runs on the kernel's own state-space form (transition, process noise,
observation vector; :meth:`.kernels.StateSpaceKernel.state_space`), so any
kernel is tracked the same way.  The frames
arrive at a fixed but unknown rate: the hypotheses are the spacing Delta, and
after k frames the elapsed time is tau = (k - 1) Delta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .calibration import Calibration
from .estimation import (
    ElapsedTimeEstimate,
    PosteriorSummary,
    PriorLike,
    _reference_rate,
    _sensor_indices,
    _summarise,
    _touches_range,
    fisher_information,
    parse_prior,
)
from .kalman import LOG_2PI
from .spacing import warn_if_uneven

__all__ = ["ElapsedTimeTracker", "TrackerUpdate"]


@dataclass(frozen=True)
class TrackerUpdate(PosteriorSummary):
    """The posterior over elapsed time after ``n_frames`` frames (see :class:`PosteriorSummary`).

    ``at_boundary``: the candidate spacings, not the frames, bound the posterior
    (as for :class:`ElapsedTimeEstimate`, with the grid as the search range).
    """

    n_frames: int
    at_boundary: bool = False


class ElapsedTimeTracker:
    """Online elapsed-time estimator: ``update(frame)`` after every frame.

    Parameters
    ----------
    calibration : Calibration
        Kernel and means of the sensors.
    sensors : array of int, optional
        Sensors to use (default: all included ones).
    spacing_grid : array, optional
        Candidate frame spacings in seconds (default: 192 log-spaced values with
        lambda * Delta in [1e-3, 10]).
    prior : prior
        Prior on tau, as for :func:`estimate_elapsed_time`.

    Warns
    -----
    UnevenSpacingWarning
        When the calibration log's frames were not evenly spaced in time: the
        tracker assumes frames arrive at a fixed rate.
    """

    def __init__(
        self,
        calibration: Calibration,
        sensors: ArrayLike | None = None,
        spacing_grid: ArrayLike | None = None,
        prior: PriorLike = "uniform",
    ) -> None:
        if not isinstance(calibration, Calibration):
            raise TypeError("'calibration' must be a Calibration")
        self.calibration = calibration
        self.sensors = (
            np.asarray(calibration.included, dtype=np.intp)
            if sensors is None
            else _sensor_indices(sensors, calibration.n_sensors)
        )
        self.kernel = calibration.kernel.select(self.sensors)
        m = self.sensors.size
        if spacing_grid is None:
            ref = _reference_rate(self.kernel, m)
            grid = np.geomspace(1e-3 / ref, 10.0 / ref, 192)
        else:
            grid = np.asarray(spacing_grid, dtype=np.float64)
            if grid.ndim != 1 or grid.size < 3 or np.any(~np.isfinite(grid)) or np.any(grid <= 0):
                raise ValueError("'spacing_grid' must be a 1-D array of >= 3 positive spacings")
            grid = np.sort(grid)
        self.spacing_grid = grid
        self.prior = parse_prior(prior)
        form = self.kernel.state_space(m, grid)
        t, s_dim = grid.size, form.h.size
        self._h = form.h  # [S]
        self._phi = np.broadcast_to(np.swapaxes(form.phi, 0, 1), (t, m, s_dim, s_dim))
        self._q = np.broadcast_to(np.swapaxes(form.q, 0, 1), (t, m, s_dim, s_dim))
        self._p0 = np.broadcast_to(form.p_inf, (m, s_dim, s_dim))
        self._r = np.broadcast_to(form.r, (m,))
        self.reset()
        warn_if_uneven(calibration.frame_spacing, "the calibration log's frames")

    def reset(self) -> None:
        """Forget all frames (a new interval starts)."""
        t, m, s_dim, _ = self._phi.shape
        self._mean = np.zeros((t, m, s_dim))
        self._cov = np.broadcast_to(self._p0, (t, m, s_dim, s_dim)).copy()
        self._ll = np.zeros(t)
        self._observed: list[NDArray[np.bool_]] = []

    @property
    def n_frames(self) -> int:
        return len(self._observed)

    def update(self, frame: ArrayLike) -> TrackerUpdate | None:
        """Add one frame [M] (NaN = missing); return the posterior, or None before 2 frames."""
        try:
            f = np.asarray(frame, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError("'frame' must be a numeric array of one value per sensor") from None
        if f.shape != (self.calibration.n_sensors,):
            raise ValueError(
                f"'frame' must have shape ({self.calibration.n_sensors},), got {f.shape}"
            )
        if np.any(np.isinf(f)):
            raise ValueError("'frame' contains +-inf; mark missing values as NaN")
        y = f[self.sensors] - self.calibration.mean[self.sensors]
        obs = ~np.isnan(y)
        if self._observed:
            # predict to this frame: m <- Phi m, P <- Phi P Phi' + Q
            self._mean = np.einsum("tmab,tmb->tma", self._phi, self._mean)
            self._cov = self._phi @ self._cov @ np.swapaxes(self._phi, -1, -2) + self._q
        if obs.any():
            cov = self._cov[:, obs]
            ph = cov @ self._h  # P h  [T, Mo, S]
            s = ph @ self._h + self._r[obs]  # [T, Mo]
            v = y[obs] - self._mean[:, obs] @ self._h
            self._ll += -0.5 * (
                LOG_2PI * obs.sum() + np.log(s).sum(axis=1) + (v * v / s).sum(axis=1)
            )
            gain = ph / s[..., None]
            self._mean[:, obs] += gain * v[..., None]
            self._cov[:, obs] = cov - ph[..., :, None] * gain[..., None, :]
        self._observed.append(obs)
        return self.current()

    def current(self) -> TrackerUpdate | None:
        """The posterior after the frames so far (None before 2 frames)."""
        k = self.n_frames
        if k < 2:
            return None
        taus = (k - 1) * self.spacing_grid
        mode, mean, sd, ci, dens = _summarise(taus, self._ll + self.prior.log_density(taus))
        edge = _touches_range(taus, dens, mode, float(taus[0]), float(taus[-1]))
        return TrackerUpdate(
            map=mode,
            mean=mean,
            sd=sd,
            interval95=ci,
            grid=taus,
            posterior=dens,
            n_frames=k,
            at_boundary=edge,
        )

    def estimate(self) -> ElapsedTimeEstimate:
        """The full estimate, including the Cramer-Rao sd (O(N) in the frames so far)."""
        cur = self.current()
        if cur is None:
            raise ValueError("the tracker needs at least two frames for an estimate")
        observed = np.array(self._observed)
        info = fisher_information(observed, self.kernel, cur.map).sum()
        return ElapsedTimeEstimate(
            map=cur.map,
            mean=cur.mean,
            sd=cur.sd,
            interval95=cur.interval95,
            grid=cur.grid,
            posterior=cur.posterior,
            sensors=self.sensors,
            crb_sd=float(1.0 / math.sqrt(info)) if info > 0 else float("inf"),
            n_frames=cur.n_frames,
            prior=self.prior.name,
            at_boundary=cur.at_boundary,
        )

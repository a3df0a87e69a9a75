"""The calibration log: validated timestamps, several recordings joined into one log,
each sensor standardised (:class:`Record`), and the per-sensor fits of
:mod:`.calibration` (:class:`SensorFits`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import ArrayLike

from ..arrays import FloatArray, IntArray
from .kernels import StateSpaceKernel
from .likelihood import as_frames
from .motion import as_commands
from .reml import RemlObjective
from .spacing import as_timestamps

__all__ = [
    "MIN_OBSERVED",
    "Record",
    "SensorFits",
    "concatenate_recordings",
    "no_sensor_left",
    "standardise",
    "usable_sensors",
    "validate_timestamps",
]

#: a sensor needs at least this many observed frames to be calibrated
MIN_OBSERVED = 8


def validate_timestamps(timestamps: ArrayLike, n: int) -> FloatArray:
    t = as_timestamps(timestamps)
    if t.shape[0] != n:
        raise ValueError(f"'timestamps' must have one entry per frame ({n}), got {t.shape[0]}")
    return t


@overload
def concatenate_recordings(
    recordings: Sequence[tuple[ArrayLike, ArrayLike]],
) -> tuple[FloatArray, FloatArray]: ...


@overload
def concatenate_recordings(
    recordings: Sequence[tuple[ArrayLike, ArrayLike, ArrayLike]],
) -> tuple[FloatArray, FloatArray, FloatArray]: ...


def concatenate_recordings(
    recordings: Sequence[tuple[ArrayLike, ...]],
) -> tuple[FloatArray, ...]:
    """Join several recordings (frames [N_r, M], timestamps [N_r], and optionally the
    robot's commands [N_r, 2]) into one log for calibration.

    Each recording is shifted in time to start a long gap after the previous one ends,
    so the Kalman filter treats them as independent draws of the same world (over the
    gap the OU state forgets everything: phi = exp(-lambda gap) = 0), and the gaps do not
    count as record (``BREAK_FACTOR``).  Calibrating on several shorter runs averages
    over what one long run may not show (a robot's runs differ in how busy they are).
    With commands, ``calibrate(frames, t, commands=C, lidar=...)`` holds each recording
    out in turn to measure the scan-change model's spread.

    Returns
    -------
    (frames, timestamps) or (frames, timestamps, commands)
        As the recordings were given: all (frames, timestamps) pairs, or all
        (frames, timestamps, commands) triples.
    """
    if len(recordings) == 0:
        raise ValueError("'recordings' must hold at least one (frames, timestamps) pair")
    sizes = {len(rec) for rec in recordings}
    if not sizes <= {2, 3} or len(sizes) != 1:
        raise ValueError(
            "'recordings' must all be (frames, timestamps) pairs or all (frames, "
            "timestamps, commands) triples"
        )
    frames_list: list[FloatArray] = []
    times_list: list[FloatArray] = []
    commands_list: list[FloatArray] = []
    for r, (frames, timestamps, *commands) in enumerate(recordings):
        y = as_frames(frames, f"recordings[{r}] frames", min_frames=2)
        t = validate_timestamps(timestamps, y.shape[0])
        if frames_list and y.shape[1] != frames_list[0].shape[1]:
            raise ValueError(
                f"recordings[{r}] has {y.shape[1]} sensors but recordings[0] has {frames_list[0].shape[1]}"
            )
        frames_list.append(y)
        times_list.append(t - t[0])
        if commands:
            commands_list.append(as_commands(commands[0], y.shape[0], f"recordings[{r}] commands"))
    total = sum(float(t[-1]) for t in times_list) + 1.0
    # lambda >= 0.05 / record (the calibration bound), so lambda * gap >= 50: phi < 2e-22;
    # a longer gap would cost timestamp resolution (float64 at 1e6 s: 1e-10 s)
    gap = 1e3 * total
    offset = 0.0
    shifted = []
    for t in times_list:
        shifted.append(t + offset)
        offset += float(t[-1]) + gap
    joined = (np.concatenate(frames_list), np.concatenate(shifted))
    return (*joined, np.concatenate(commands_list)) if commands_list else joined


@dataclass
class Record:
    """The calibration log standardised per sensor, and what every fit step needs of it.

    ``z = (y - center) / spread`` (median and sd of each usable sensor; one common
    sd in shared mode, so a shared amplitude means the same for all sensors).
    """

    y: FloatArray
    t: FloatArray
    dts: FloatArray
    z: FloatArray
    center: FloatArray
    spread: FloatArray
    duration: float
    med_dt: float
    template: StateSpaceKernel
    bounds: list[tuple[float, float]]
    #: every q-th frame (z, gaps) for the starts of the fits (``COARSE_FRAMES``), or None
    coarse: tuple[FloatArray, FloatArray] | None = None

    def series(self, i: int, lo: int = 0, hi: int | None = None) -> tuple[FloatArray, FloatArray]:
        """Standardised frames of sensor i on frames lo:hi and their gaps (contiguous)."""
        hi = self.z.shape[0] if hi is None else hi
        return np.ascontiguousarray(self.z[lo:hi, i]), np.ascontiguousarray(self.dts[lo : hi - 1])

    def objective(self, rows: IntArray) -> RemlObjective:
        """The summed REML of ``rows`` over the whole log."""
        return RemlObjective(self.template, np.ascontiguousarray(self.z[:, rows].T), self.dts)

    def coarse_objective(self, rows: IntArray) -> RemlObjective | None:
        """The summed REML of ``rows`` over every q-th frame, or None (a short log)."""
        if self.coarse is None:
            return None
        z, dts = self.coarse
        return RemlObjective(self.template, np.ascontiguousarray(z[:, rows].T), dts)


@dataclass
class SensorFits:
    """Log-parameters (``theta`` layout) and their covariance for every sensor (NaN: none)."""

    log_params: FloatArray  # [M, P] the kernel each sensor is used with
    cov: FloatArray  # [M, P, P]
    own_params: FloatArray  # [M, P] each sensor's own fit
    own_ll: FloatArray  # [M] REML at the own fit (standardised units)
    loglik: float = float("nan")  # REML of the included sensors under their kernels


def standardise(y: FloatArray, shared: bool) -> tuple[FloatArray, FloatArray, dict[int, str]]:
    """Step 1: centre (median) and spread (sd) of every sensor; degenerate ones excluded."""
    m = y.shape[1]
    excluded: dict[int, str] = {}
    center = np.zeros(m)
    spread = np.ones(m)
    for i in range(m):
        col = y[:, i]
        obs = col[~np.isnan(col)]
        if obs.size < MIN_OBSERVED:
            few = f"only {obs.size} observed frames (need {MIN_OBSERVED})"
            excluded[i] = "all frames missing" if obs.size == 0 else few
            continue
        sd = float(np.std(obs))
        if sd <= 1e-12 * max(1.0, float(np.max(np.abs(obs)))):
            excluded[i] = "constant data (no variation to learn from)"
            continue
        center[i] = float(np.median(obs))
        spread[i] = sd
    usable = usable_sensors(m, excluded)
    if usable.size == 0:
        no_sensor_left(excluded)
    if shared:
        # one scale for all sensors keeps a common amplitude meaningful
        spread[usable] = float(np.sqrt(np.mean(spread[usable] ** 2)))
    return center, spread, excluded


def usable_sensors(m: int, excluded: dict[int, str]) -> IntArray:
    return np.array([i for i in range(m) if i not in excluded], dtype=np.intp)


def no_sensor_left(excluded: dict[int, str]) -> None:
    reasons = sorted(set(excluded.values()))
    raise ValueError(f"no sensor can be calibrated: {'; '.join(reasons)}")

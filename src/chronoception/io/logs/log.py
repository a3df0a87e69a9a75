"""The sensor log and its rules: :class:`SensorLog`, :class:`LogError` and the checks
every format shares (the rules are in the :mod:`chronoception.io.logs` docstring)."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ...arrays import FloatArray
from ...lidar_mount import as_lidar_mount

__all__ = ["COMMAND_COLUMNS", "TIME_COLUMN", "LogError", "SensorLog", "StrPath"]

StrPath = str | os.PathLike[str]

#: Name of the timestamp column (CSV, Parquet) or array (NPZ).
TIME_COLUMN = "t"
#: Columns of the velocity commands (CSV, Parquet): linear m/s, angular rad/s.
COMMAND_COLUMNS = ("cmd_linear_m_s", "cmd_angular_rad_s")


class LogError(ValueError):
    """A sensor log cannot be read: missing, unreadable, corrupt or malformed.

    ``str(error)`` is one line, ``"<path>: <what is wrong>; <what is expected>"``.

    Parameters
    ----------
    path : str or os.PathLike
        The file concerned.
    reason : str
        What is wrong and what is expected (line breaks are replaced by spaces).

    Attributes
    ----------
    path : str
        The file concerned, as given.
    reason : str
        The message without the path.
    """

    def __init__(self, path: StrPath, reason: str) -> None:
        self.path = os.fspath(path)
        self.reason = " ".join(reason.splitlines())
        super().__init__(self.path, self.reason)

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"


class _InvalidLog(ValueError):
    """A log's arrays break the rules; the message is the reason alone (no path)."""


def _default_where(i: int) -> str:
    return f"frame {i}"


def _check_names(names: tuple[str, ...], n_sensors: int) -> None:
    if len(names) != n_sensors:
        raise _InvalidLog(
            f"{len(names)} sensor names for {n_sensors} sensor columns; "
            "expected one name per sensor"
        )
    seen: set[str] = set()
    for j, name in enumerate(names):
        if not isinstance(name, str):
            raise _InvalidLog(f"sensor name {j} is {name!r}, not a string; expected str names")
        if not name:
            raise _InvalidLog(f"sensor {j} has an empty name; expected a non-empty name")
        if name == TIME_COLUMN:
            raise _InvalidLog(
                f"a sensor is named {TIME_COLUMN!r}, which is reserved for the timestamps; "
                "rename the sensor"
            )
        if name in seen:
            raise _InvalidLog(f"duplicate sensor name {name!r}; expected unique names")
        seen.add(name)


def _check_log(
    frames: FloatArray,
    timestamps: FloatArray | None,
    names: tuple[str, ...],
    where: Callable[[int], str] = _default_where,
) -> None:
    """Raise :class:`_InvalidLog` if the arrays break the rules of the module docstring.

    ``where(i)`` names frame ``i`` in messages (``"frame 3"``, or ``"line 5"`` for CSV).
    """
    if frames.ndim != 2:
        raise _InvalidLog(f"frames have shape {frames.shape}; expected [N frames, M sensors] (2-D)")
    n_frames, n_sensors = frames.shape
    if n_frames == 0:
        raise _InvalidLog("the log has no frames (0 rows); expected at least one frame")
    if n_sensors == 0:
        raise _InvalidLog(
            f"the log has no sensor columns; expected at least one besides {TIME_COLUMN!r}"
        )
    _check_names(names, n_sensors)
    if timestamps is not None:
        if timestamps.shape != (n_frames,):
            raise _InvalidLog(
                f"timestamps have shape {timestamps.shape} for {n_frames} frames; "
                f"expected one timestamp per frame, shape ({n_frames},)"
            )
        bad = np.flatnonzero(~np.isfinite(timestamps))
        if bad.size:
            i = int(bad[0])
            raise _InvalidLog(
                f"timestamp at {where(i)} is {float(timestamps[i])!r}; "
                "expected finite timestamps in seconds"
            )
        steps = np.flatnonzero(np.diff(timestamps) <= 0.0)
        if steps.size:
            i = int(steps[0]) + 1
            raise _InvalidLog(
                f"timestamps are not strictly increasing: t={float(timestamps[i])!r} at "
                f"{where(i)} follows t={float(timestamps[i - 1])!r} at {where(i - 1)}; "
                "expected each timestamp to be greater than the previous one"
            )
    infinite = np.argwhere(np.isinf(frames))
    if infinite.size:
        i, j = (int(k) for k in infinite[0])
        raise _InvalidLog(
            f"sensor {names[j]!r} is {float(frames[i, j])!r} at {where(i)}; expected finite "
            "values (use NaN for a missing value)"
        )
    if np.isnan(frames).all():
        raise _InvalidLog(
            "every frame value is missing (NaN); expected at least one sensor reading"
        )


@dataclass(frozen=True, eq=False)
class SensorLog:
    """A sensor log: ``N`` frames of ``M`` sensors, optional timestamps and sensor names.

    Constructing one checks the rules of :mod:`chronoception.io.logs` (at least one
    frame and sensor, one unique name per sensor, finite strictly increasing timestamps,
    no infinite values, not all NaN) and raises :class:`ValueError` if they are broken.
    Comparison is by identity (compare the arrays with :func:`numpy.array_equal`).

    Parameters
    ----------
    frames : numpy.ndarray of float64, shape (N, M)
        Sensor readings, one row per frame; ``NaN`` marks a missing reading. Converted to
        float64 if given another numeric dtype.
    timestamps : numpy.ndarray of float64, shape (N,), or None
        Time of each frame in seconds, or ``None`` when the log has none.
    sensor_names : tuple of str, length M
        One name per sensor column.
    source : str, default ""
        Where the log came from (a path), for messages.
    commands : numpy.ndarray of float64, shape (N, 2), or None
        The robot's velocity command in effect at each frame (linear m/s, angular
        rad/s), or ``None`` when the log has none.
    lidar : (float, float, float) or None
        (angle_min, angle_max, range_max) of a LIDAR's beams (rad, rad, m), evenly
        spaced from angle_min to angle_max, or ``None`` when the log does not say.
    lidar_mount : (float, float, float) or None
        Where that LIDAR sits on the robot's base: (x forward, y left) in metres and its
        yaw in radians (a ROS 2 bag's ``/tf_static``), or ``None`` when the log does not say.
    """

    frames: FloatArray
    timestamps: FloatArray | None
    sensor_names: tuple[str, ...]
    source: str = field(default="")
    commands: FloatArray | None = None
    lidar: tuple[float, float, float] | None = None
    lidar_mount: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        frames = np.asarray(self.frames, dtype=np.float64)
        timestamps = (
            None if self.timestamps is None else np.asarray(self.timestamps, dtype=np.float64)
        )
        names = tuple(self.sensor_names)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "timestamps", timestamps)
        object.__setattr__(self, "sensor_names", names)
        _check_log(frames, timestamps, names)
        if self.commands is not None:
            commands = np.asarray(self.commands, dtype=np.float64)
            if commands.shape != (frames.shape[0], 2):
                raise _InvalidLog(
                    f"commands have shape {commands.shape} for {frames.shape[0]} frames; "
                    f"expected one (linear, angular) command per frame, shape ({frames.shape[0]}, 2)"
                )
            bad = np.argwhere(~np.isfinite(commands))
            if bad.size:
                raise _InvalidLog(
                    f"the command at frame {int(bad[0][0])} is not finite; expected a finite "
                    "(linear m/s, angular rad/s) set-point in every frame"
                )
            object.__setattr__(self, "commands", commands)
        if self.lidar is not None:
            lidar = tuple(float(v) for v in self.lidar)
            if len(lidar) != 3 or not all(math.isfinite(v) for v in lidar):
                raise _InvalidLog(
                    f"lidar is {self.lidar!r}; expected finite (angle_min, angle_max, range_max)"
                )
            if not (lidar[1] > lidar[0] and lidar[2] > 0):
                raise _InvalidLog(
                    f"lidar is {lidar!r}; expected angle_max > angle_min and range_max > 0 "
                    "(a scanner whose angles decrease: its beams in reverse order and the "
                    "two angles swapped)"
                )
            object.__setattr__(self, "lidar", lidar)
        if self.lidar_mount is not None:
            try:
                mount = as_lidar_mount(self.lidar_mount)
            except ValueError as exc:
                raise _InvalidLog(str(exc)) from None
            object.__setattr__(self, "lidar_mount", mount)

    @property
    def n_frames(self) -> int:
        """Number of frames ``N``."""
        return int(self.frames.shape[0])

    @property
    def n_sensors(self) -> int:
        """Number of sensors ``M``."""
        return int(self.frames.shape[1])


def _make_log(
    path: Path,
    frames: FloatArray,
    timestamps: FloatArray | None,
    names: tuple[str, ...],
    commands: FloatArray | None = None,
    lidar: tuple[float, float, float] | None = None,
    lidar_mount: tuple[float, float, float] | None = None,
) -> SensorLog:
    try:
        return SensorLog(frames, timestamps, names, os.fspath(path), commands, lidar, lidar_mount)
    except _InvalidLog as exc:
        raise LogError(path, str(exc)) from None


def _commands_from_columns(path: Path, log: SensorLog) -> SensorLog:
    """The :data:`COMMAND_COLUMNS` of a log read as sensors, moved to ``commands``."""
    present = [c for c in COMMAND_COLUMNS if c in log.sensor_names]
    if not present:
        return log
    if len(present) == 1:
        missing = next(c for c in COMMAND_COLUMNS if c not in present)
        raise LogError(
            path,
            f"column {present[0]!r} without {missing!r}; expected both velocity-command "
            f"columns ({', '.join(COMMAND_COLUMNS)}) or neither",
        )
    if log.commands is not None:
        raise LogError(path, "commands given twice (columns and a 'commands' array)")
    cols = [log.sensor_names.index(c) for c in COMMAND_COLUMNS]
    keep = [j for j in range(log.n_sensors) if j not in cols]
    if not keep:
        raise LogError(path, "the log has only velocity commands; expected sensor columns too")
    return _make_log(
        path,
        np.ascontiguousarray(log.frames[:, keep]),
        log.timestamps,
        tuple(log.sensor_names[j] for j in keep),
        np.ascontiguousarray(log.frames[:, cols]),
        log.lidar,
        log.lidar_mount,
    )


def _default_names(n_sensors: int) -> tuple[str, ...]:
    return tuple(f"sensor_{j}" for j in range(n_sensors))


def _check_unique_columns(path: Path, names: Sequence[str], where: str = "") -> None:
    """A :class:`LogError` at the first repeated column name (numbered from 1); ``where``
    starts the message (e.g. the CSV header's line)."""
    first: dict[str, int] = {}
    for k, name in enumerate(names, start=1):
        if name in first:
            raise LogError(
                path,
                f"{where}duplicate column name {name!r} (columns {first[name]} and {k}); "
                "expected unique column names",
            )
        first[name] = k


def _split_columns(
    names: list[str], table: FloatArray
) -> tuple[FloatArray, FloatArray | None, tuple[str, ...]]:
    """Split a [N, columns] table into frames, timestamps and sensor names."""
    if TIME_COLUMN not in names:
        return table, None, tuple(names)
    k = names.index(TIME_COLUMN)
    keep = [j for j in range(len(names)) if j != k]
    frames = np.ascontiguousarray(table[:, keep])
    return frames, np.ascontiguousarray(table[:, k]), tuple(names[j] for j in keep)


def _log_to_write(
    path: Path,
    frames: ArrayLike,
    timestamps: ArrayLike | None,
    sensor_names: Sequence[str] | None,
) -> SensorLog:
    def fail(reason: str) -> ValueError:
        return ValueError(f"cannot write {os.fspath(path)}: {reason}")

    try:
        arr = np.asarray(frames, dtype=np.float64)
        t = None if timestamps is None else np.asarray(timestamps, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise fail(f"frames and timestamps must be numeric ({exc})") from None
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if isinstance(sensor_names, str):
        raise fail("sensor_names must be a sequence of names, not one string")
    if sensor_names is None:
        names = _default_names(arr.shape[1]) if arr.ndim == 2 else ()
    else:
        names = tuple(sensor_names)
    try:
        log = SensorLog(arr, t, names, source=os.fspath(path))
    except _InvalidLog as exc:
        raise fail(str(exc)) from None
    for name in names:
        if name != name.strip() or not name.isprintable():
            raise fail(
                f"sensor name {name!r} has leading/trailing whitespace or unprintable "
                "characters; expected printable names that survive every format"
            )
    return log

"""Sensor logs on disk: read and write ``[N frames, M sensors]`` recordings.

A *sensor log* is a ``float64`` matrix of ``N`` frames (rows, in time order) by ``M``
sensors (columns), with ``NaN`` for a missing reading, plus optional per-frame timestamps
in seconds and one name per sensor. :func:`read_log` returns a :class:`SensorLog`;
:func:`write_log` writes one atomically. The format is chosen by the file extension
(case-insensitive).

Formats
-------
``.csv``
    UTF-8 text (a leading byte-order mark is ignored), comma-separated, lines ending in
    ``\\n`` or ``\\r\\n``, quoting as in Python's :mod:`csv` module (``"a,b"``).

    * The first line is the header and is required: one non-empty, unique name per
      column (surrounding whitespace is stripped). A first line whose cells are all
      numbers is rejected as a missing header.
    * The column named exactly ``t`` (optional, anywhere, conventionally first) holds the
      timestamps in seconds. Every other column is one sensor, named by its header.
    * Every following line is one frame with exactly one cell per header column. Blank
      lines are skipped.
    * A cell is a decimal number such as ``3``, ``-0.25`` or ``6.02e23`` (surrounding
      whitespace is ignored). An empty cell or ``nan`` (any case, e.g. ``NaN``) is a
      missing value. ``inf``, ``-inf`` and numbers too large for float64 are rejected
      (write an empty cell or ``nan`` for a missing value); so is any other text. The
      error names the line (1-based; the header is line 1) and the column.
    * Written as: ``t`` first when there are timestamps, then the sensors in order;
      every value in the shortest form that reads back to the same float64 bit for bit;
      a missing value as an empty cell (as ``""`` in a one-column file, where an empty
      cell would be a blank line); ``\\n`` line endings; no byte-order mark.

``.npz``
    A NumPy archive (:func:`numpy.savez` or :func:`numpy.savez_compressed`), loaded with
    ``allow_pickle=False``.

    * ``frames`` (required): numeric (integer or floating point; not bool or complex),
      shape ``[N, M]``, or ``[N]`` for a single sensor.
    * ``t`` (optional): numeric, shape ``[N]``, timestamps in seconds.
    * ``sensor_names`` (optional): a string array of shape ``[M]``, e.g.
      ``np.array(names, dtype=str)``. Without it the sensors are named ``sensor_0``,
      ``sensor_1``, ...
    * Any other array in the archive is an error (it is usually a misspelt ``t``).
    * Written as: uncompressed :func:`numpy.savez` with ``frames`` (float64 ``[N, M]``),
      ``sensor_names``, and ``t`` when there are timestamps.

``.parquet``
    Read and written with pyarrow.

    * The column named ``t`` (optional) holds the timestamps in seconds. Every other
      column is one sensor, named by the column.
    * Every column must be numeric: integer or floating point (converted to float64), or
      an all-null column. Any other type is an error, including bool, string and Arrow
      timestamp/duration types (store ``t`` as float seconds). Nulls are read as ``NaN``.
    * Written as: float64 columns, ``t`` first when there are timestamps, then the
      sensors in order; a missing value is stored as a float ``NaN``, not a null.

Velocity commands and the LIDAR's beams
---------------------------------------
A robot's log may carry its velocity commands (its efference copy: the set-point in
effect at each frame, linear m/s forward and angular rad/s counter-clockwise, as
``geometry_msgs/msg/Twist`` carries them), read into ``SensorLog.commands`` [N, 2], and
the LIDAR's beams (``SensorLog.lidar`` = (angle_min, angle_max, range_max)): the
scan-change model of :mod:`chronoception.perception.scan_change` needs both.

* ``.csv`` and ``.parquet``: the two columns ``cmd_linear_m_s`` and ``cmd_angular_rad_s``
  (:data:`COMMAND_COLUMNS`; both or neither, finite in every frame) are the commands,
  not sensors. These formats do not keep the beams (give them on the command line).
* ``.npz``: an array ``commands`` [N, 2] and an array ``lidar`` [3].
* ROS 2 bags (:mod:`chronoception.io.rosbag`): ``geometry_msgs/msg/Twist`` on a command
  topic (``linear.x``, ``angular.z``; the last command received at or before each scan),
  and the beams from the LaserScan messages.

Rules for every format
----------------------
Checked by :func:`read_log` (a failure raises :class:`LogError`) and by :func:`write_log`
(a failure raises :class:`ValueError` before anything is written):

* at least one frame and at least one sensor column;
* sensor names are non-empty, unique and not ``t`` (reserved for the timestamps);
  :func:`write_log` also requires them to be printable, without leading or trailing
  whitespace, so that they survive every format;
* timestamps, when present, have one value per frame and are finite and strictly
  increasing;
* frame values are finite numbers or ``NaN`` (``inf``/``-inf`` are rejected: use ``NaN``
  for a missing value), and not every value is ``NaN``. A single sensor with no readings
  at all is allowed.

What :func:`write_log` writes, :func:`read_log` reads back unchanged: the same frames,
timestamps and names, bit for bit (any ``NaN`` reads back as ``NaN``).

Errors
------
Every problem reading a log (missing or unreadable file, corrupt or truncated content, a
value or shape that breaks the rules above) raises :class:`LogError`, a
:class:`ValueError`, whose message is one line ``<path>: <what is wrong>; <what is
expected>``, never a raw NumPy or pyarrow exception. :func:`write_log` raises
:class:`ValueError` for bad input and :class:`FileNotFoundError` if the target's
directory does not exist (directories are not created). It writes atomically (see
:mod:`chronoception.io.atomic`): if writing fails, an existing file is left untouched and
no partial or temporary file remains.

Other formats
-------------
ROS 2 bags of ``sensor_msgs/msg/LaserScan`` (a bag directory, or its ``.mcap`` or
``.db3`` file) are read by :mod:`chronoception.io.rosbag`, which importing
:mod:`chronoception.io` registers (read only: write them with
:func:`chronoception.io.rosbag.write_rosbag`). Any other extension raises ``LogError:
<path>: unsupported log format '.xyz' (expected .csv, .npz, .parquet, .mcap or .db3)``.
Further formats plug in through :func:`register_format`, and formats stored as a
directory through :func:`register_directory_format`.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chronoception.io.atomic import atomic_path

from ..arrays import FloatArray

__all__ = [
    "COMMAND_COLUMNS",
    "TIME_COLUMN",
    "LogError",
    "LogReader",
    "LogWriter",
    "SensorLog",
    "read_log",
    "register_directory_format",
    "register_format",
    "supported_formats",
    "write_log",
]

StrPath = str | os.PathLike[str]

#: Name of the timestamp column (CSV, Parquet) or array (NPZ).
TIME_COLUMN = "t"
#: Columns of the velocity commands (CSV, Parquet): linear m/s, angular rad/s.
COMMAND_COLUMNS = ("cmd_linear_m_s", "cmd_angular_rad_s")

_NPZ_FRAMES = "frames"
_NPZ_NAMES = "sensor_names"
_NPZ_COMMANDS = "commands"
_NPZ_LIDAR = "lidar"
_NPZ_KEYS = (_NPZ_FRAMES, TIME_COLUMN, _NPZ_NAMES, _NPZ_COMMANDS, _NPZ_LIDAR)
_UTF8_BOM = b"\xef\xbb\xbf"
_MISSING_HINT = "write an empty cell or nan for a missing value"


# --------------------------------------------------------------------------------------
# Errors and the log type
# --------------------------------------------------------------------------------------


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
    """

    frames: FloatArray
    timestamps: FloatArray | None
    sensor_names: tuple[str, ...]
    source: str = field(default="")
    commands: FloatArray | None = None
    lidar: tuple[float, float, float] | None = None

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
                    f"lidar is {lidar!r}; expected angle_max > angle_min and range_max > 0"
                )
            object.__setattr__(self, "lidar", lidar)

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
) -> SensorLog:
    try:
        return SensorLog(frames, timestamps, names, os.fspath(path), commands, lidar)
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
    )


def _default_names(n_sensors: int) -> tuple[str, ...]:
    return tuple(f"sensor_{j}" for j in range(n_sensors))


# --------------------------------------------------------------------------------------
# Format registry
# --------------------------------------------------------------------------------------

#: Reads the file at a path into a :class:`SensorLog`, raising :class:`LogError`.
LogReader = Callable[[Path], SensorLog]
#: Writes a (valid) :class:`SensorLog` to a path, which is a temporary file.
LogWriter = Callable[[Path, SensorLog], None]

_READERS: dict[str, LogReader] = {}
_WRITERS: dict[str, LogWriter] = {}
_WRITE_CHECKS: dict[str, Callable[[SensorLog], None]] = {}
_DIRECTORY_READERS: list[tuple[Callable[[Path], bool], LogReader]] = []


def _normalise_extension(extension: str) -> str:
    ext = extension.lower()
    if not ext.startswith(".") or len(ext) < 2 or "/" in ext or os.sep in ext:
        raise ValueError(f"file extension {extension!r} must look like '.mcap'")
    return ext


def register_format(
    extension: str,
    reader: LogReader,
    writer: LogWriter | None = None,
    *,
    replace: bool = False,
) -> None:
    """Make :func:`read_log` (and optionally :func:`write_log`) handle another extension.

    This is the hook for readers of further formats, e.g. a ``rosbag`` module calling
    ``register_format(".mcap", read_mcap)`` when it is imported.

    Parameters
    ----------
    extension : str
        File extension including the dot, e.g. ``".mcap"``; matched case-insensitively.
    reader : callable
        ``reader(path) -> SensorLog``. It is called only for an existing regular file and
        should raise :class:`LogError` for any problem with it. The :class:`SensorLog`
        it builds checks the common rules itself (wrap its :class:`ValueError` in a
        :class:`LogError`).
    writer : callable, optional
        ``writer(path, log) -> None`` writing a valid ``log`` to ``path``, which is a
        temporary file later renamed onto the target. Without it the format is
        read-only.
    replace : bool, default False
        Allow replacing an already registered extension.

    Raises
    ------
    ValueError
        If ``extension`` is malformed or already registered (and ``replace`` is false).
    """
    ext = _normalise_extension(extension)
    if ext in _READERS and not replace:
        raise ValueError(f"log format {ext!r} is already registered (pass replace=True)")
    _READERS[ext] = reader
    if writer is not None:
        _WRITERS[ext] = writer
    else:
        _WRITERS.pop(ext, None)
    _WRITE_CHECKS.pop(ext, None)


def register_directory_format(claims: Callable[[Path], bool], reader: LogReader) -> None:
    """Make :func:`read_log` read directories that ``claims`` recognises (e.g. ROS 2 bags).

    Parameters
    ----------
    claims : callable
        ``claims(path) -> bool`` for an existing directory: whether ``reader`` reads it
        (e.g. it holds a ``metadata.yaml``). It should be cheap and must not raise.
    reader : callable
        ``reader(path) -> SensorLog``, raising :class:`LogError` for any problem.

    Notes
    -----
    Directories are offered to the registered readers in registration order; one that no
    reader claims is handled by its extension as before (an error).
    """
    _DIRECTORY_READERS.append((claims, reader))


def supported_formats(*, writable: bool = False) -> tuple[str, ...]:
    """Registered extensions, in registration order.

    Parameters
    ----------
    writable : bool, default False
        Only the extensions :func:`write_log` can write.

    Returns
    -------
    tuple of str
        E.g. ``(".csv", ".npz", ".parquet")``.
    """
    return tuple(_WRITERS if writable else _READERS)


def _expected_formats(extensions: Sequence[str]) -> str:
    if len(extensions) <= 1:
        return "".join(extensions)
    return ", ".join(extensions[:-1]) + " or " + extensions[-1]


def _unsupported(path: Path, *, writable: bool) -> str:
    ext = path.suffix.lower()
    expected = _expected_formats(supported_formats(writable=writable))
    if not ext:
        return f"unsupported log format: no file extension (expected {expected})"
    return f"unsupported log format {ext!r} (expected {expected})"


# --------------------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------------------


def read_log(path: StrPath) -> SensorLog:
    """Read a sensor log; the format follows the extension (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        A ``.csv``, ``.npz`` or ``.parquet`` file (or a format added with
        :func:`register_format`).

    Returns
    -------
    SensorLog
        Frames as float64 ``[N, M]`` with NaN for missing values, timestamps (or
        ``None``), sensor names, and ``source`` set to ``path``.

    Raises
    ------
    LogError
        For an unsupported extension, a missing or unreadable file, corrupt content or a
        log that breaks the format's rules. The message is one line naming the file, what
        is wrong and what is expected.

    Examples
    --------
    >>> log = read_log("run1.csv")  # doctest: +SKIP
    >>> log.frames.shape, log.sensor_names[:2]  # doctest: +SKIP
    ((20000, 365), ('accel_x', 'accel_y'))
    """
    p = Path(path)
    directory_reader = None
    if p.is_dir():
        directory_reader = next((r for claims, r in _DIRECTORY_READERS if claims(p)), None)
    reader = directory_reader or _READERS.get(p.suffix.lower())
    if reader is None:
        raise LogError(p, _unsupported(p, writable=False))
    if not p.exists():
        raise LogError(p, "no such file; expected an existing log file")
    if p.is_dir() and directory_reader is None:
        raise LogError(p, "is a directory; expected a log file")
    try:
        return _commands_from_columns(p, reader(p))
    except OSError as exc:  # e.g. permission denied, I/O error
        raise LogError(p, f"cannot read the file ({exc.strerror or exc})") from exc


def write_log(
    path: StrPath,
    frames: ArrayLike,
    timestamps: ArrayLike | None = None,
    sensor_names: Sequence[str] | None = None,
    *,
    commands: ArrayLike | None = None,
    lidar: tuple[float, float, float] | None = None,
) -> None:
    """Write a sensor log atomically; the format follows the extension.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.csv``, ``.npz`` or ``.parquet`` file. Its directory must exist; an
        existing file is replaced.
    frames : array_like, shape (N, M) or (N,)
        Readings, one row per frame, NaN for missing; a 1-D array is one sensor.
    timestamps : array_like, shape (N,), optional
        Seconds, finite and strictly increasing. Omitted from the file when ``None``.
    sensor_names : sequence of str, length M, optional
        Defaults to ``sensor_0``, ``sensor_1``, ... Names must be non-empty, unique,
        printable, without leading or trailing whitespace, and not ``t`` or a
        command column.
    commands : array_like, shape (N, 2), optional
        The robot's velocity command at each frame (linear m/s, angular rad/s): the
        :data:`COMMAND_COLUMNS` of a ``.csv``/``.parquet`` file, array ``commands`` of an
        ``.npz``.
    lidar : (float, float, float), optional
        (angle_min, angle_max, range_max) of the LIDAR's beams; kept by ``.npz`` only
        (a ValueError for the other formats).

    Raises
    ------
    ValueError
        If the extension is not writable or the input breaks the rules of the module
        docstring (shapes, timestamps, names, infinite or all-NaN values). Raised before
        anything is written.
    FileNotFoundError
        If the directory of ``path`` does not exist.
    IsADirectoryError
        If ``path`` is a directory.

    Notes
    -----
    The file is written to a temporary file in the same directory and renamed onto
    ``path`` only when complete (:func:`chronoception.io.atomic.atomic_path`); if
    anything fails, ``path`` is left as it was and no temporary file remains.
    :func:`read_log` reads back exactly the same frames, timestamps and names.
    """
    p = Path(path)
    ext = p.suffix.lower()
    writer = _WRITERS.get(ext)
    if writer is None:
        raise ValueError(f"cannot write {os.fspath(p)}: {_unsupported(p, writable=True)}")
    log = _log_to_write(p, frames, timestamps, sensor_names)
    clash = [n for n in log.sensor_names if n in COMMAND_COLUMNS]
    if clash:
        raise ValueError(
            f"cannot write {os.fspath(p)}: sensor name {clash[0]!r} is reserved for the "
            "velocity commands; pass them as commands= and rename the sensor"
        )
    try:
        log = SensorLog(log.frames, log.timestamps, log.sensor_names, log.source, commands, lidar)  # type: ignore[arg-type]
    except (_InvalidLog, TypeError, ValueError) as exc:
        raise ValueError(f"cannot write {os.fspath(p)}: {exc}") from None
    if ext != ".npz":
        if log.lidar is not None:
            raise ValueError(
                f"cannot write {os.fspath(p)}: {ext} logs do not keep the LIDAR's beams "
                "(lidar=); write .npz or a ROS 2 bag"
            )
        if log.commands is not None:  # the command columns after the sensors
            log = SensorLog(
                np.hstack([log.frames, log.commands]),
                log.timestamps,
                (*log.sensor_names, *COMMAND_COLUMNS),
                log.source,
            )
    check = _WRITE_CHECKS.get(ext)
    if check is not None:
        check(log)
    with atomic_path(p) as tmp:
        writer(tmp, log)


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


# --------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _csv_header(path: Path, first_line: bytes) -> list[str]:
    """Column names from the raw first line of a CSV file."""
    if not first_line:
        raise LogError(path, "the file is empty; expected a header row such as t,sensor_a")
    if first_line.startswith(_UTF8_BOM):
        first_line = first_line[len(_UTF8_BOM) :]
    try:
        line = first_line.decode("utf-8")
    except UnicodeDecodeError:
        raise LogError(
            path, "line 1 is not UTF-8 text (a binary file?); expected a CSV text file"
        ) from None
    line = line.rstrip("\r\n")
    if not line.strip():
        raise LogError(path, "line 1 is empty; expected the header row, e.g. t,sensor_a")
    try:
        cells = next(csv.reader([line]))
    except csv.Error as exc:
        raise LogError(path, f"line 1 (header) is malformed CSV ({exc})") from None
    names = [cell.strip() for cell in cells]
    for k, name in enumerate(names, start=1):
        if not name:
            raise LogError(
                path, f"line 1 (header): column {k} has no name; every column needs a name"
            )
    if all(_is_number(name) for name in names):
        raise LogError(
            path,
            "line 1 holds numbers, not column names; the header row is required, "
            "e.g. t,sensor_a,sensor_b",
        )
    first: dict[str, int] = {}
    for k, name in enumerate(names, start=1):
        if name in first:
            raise LogError(
                path,
                f"line 1 (header): duplicate column name {name!r} (columns {first[name]} "
                f"and {k}); expected unique column names",
            )
        first[name] = k
    return names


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


def _csv_fast(
    stream: BinaryIO, names: list[str]
) -> tuple[FloatArray, FloatArray | None, tuple[str, ...]] | None:
    """Parse the body with pyarrow; ``None`` whenever anything is unusual.

    This only accelerates well-formed files: any parse failure, and (by the caller) any
    rule violation, sends the file to :func:`_csv_slow`, which defines the semantics and
    produces the precise error message.
    """
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.csv as pacsv

    columns = [f"c{j}" for j in range(len(names))]
    time_index = names.index(TIME_COLUMN) if TIME_COLUMN in names else -1
    try:
        table = pacsv.read_csv(
            stream,
            read_options=pacsv.ReadOptions(column_names=columns),
            parse_options=pacsv.ParseOptions(
                delimiter=",", quote_char='"', double_quote=True, ignore_empty_lines=True
            ),
            convert_options=pacsv.ConvertOptions(
                column_types=dict.fromkeys(columns, pa.float64()),
                null_values=["", "nan", "NaN"],
                strings_can_be_null=False,
            ),
        )
        if table.num_columns != len(names) or table.num_rows == 0:
            return None
        n_sensors = len(names) - (time_index >= 0)
        frames = np.empty((table.num_rows, n_sensors), dtype=np.float64)
        timestamps = None
        j = 0
        for k, column in enumerate(table.columns):
            values = pc.fill_null(column, math.nan).to_numpy(zero_copy_only=False)
            if k == time_index:
                timestamps = np.array(values, dtype=np.float64)
            else:
                frames[:, j] = values
                j += 1
    except Exception:  # any failure: the exact parser decides and explains
        return None
    sensor_names = tuple(name for k, name in enumerate(names) if k != time_index)
    return frames, timestamps, sensor_names


def _snippet(text: str, limit: int = 40) -> str:
    """``repr(text)``, shortened to about ``limit`` characters for messages."""
    return repr(text) if len(text) <= limit else repr(text[: limit - 3]) + "..."


def _csv_cell_error(path: Path, line: int, column: int, name: str, cell: str) -> LogError:
    where = f"line {line}, column {column} ({_snippet(name)})"
    value = cell.strip()
    try:
        number = float(value)
    except ValueError:
        return LogError(
            path,
            f"{where}: {_snippet(cell)} is not a number; expected a decimal number "
            f"({_MISSING_HINT})",
        )
    return LogError(
        path,
        f"{where}: {_snippet(cell)} is {number!r}; expected a finite number ({_MISSING_HINT})",
    )


def _csv_slow(path: Path, names: list[str]) -> SensorLog:
    """Exact, line-by-line CSV parser (the reference semantics of the format).

    Errors name the line on which the offending record starts (1-based, header = 1).
    """
    n_columns = len(names)
    rows: list[list[float]] = []
    lines: list[int] = []
    nan = math.nan
    end = 1  # the line on which the previous record (at first, the header) ended
    try:
        with path.open("rb") as raw:
            raw.readline()  # the header, already parsed
            reader = csv.reader(io.TextIOWrapper(raw, encoding="utf-8", newline=""))
            for row in reader:
                line, end = end + 1, reader.line_num + 1
                if not row:
                    continue
                if len(row) != n_columns:
                    raise LogError(
                        path,
                        f"line {line} has {len(row)} cells; expected {n_columns}, "
                        "one per header column",
                    )
                try:
                    values = [float(cell) if cell else nan for cell in row]
                except ValueError:
                    values = []
                    for j, cell in enumerate(row):
                        try:
                            values.append(float(cell) if cell.strip() else nan)
                        except ValueError:
                            raise _csv_cell_error(path, line, j + 1, names[j], cell) from None
                if any(map(math.isinf, values)):
                    j = next(j for j, value in enumerate(values) if math.isinf(value))
                    raise _csv_cell_error(path, line, j + 1, names[j], row[j])
                rows.append(values)
                lines.append(line)
    except UnicodeDecodeError:
        raise LogError(
            path, f"not UTF-8 text after line {end} (a binary file?); expected a CSV text file"
        ) from None
    except csv.Error as exc:
        raise LogError(path, f"line {end + 1} is malformed CSV ({exc})") from None
    if not rows:
        raise LogError(path, "no data rows after the header; expected at least one frame per line")
    table = np.array(rows, dtype=np.float64).reshape(len(rows), n_columns)
    frames, timestamps, sensor_names = _split_columns(names, table)
    try:
        _check_log(frames, timestamps, sensor_names, where=lambda i: f"line {lines[i]}")
    except _InvalidLog as exc:
        raise LogError(path, str(exc)) from None
    return _make_log(path, frames, timestamps, sensor_names)


def _read_csv(path: Path) -> SensorLog:
    with path.open("rb") as stream:
        names = _csv_header(path, stream.readline())
        parsed = _csv_fast(stream, names)
    if parsed is not None:
        try:
            return SensorLog(*parsed, source=os.fspath(path))
        except _InvalidLog:
            pass  # let the exact parser report it, with line numbers
    return _csv_slow(path, names)


def _check_csv_writable(log: SensorLog) -> None:
    if log.timestamps is None and all(_is_number(name) for name in log.sensor_names):
        raise ValueError(
            f"cannot write {log.source}: every sensor name is a number "
            f"({log.sensor_names[0]!r}, ...) and there is no {TIME_COLUMN!r} column, so the "
            "CSV header would read back as a data row; rename a sensor or add timestamps"
        )


def _write_csv(path: Path, log: SensorLog) -> None:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    header = io.StringIO()
    time_column = [TIME_COLUMN] if log.timestamps is not None else []
    csv.writer(header, lineterminator="\n").writerow([*time_column, *log.sensor_names])

    columns: list[Any] = []
    if log.timestamps is not None:
        columns.append(pa.array(log.timestamps, type=pa.float64()))
    for j in range(log.n_sensors):
        column = np.ascontiguousarray(log.frames[:, j])
        columns.append(pa.array(column, type=pa.float64(), mask=np.isnan(column)))
    table = pa.Table.from_arrays(columns, names=[f"c{j}" for j in range(len(columns))])
    # Arrow writes the shortest repr that round-trips, and a null (NaN) as an empty cell.
    options = pacsv.WriteOptions(include_header=False)
    with path.open("wb") as f:
        f.write(header.getvalue().encode("utf-8"))
        if len(columns) > 1:
            pacsv.write_csv(table, f, options)
        else:  # an empty cell would be a blank line, which is skipped on read: write ""
            body = io.BytesIO()
            pacsv.write_csv(table, body, options)
            body.seek(0)
            f.writelines(line if line != b"\n" else b'""\n' for line in body)


# --------------------------------------------------------------------------------------
# NPZ
# --------------------------------------------------------------------------------------


def _npz_numeric(path: Path, key: str, arr: NDArray[Any]) -> FloatArray:
    if arr.dtype.kind not in "iuf":
        raise LogError(
            path,
            f"array {key!r} has dtype {arr.dtype}; expected a numeric (integer or float) array",
        )
    return arr.astype(np.float64, copy=False)


def _npz_array(path: Path, archive: Any, key: str) -> NDArray[Any]:
    try:
        arr = archive[key]
    except ValueError as exc:
        if "pickle" not in str(exc).lower():
            raise LogError(
                path, f"array {key!r} is unreadable ({exc}); the file may be corrupt"
            ) from None
        if key == _NPZ_NAMES:
            kind = "a string array, np.array(names, dtype=str)"
        else:
            kind = "a numeric array"
        raise LogError(
            path,
            f"array {key!r} holds Python objects (loading them needs pickle, which is "
            f"disabled); expected {kind}",
        ) from None
    except Exception as exc:
        raise LogError(
            path, f"array {key!r} is unreadable ({exc}); the file may be truncated or corrupt"
        ) from None
    if not isinstance(arr, np.ndarray):  # pragma: no cover - np.load always gives arrays
        raise LogError(path, f"array {key!r} is not an array")
    return arr


def _read_npz(path: Path) -> SensorLog:
    with path.open("rb") as stream:  # OSError: reported by read_log as unreadable
        return _read_npz_stream(path, stream)


def _read_npz_stream(path: Path, stream: BinaryIO) -> SensorLog:
    expected = "expected a numpy.savez archive with an array 'frames'"
    try:
        archive = np.load(stream, allow_pickle=False)
    except Exception as exc:
        if "pickle" in str(exc).lower():  # np.load's verdict on unrecognised content
            reason = "neither a zip archive nor a .npy array"
        else:
            reason = " ".join(str(exc).split())
        raise LogError(
            path, f"not a readable .npz archive ({reason}); the file may be truncated or corrupt"
        ) from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise LogError(path, f"is a single .npy array, not an .npz archive; {expected}")
    with archive:
        keys = list(archive.files)
        unknown = [k for k in keys if k not in _NPZ_KEYS]
        if unknown:
            raise LogError(
                path,
                f"unexpected array {unknown[0]!r} in the archive; expected only "
                f"'frames', '{TIME_COLUMN}' (timestamps), 'sensor_names', 'commands' and "
                "'lidar'",
            )
        if _NPZ_FRAMES not in keys:
            found = ", ".join(repr(k) for k in keys) or "no arrays"
            raise LogError(path, f"no array 'frames' (found {found}); {expected}")
        frames = _npz_numeric(path, _NPZ_FRAMES, _npz_array(path, archive, _NPZ_FRAMES))
        timestamps = None
        if TIME_COLUMN in keys:
            timestamps = _npz_numeric(path, TIME_COLUMN, _npz_array(path, archive, TIME_COLUMN))
        raw_names = _npz_array(path, archive, _NPZ_NAMES) if _NPZ_NAMES in keys else None
        commands = None
        if _NPZ_COMMANDS in keys:
            commands = _npz_numeric(path, _NPZ_COMMANDS, _npz_array(path, archive, _NPZ_COMMANDS))
        lidar = None
        if _NPZ_LIDAR in keys:
            raw = _npz_numeric(path, _NPZ_LIDAR, _npz_array(path, archive, _NPZ_LIDAR))
            if raw.shape != (3,):
                raise LogError(
                    path,
                    f"array 'lidar' has shape {raw.shape}; expected [3] (angle_min, "
                    "angle_max, range_max)",
                )
            lidar = (float(raw[0]), float(raw[1]), float(raw[2]))
    if frames.ndim == 1:
        frames = frames.reshape(-1, 1)
    if frames.ndim != 2:
        raise LogError(
            path,
            f"array 'frames' has shape {frames.shape}; expected [N frames, M sensors] "
            "(or [N] for one sensor)",
        )
    if timestamps is not None and timestamps.ndim != 1:
        raise LogError(
            path, f"array 't' has shape {timestamps.shape}; expected [N] (one per frame)"
        )
    if raw_names is None:
        names = _default_names(frames.shape[1])
    else:
        if raw_names.dtype.kind != "U" or raw_names.ndim != 1:
            raise LogError(
                path,
                f"array 'sensor_names' has dtype {raw_names.dtype} and shape "
                f"{raw_names.shape}; expected a 1-D string array, np.array(names, dtype=str)",
            )
        names = tuple(str(name) for name in raw_names)
    return _make_log(path, frames, timestamps, names, commands, lidar)


def _write_npz(path: Path, log: SensorLog) -> None:
    arrays: dict[str, NDArray[Any]] = {
        _NPZ_FRAMES: log.frames,
        _NPZ_NAMES: np.array(log.sensor_names, dtype=str),
    }
    if log.timestamps is not None:
        arrays[TIME_COLUMN] = log.timestamps
    if log.commands is not None:
        arrays[_NPZ_COMMANDS] = log.commands
    if log.lidar is not None:
        arrays[_NPZ_LIDAR] = np.array(log.lidar, dtype=np.float64)
    with path.open("wb") as f:
        np.savez(f, allow_pickle=False, **arrays)


# --------------------------------------------------------------------------------------
# Parquet
# --------------------------------------------------------------------------------------


def _read_parquet(path: Path) -> SensorLog:
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    with path.open("rb") as source:  # OSError: reported by read_log as unreadable
        try:
            table = pq.ParquetFile(source).read()
        except Exception as exc:
            raise LogError(
                path,
                f"not a readable Parquet file ({' '.join(str(exc).split())}); the file may be "
                "truncated or corrupt",
            ) from None
    names = [str(name) for name in table.column_names]
    first: dict[str, int] = {}
    for k, name in enumerate(names, start=1):
        if name in first:
            raise LogError(
                path,
                f"duplicate column name {name!r} (columns {first[name]} and {k}); expected "
                "unique column names",
            )
        first[name] = k
    out = np.empty((table.num_rows, len(names)), dtype=np.float64)
    for j, (name, column) in enumerate(zip(names, table.columns, strict=True)):
        kind = column.type
        if not (pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_null(kind)):
            what = "timestamps in seconds" if name == TIME_COLUMN else "sensor readings"
            raise LogError(
                path,
                f"column {name!r} has type {kind}; expected a numeric column of {what} "
                "(integer or float; nulls are read as NaN)",
            )
        try:
            values = pc.fill_null(pc.cast(column, pa.float64(), safe=False), math.nan)
            out[:, j] = values.to_numpy(zero_copy_only=False)
        except Exception as exc:  # pragma: no cover - defensive: corrupt column data
            raise LogError(path, f"column {name!r} is unreadable ({exc})") from None
    frames, timestamps, sensor_names = _split_columns(names, out)
    return _make_log(path, frames, timestamps, sensor_names)


def _write_parquet(path: Path, log: SensorLog) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns: list[Any] = []
    names: list[str] = []
    if log.timestamps is not None:
        columns.append(pa.array(log.timestamps, type=pa.float64()))
        names.append(TIME_COLUMN)
    for j, name in enumerate(log.sensor_names):
        columns.append(pa.array(np.ascontiguousarray(log.frames[:, j]), type=pa.float64()))
        names.append(name)
    table = pa.Table.from_arrays(columns, names=names)
    with pa.OSFile(os.fspath(path), "wb") as sink:
        pq.write_table(table, sink)


register_format(".csv", _read_csv, _write_csv)
register_format(".npz", _read_npz, _write_npz)
register_format(".parquet", _read_parquet, _write_parquet)
_WRITE_CHECKS[".csv"] = _check_csv_writable

"""The format registry and the entry points: :func:`read_log` and :func:`write_log` pick
the reader or writer by the file's extension (or a directory reader that claims it)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ..atomic import atomic_path
from .log import (
    COMMAND_COLUMNS,
    LogError,
    SensorLog,
    StrPath,
    _commands_from_columns,
    _InvalidLog,
    _log_to_write,
)

__all__ = [
    "LogReader",
    "LogWriter",
    "read_log",
    "register_directory_format",
    "register_format",
    "supported_formats",
    "write_log",
]

#: Reads the file at a path into a :class:`SensorLog`, raising :class:`LogError`.
LogReader = Callable[[Path], SensorLog]
#: Writes a (valid) :class:`SensorLog` to a path, which is a temporary file.
LogWriter = Callable[[Path, SensorLog], None]

_READERS: dict[str, LogReader] = {}
_WRITERS: dict[str, LogWriter] = {}
_WRITE_CHECKS: dict[str, Callable[[SensorLog], None]] = {}
#: the formats that keep ``lidar`` and ``lidar_mount`` (a CSV has nowhere to put them)
_KEEP_LIDAR = (".npz", ".parquet")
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
    lidar_mount: tuple[float, float, float] | None = None,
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
        (angle_min, angle_max, range_max) of the LIDAR's beams; kept by ``.npz`` and
        ``.parquet`` (its schema metadata), a ValueError for ``.csv``.
    lidar_mount : (float, float, float), optional
        Where the LIDAR sits on the robot's base (x, y, yaw: metres forward, metres left,
        radians); kept as ``lidar`` is.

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
        log = SensorLog(
            log.frames,
            log.timestamps,
            log.sensor_names,
            log.source,
            commands,  # type: ignore[arg-type]
            lidar,
            lidar_mount,
        )
    except (_InvalidLog, TypeError, ValueError) as exc:
        raise ValueError(f"cannot write {os.fspath(p)}: {exc}") from None
    if ext not in _KEEP_LIDAR:
        given = [n for n, v in (("lidar", log.lidar), ("lidar_mount", log.lidar_mount)) if v]
        if given:
            raise ValueError(
                f"cannot write {os.fspath(p)}: {ext} logs do not keep the LIDAR's "
                f"{'beams' if given[0] == 'lidar' else 'mount'} ({given[0]}=); write .npz, "
                ".parquet or a ROS 2 bag"
            )
    if ext != ".npz" and log.commands is not None:  # the command columns after the sensors
        log = SensorLog(
            np.hstack([log.frames, log.commands]),
            log.timestamps,
            (*log.sensor_names, *COMMAND_COLUMNS),
            log.source,
            None,
            log.lidar,
            log.lidar_mount,
        )
    check = _WRITE_CHECKS.get(ext)
    if check is not None:
        check(log)
    with atomic_path(p) as tmp:
        writer(tmp, log)

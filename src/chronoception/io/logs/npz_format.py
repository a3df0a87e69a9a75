"""NPZ sensor logs: a numpy.savez archive of 'frames' and optional 't', 'sensor_names',
'commands', 'lidar' and 'lidar_mount' (no pickles)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from ...arrays import FloatArray
from .log import TIME_COLUMN, LogError, SensorLog, _default_names, _make_log

__all__ = ["read_npz", "write_npz"]

_NPZ_FRAMES = "frames"
_NPZ_NAMES = "sensor_names"
_NPZ_COMMANDS = "commands"
_NPZ_LIDAR = "lidar"
_NPZ_MOUNT = "lidar_mount"
_NPZ_KEYS = (_NPZ_FRAMES, TIME_COLUMN, _NPZ_NAMES, _NPZ_COMMANDS, _NPZ_LIDAR, _NPZ_MOUNT)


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


def read_npz(path: Path) -> SensorLog:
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
                f"'frames', '{TIME_COLUMN}' (timestamps), 'sensor_names', 'commands', "
                "'lidar' and 'lidar_mount'",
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
        lidar = _npz_triple(path, archive, _NPZ_LIDAR, "angle_min, angle_max, range_max")
        mount = _npz_triple(path, archive, _NPZ_MOUNT, "x, y, yaw of the LIDAR on the base")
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
    return _make_log(path, frames, timestamps, names, commands, lidar, mount)


def _npz_triple(
    path: Path, archive: Any, key: str, meaning: str
) -> tuple[float, float, float] | None:
    """Array ``key`` of three numbers (``meaning``), or None when the archive has none."""
    if key not in archive.files:
        return None
    raw = _npz_numeric(path, key, _npz_array(path, archive, key))
    if raw.shape != (3,):
        raise LogError(path, f"array {key!r} has shape {raw.shape}; expected [3] ({meaning})")
    return (float(raw[0]), float(raw[1]), float(raw[2]))


def write_npz(path: Path, log: SensorLog) -> None:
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
    if log.lidar_mount is not None:
        arrays[_NPZ_MOUNT] = np.array(log.lidar_mount, dtype=np.float64)
    with path.open("wb") as f:
        np.savez(f, allow_pickle=False, **arrays)

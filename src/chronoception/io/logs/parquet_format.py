"""Parquet sensor logs: one float column per sensor (and 't'), one row per frame; the
LIDAR's beams and mount, when known, in the schema's metadata (JSON lists of three
numbers under :data:`LIDAR_KEY` and :data:`MOUNT_KEY`)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .log import TIME_COLUMN, LogError, SensorLog, _check_unique_columns, _make_log, _split_columns

__all__ = ["LIDAR_KEY", "MOUNT_KEY", "read_parquet", "write_parquet"]

#: schema metadata key of (angle_min, angle_max, range_max), as ``SensorLog.lidar``
LIDAR_KEY = "chronoception.lidar"
#: schema metadata key of (x, y, yaw) of the LIDAR on the base, as ``SensorLog.lidar_mount``
MOUNT_KEY = "chronoception.lidar_mount"


def read_parquet(path: Path) -> SensorLog:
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
    _check_unique_columns(path, names)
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
    metadata = table.schema.metadata or {}
    lidar = _triple(path, metadata, LIDAR_KEY, "angle_min, angle_max, range_max")
    mount = _triple(path, metadata, MOUNT_KEY, "x, y, yaw of the LIDAR on the base")
    return _make_log(path, frames, timestamps, sensor_names, None, lidar, mount)


def _triple(
    path: Path, metadata: dict[bytes, bytes], key: str, meaning: str
) -> tuple[float, float, float] | None:
    """Three numbers stored as a JSON list under schema metadata ``key``, or None."""
    raw = metadata.get(key.encode())
    if raw is None:
        return None
    try:
        value = json.loads(raw)
    except ValueError:
        value = None
    if not (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        text = raw.decode(errors="replace")[:80]
        raise LogError(
            path,
            f"schema metadata {key!r} is {text!r}; expected a JSON list of 3 numbers ({meaning})",
        )
    return (float(value[0]), float(value[1]), float(value[2]))


def write_parquet(path: Path, log: SensorLog) -> None:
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
    metadata = {
        key: json.dumps(list(value))
        for key, value in ((LIDAR_KEY, log.lidar), (MOUNT_KEY, log.lidar_mount))
        if value is not None
    }
    if metadata:
        table = table.replace_schema_metadata(metadata)
    with pa.OSFile(os.fspath(path), "wb") as sink:
        pq.write_table(table, sink)

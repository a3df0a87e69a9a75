"""Parquet sensor logs: one float column per sensor (and 't'), one row per frame."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .log import TIME_COLUMN, LogError, SensorLog, _check_unique_columns, _make_log, _split_columns

__all__ = ["read_parquet", "write_parquet"]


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
    return _make_log(path, frames, timestamps, sensor_names)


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
    with pa.OSFile(os.fspath(path), "wb") as sink:
        pq.write_table(table, sink)

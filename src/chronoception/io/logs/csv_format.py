"""CSV sensor logs: a header row, one row per frame, empty cells or nan for missing."""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ...arrays import FloatArray
from .log import (
    TIME_COLUMN,
    LogError,
    SensorLog,
    _check_log,
    _check_unique_columns,
    _InvalidLog,
    _make_log,
    _split_columns,
)

__all__ = ["check_csv_writable", "read_csv", "write_csv"]

_UTF8_BOM = b"\xef\xbb\xbf"
_MISSING_HINT = "write an empty cell or nan for a missing value"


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
    _check_unique_columns(path, names, "line 1 (header): ")
    return names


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


def read_csv(path: Path) -> SensorLog:
    with path.open("rb") as stream:
        names = _csv_header(path, stream.readline())
        parsed = _csv_fast(stream, names)
    if parsed is not None:
        try:
            return SensorLog(*parsed, source=os.fspath(path))
        except _InvalidLog:
            pass  # let the exact parser report it, with line numbers
    return _csv_slow(path, names)


def check_csv_writable(log: SensorLog) -> None:
    if log.timestamps is None and all(_is_number(name) for name in log.sensor_names):
        raise ValueError(
            f"cannot write {log.source}: every sensor name is a number "
            f"({log.sensor_names[0]!r}, ...) and there is no {TIME_COLUMN!r} column, so the "
            "CSV header would read back as a data row; rename a sensor or add timestamps"
        )


def write_csv(path: Path, log: SensorLog) -> None:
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

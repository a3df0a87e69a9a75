"""Tests for chronoception.io: sensor logs on disk and atomic writes."""

from __future__ import annotations

import io
import os
import pickle
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from chronoception.io import (
    LogError,
    SensorLog,
    atomic_directory,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    read_log,
    register_format,
    supported_formats,
    write_log,
)
from chronoception.io.logs import csv_format, formats

FORMATS = [".csv", ".npz", ".parquet"]
EXPECTED = "(expected .csv, .npz, .parquet, .mcap or .db3)"


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def read_error(path: Path, *fragments: str) -> str:
    """Read ``path``, expecting a one-line LogError naming the file and ``fragments``."""
    with pytest.raises(LogError) as info:
        read_log(path)
    message = str(info.value)
    assert "\n" not in message and "\r" not in message
    assert message.startswith(f"{path}: "), message
    assert info.value.path == os.fspath(path)
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"
    return message


def write_bytes(directory: Path, name: str, data: bytes) -> Path:
    path = directory / name
    path.write_bytes(data)
    return path


def write_csv_text(directory: Path, text: str, name: str = "log.csv") -> Path:
    return write_bytes(directory, name, text.encode("utf-8"))


def write_npz(directory: Path, name: str = "log.npz", **arrays: Any) -> Path:
    path = directory / name
    with path.open("wb") as f:
        np.savez(f, **arrays)
    return path


def write_parquet(directory: Path, table: pa.Table, name: str = "log.parquet") -> Path:
    path = directory / name
    pq.write_table(table, path)
    return path


def same_floats(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shapes, NaN in the same places, every other value bit for bit (so -0.0 != 0.0)."""
    if a.shape != b.shape:
        return False
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    bits_a = a.view(np.uint64)[~nan_a]
    bits_b = b.view(np.uint64)[~nan_b]
    return bool(np.array_equal(nan_a, nan_b) and np.array_equal(bits_a, bits_b))


def files_in(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


# --------------------------------------------------------------------------------------
# round trips
# --------------------------------------------------------------------------------------

names_strategy = st.text(st.characters(exclude_categories=["Cs"]), min_size=1, max_size=6).filter(
    lambda s: s.isprintable() and s == s.strip() and s != "t"
)


@st.composite
def sensor_logs(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray | None, list[str]]:
    n = draw(st.integers(1, 12))
    m = draw(st.integers(1, 5))
    values = st.floats(allow_nan=True, allow_infinity=False, width=64)
    frames = draw(hnp.arrays(np.float64, (n, m), elements=values))
    assume(not np.isnan(frames).all())
    timestamps = None
    if draw(st.booleans()):
        t = draw(
            st.lists(
                st.floats(-1e12, 1e12, allow_nan=False, allow_infinity=False),
                min_size=n,
                max_size=n,
                unique=True,
            )
        )
        timestamps = np.array(sorted(t), dtype=np.float64)
    names = draw(st.lists(names_strategy, min_size=m, max_size=m, unique=True))
    return frames, timestamps, names


@pytest.mark.parametrize("ext", FORMATS)
@settings(
    max_examples=75, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(log=sensor_logs())
def test_round_trip_is_exact(
    tmp_path: Path, ext: str, log: tuple[np.ndarray, np.ndarray | None, list[str]]
) -> None:
    frames, timestamps, names = log
    if ext == ".csv" and timestamps is None:
        assume(not all(csv_format._is_number(name) for name in names))
    path = tmp_path / f"log{ext}"
    write_log(path, frames, timestamps, names)
    back = read_log(path)
    assert same_floats(back.frames, frames)
    if timestamps is None:
        assert back.timestamps is None
    else:
        assert back.timestamps is not None
        assert same_floats(back.timestamps, timestamps)
    assert back.sensor_names == tuple(names)
    assert back.source == str(path)
    assert back.frames.dtype == np.float64
    assert files_in(tmp_path) == [path.name]  # no temporary files left behind


@pytest.mark.parametrize("ext", FORMATS)
def test_round_trip_defaults_and_special_values(tmp_path: Path, ext: str) -> None:
    frames = np.array(
        [
            [0.0, -0.0, np.nan],
            [5e-324, -1.7976931348623157e308, 0.1],
            [np.nan, np.nan, 1e-7],
            [123456789012345678.0, 2.2250738585072014e-308, 1 / 3],
        ]
    )
    path = tmp_path / f"log{ext}"
    write_log(path, frames)
    back = read_log(path)
    assert same_floats(back.frames, frames)
    assert back.timestamps is None
    assert back.sensor_names == ("sensor_0", "sensor_1", "sensor_2")
    assert (back.n_frames, back.n_sensors) == (4, 3)


@pytest.mark.parametrize("ext", FORMATS)
def test_one_dimensional_frames_are_one_sensor(tmp_path: Path, ext: str) -> None:
    path = tmp_path / f"log{ext}"
    write_log(path, [1.0, np.nan, 3.0], timestamps=[0.0, 0.5, 1.0], sensor_names=["x"])
    back = read_log(path)
    assert back.frames.shape == (3, 1)
    assert same_floats(back.frames[:, 0], np.array([1.0, np.nan, 3.0]))


def test_csv_one_column_missing_value_is_not_a_blank_line(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    write_log(path, [1.0, np.nan, np.nan, 4.0], sensor_names=["x"])
    assert path.read_text() == 'x\n1\n""\n""\n4\n'
    assert same_floats(read_log(path).frames[:, 0], np.array([1.0, np.nan, np.nan, 4.0]))


def test_csv_written_layout(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    write_log(path, [[0.1, np.nan], [2.0, -3.5]], [0.0, 0.25], ["a,b", 'q"uote'])
    assert path.read_bytes() == b't,"a,b","q""uote"\n0,0.1,\n0.25,2,-3.5\n'


def test_extension_is_case_insensitive(tmp_path: Path) -> None:
    for ext in (".CSV", ".Npz", ".PARQUET"):
        path = tmp_path / f"log{ext}"
        write_log(path, [[1.0, 2.0]], [3.0], ["a", "b"])
        back = read_log(path)
        assert back.frames.tolist() == [[1.0, 2.0]]


# --------------------------------------------------------------------------------------
# CSV reading
# --------------------------------------------------------------------------------------


def test_csv_accepts_the_documented_conveniences(tmp_path: Path) -> None:
    text = (
        '\ufeff a , t ,"b,c"\r\n'  # BOM, spaces around names, quoted name, CRLF
        "1, 0.5 ,2\r\n"
        "\r\n"  # blank line: skipped
        ",1.5,nan\r\n"
        "NaN,2.5, 3e2 \r\n"
        '-NAN,3.5,"4"\r\n'
    )
    log = read_log(write_csv_text(tmp_path, text))
    assert log.sensor_names == ("a", "b,c")
    assert log.timestamps is not None
    assert log.timestamps.tolist() == [0.5, 1.5, 2.5, 3.5]
    assert same_floats(
        log.frames, np.array([[1.0, 2.0], [np.nan, np.nan], [np.nan, 300.0], [np.nan, 4.0]])
    )


def test_csv_without_t_has_no_timestamps(tmp_path: Path) -> None:
    log = read_log(write_csv_text(tmp_path, "x,y\n1,2\n3,4\n"))
    assert log.timestamps is None
    assert log.frames.tolist() == [[1.0, 2.0], [3.0, 4.0]]


def test_csv_whitespace_only_cells_are_missing(tmp_path: Path) -> None:
    log = read_log(write_csv_text(tmp_path, "t,a,b\n0,  ,1\n1,2,\t\n"))
    assert same_floats(log.frames, np.array([[np.nan, 1.0], [2.0, np.nan]]))


def test_csv_an_all_missing_sensor_is_allowed(tmp_path: Path) -> None:
    log = read_log(write_csv_text(tmp_path, "t,a,b\n0,,1\n1,,2\n"))
    assert np.isnan(log.frames[:, 0]).all()


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("", ["the file is empty", "expected a header row"]),
        ("\n1,2\n", ["line 1 is empty", "header"]),
        ("t,a\n", ["no data rows after the header", "expected at least one frame"]),
        ("t,a\n\n\n", ["no data rows after the header"]),
        ("t\n0\n1\n", ["no sensor columns", "besides 't'"]),
        (
            "t,a,b\n0,1,2\n1,abc,3\n",
            ["line 3, column 2 ('a')", "'abc' is not a number", "expected a decimal number"],
        ),
        ("t,a\n0,1\n1,1.5.2\n", ["line 3, column 2", "'1.5.2' is not a number"]),
        ("a,t\n1,0\n2,x\n", ["line 3, column 2 ('t')", "'x' is not a number"]),
        ("t,a\n0,inf\n", ["line 2, column 2 ('a')", "'inf' is inf", "finite", "nan"]),
        ("t,a\n0,1\n1,-Infinity\n", ["line 3, column 2", "is -inf", "missing value"]),
        ("t,a\n0,1e400\n", ["line 2", "'1e400' is inf", "expected a finite number"]),
        ("t,a\n0,1,2\n", ["line 2 has 3 cells; expected 2, one per header column"]),
        ("t,a,b\n0,1,2\n1,2\n", ["line 3 has 2 cells; expected 3"]),
        ("t,a,a\n0,1,2\n", ["duplicate column name 'a' (columns 2 and 3)", "unique"]),
        ("t,a,t\n0,1,2\n", ["duplicate column name 't'"]),
        ("t,,b\n0,1,2\n", ["column 2 has no name", "every column needs a name"]),
        ("1,2\n3,4\n", ["holds numbers, not column names", "header row is required"]),
        ("t,a\n0,1\n,2\n", ["timestamp at line 3 is nan", "expected finite timestamps"]),
        (
            "t,a\n0,1\n2,1\n\n1,1\n",
            ["not strictly increasing", "t=1.0 at line 5 follows t=2.0 at line 3"],
        ),
        ("t,a\n0,1\n0,1\n", ["not strictly increasing", "t=0.0 at line 3"]),
        ("t,a,b\n0,,nan\n1,NaN,\n", ["every frame value is missing (NaN)"]),
        ('t,a\n0,"1\n1,2\n', ["line 2, column 2 ('a')", "'1\\n1,2\\n' is not a number"]),
    ],
)
def test_csv_errors(tmp_path: Path, text: str, fragments: list[str]) -> None:
    read_error(write_csv_text(tmp_path, text), *fragments)


def test_csv_binary_garbage(tmp_path: Path) -> None:
    png = b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8
    read_error(write_bytes(tmp_path, "png.csv", png), "line 1 is not UTF-8", "CSV text file")
    rng = np.random.default_rng(0)
    for k in range(20):
        garbage = rng.integers(0, 256, size=2000, dtype=np.uint8).tobytes()
        read_error(write_bytes(tmp_path, f"g{k}.csv", garbage), "expected")
    read_error(write_bytes(tmp_path, "nul.csv", b"t,a\n0,1\x00\n"), "line 2", "not a number")


def test_csv_invalid_utf8_after_the_header(tmp_path: Path) -> None:
    path = write_bytes(tmp_path, "log.csv", b"t,a\n0,1\n1,\xff\xfe\n")
    read_error(path, "not UTF-8 text", "expected a CSV text file")


def test_csv_bad_line_numbers_count_quoted_line_breaks(tmp_path: Path) -> None:
    # a quoted cell spanning two lines counts both lines; errors name a record's first line
    text = 't,a\n0,1\n1,"2\n3"\n\n2,x\n'
    read_error(write_csv_text(tmp_path, text), "line 3, column 2 ('a'): '2\\n3' is not a number")
    text = "t,a\n0,1\n\n\r\n1,2\n2,x\n"
    read_error(write_csv_text(tmp_path, text), "line 6, column 2 ('a'): 'x'")


@st.composite
def csv_texts(draw: st.DrawFn) -> str:
    cell = st.one_of(
        st.floats(allow_nan=False, allow_infinity=False).map(repr),
        st.floats(-1e6, 1e6).map(lambda v: f"{v:.3e}"),
        st.integers(-(10**20), 10**20).map(str),
        st.sampled_from(["", " ", "nan", "NaN", "-nan", "NAN", " 1.5 ", '"2"', "inf", "x", "1,"]),
    )
    n_columns = draw(st.integers(1, 4))
    header = ",".join(draw(st.permutations(["t", "a", "b", "c"]))[:n_columns])
    rows = draw(st.lists(st.lists(cell, min_size=n_columns, max_size=n_columns), max_size=6))
    return header + "\n" + "".join(",".join(row) + "\n" for row in rows)


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=csv_texts())
def test_csv_fast_path_agrees_with_exact_parser(tmp_path: Path, text: str) -> None:
    """pyarrow only accelerates: its results must equal those of the exact parser."""
    path = write_csv_text(tmp_path, text)
    names = csv_format._csv_header(path, text.encode().split(b"\n")[0] + b"\n")
    try:
        exact: SensorLog | str = csv_format._csv_slow(path, names)
    except LogError as exc:
        exact = str(exc)
    try:
        fast: SensorLog | str = read_log(path)
    except LogError as exc:
        fast = str(exc)
    if isinstance(exact, str) or isinstance(fast, str):
        assert fast == exact
    else:
        assert same_floats(fast.frames, exact.frames)
        assert fast.sensor_names == exact.sensor_names
        assert (fast.timestamps is None) == (exact.timestamps is None)
        if fast.timestamps is not None and exact.timestamps is not None:
            assert same_floats(fast.timestamps, exact.timestamps)


def test_csv_larger_file_fast_and_exact_parsers_agree(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    frames = rng.normal(size=(2000, 365)) * 10.0 ** rng.integers(-5, 5, size=(2000, 365))
    frames[rng.random(frames.shape) < 0.2] = np.nan
    timestamps = np.cumsum(rng.random(2000) + 1e-3)
    path = tmp_path / "big.csv"
    write_log(path, frames, timestamps)
    log = read_log(path)
    assert same_floats(log.frames, frames)
    assert log.timestamps is not None and same_floats(log.timestamps, timestamps)
    exact = csv_format._csv_slow(path, ["t", *log.sensor_names])
    assert same_floats(exact.frames, frames)


# --------------------------------------------------------------------------------------
# NPZ reading
# --------------------------------------------------------------------------------------


def test_npz_accepts_compressed_integer_and_one_dimensional(tmp_path: Path) -> None:
    path = tmp_path / "log.npz"
    with path.open("wb") as f:
        np.savez_compressed(f, frames=np.array([3, 4, 5], dtype=np.int32), t=np.array([1, 2, 3]))
    log = read_log(path)
    assert log.frames.dtype == np.float64
    assert log.frames.tolist() == [[3.0], [4.0], [5.0]]
    assert log.timestamps is not None and log.timestamps.tolist() == [1.0, 2.0, 3.0]
    assert log.sensor_names == ("sensor_0",)


def test_npz_truncated(tmp_path: Path) -> None:
    path = tmp_path / "log.npz"
    write_log(path, np.ones((50, 4)), np.arange(50.0))
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 10, 30):
        path.write_bytes(data[:cut])
        read_error(path, "not a readable .npz archive", "truncated or corrupt")


def test_npz_corrupt_member(tmp_path: Path) -> None:
    path = tmp_path / "log.npz"
    write_log(path, np.ones((50, 4)))
    data = bytearray(path.read_bytes())
    data[100:200] = b"\xff" * 100  # inside the 'frames' member, central directory intact
    path.write_bytes(bytes(data))
    read_error(path, "'frames'")


@pytest.mark.parametrize(
    ("content", "fragments"),
    [
        (b"", ["not a readable .npz archive"]),
        (b"hello, world\n", ["neither a zip archive nor a .npy array", "corrupt"]),
        (b"PK\x03\x04" + b"\x00" * 40, ["not a readable .npz archive"]),
    ],
)
def test_npz_garbage(tmp_path: Path, content: bytes, fragments: list[str]) -> None:
    read_error(write_bytes(tmp_path, "log.npz", content), *fragments)


def test_npz_holding_a_single_npy_array(tmp_path: Path) -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.ones((3, 2)))
    path = write_bytes(tmp_path, "log.npz", buffer.getvalue())
    read_error(path, "single .npy array, not an .npz archive", "'frames'")


@pytest.mark.parametrize(
    ("arrays", "fragments"),
    [
        ({"t": np.arange(3.0)}, ["no array 'frames' (found 't')", "numpy.savez"]),
        (
            {"frames": np.ones((3, 2)), "timestamps": np.arange(3.0)},
            [
                "unexpected array 'timestamps'",
                "'frames', 't' (timestamps), 'sensor_names', 'commands', 'lidar' and 'lidar_mount'",
            ],
        ),
        ({"frames": np.ones((2, 2, 2))}, ["'frames' has shape (2, 2, 2)", "[N frames, M"]),
        ({"frames": np.float64(3.0)}, ["'frames' has shape ()"]),
        ({"frames": np.ones((3, 2), dtype=bool)}, ["'frames' has dtype bool", "numeric"]),
        ({"frames": np.array([["a", "b"]])}, ["'frames' has dtype <U1", "numeric"]),
        ({"frames": np.ones((2, 2), dtype=complex)}, ["dtype complex128"]),
        (
            {"frames": np.array([1.0, "x"], dtype=object)},
            ["'frames' holds Python objects", "pickle", "numeric array"],
        ),
        (
            {"frames": np.ones((3, 1)), "sensor_names": np.array(["a"], dtype=object)},
            ["'sensor_names' holds Python objects", "np.array(names, dtype=str)"],
        ),
        (
            {"frames": np.ones((3, 2)), "sensor_names": np.array([1, 2])},
            ["'sensor_names' has dtype int64", "1-D string array"],
        ),
        (
            {"frames": np.ones((3, 2)), "t": np.arange(4.0)},
            ["timestamps have shape (4,) for 3 frames", "one timestamp per frame"],
        ),
        ({"frames": np.ones((3, 2)), "t": np.ones((3, 1))}, ["array 't' has shape (3, 1)"]),
        ({"frames": np.ones((3, 2)), "t": np.array(["a", "b", "c"])}, ["'t' has dtype <U1"]),
        (
            {"frames": np.ones((3, 2)), "sensor_names": np.array(["a"])},
            ["1 sensor names for 2 sensor columns"],
        ),
        (
            {"frames": np.ones((3, 2)), "sensor_names": np.array(["a", "a"])},
            ["duplicate sensor name 'a'"],
        ),
        (
            {"frames": np.ones((3, 2)), "sensor_names": np.array(["a", "t"])},
            ["named 't', which is reserved for the timestamps"],
        ),
        (
            {"frames": np.ones((3, 2)), "sensor_names": np.array(["a", ""])},
            ["sensor 1 has an empty name"],
        ),
        ({"frames": np.ones((0, 3))}, ["no frames (0 rows)"]),
        ({"frames": np.ones((3, 0))}, ["no sensor columns"]),
        ({"frames": np.array([[1.0, -np.inf]])}, ["sensor 'sensor_1' is -inf at frame 0"]),
        ({"frames": np.full((2, 2), np.nan)}, ["every frame value is missing"]),
        (
            {"frames": np.ones((3, 1)), "t": np.array([0.0, np.inf, 2.0])},
            ["timestamp at frame 1 is inf"],
        ),
        (
            {"frames": np.ones((3, 1)), "t": np.array([0.0, 2.0, 1.0])},
            ["not strictly increasing: t=1.0 at frame 2 follows t=2.0 at frame 1"],
        ),
    ],
)
def test_npz_errors(tmp_path: Path, arrays: dict[str, Any], fragments: list[str]) -> None:
    read_error(write_npz(tmp_path, **arrays), *fragments)


# --------------------------------------------------------------------------------------
# Parquet reading
# --------------------------------------------------------------------------------------


def test_parquet_nulls_are_nan_and_integers_are_converted(tmp_path: Path) -> None:
    table = pa.table(
        {
            "a": pa.array([1.0, None, 3.0]),
            "t": pa.array([0, 1, 2], type=pa.int64()),
            "b": pa.array([None, 5, 6], type=pa.int16()),
            "c": pa.array([None, None, None]),  # an all-null column (type null)
            "d": pa.array([1.5, 2.5, 3.5], type=pa.float32()),
        }
    )
    log = read_log(write_parquet(tmp_path, table))
    assert log.sensor_names == ("a", "b", "c", "d")
    assert log.timestamps is not None and log.timestamps.tolist() == [0.0, 1.0, 2.0]
    expected = [[1, np.nan, np.nan, 1.5], [np.nan, 5, np.nan, 2.5], [3, 6, np.nan, 3.5]]
    assert same_floats(log.frames, np.array(expected, dtype=np.float64))


def test_parquet_with_several_row_groups(tmp_path: Path) -> None:
    table = pa.table({"t": np.arange(1000.0), "a": np.sin(np.arange(1000.0))})
    path = tmp_path / "log.parquet"
    pq.write_table(table, path, row_group_size=64)
    log = read_log(path)
    assert same_floats(log.frames[:, 0], np.sin(np.arange(1000.0)))


def test_parquet_truncated_and_garbage(tmp_path: Path) -> None:
    path = tmp_path / "log.parquet"
    write_log(path, np.ones((100, 3)), np.arange(100.0))
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 3, 4):
        path.write_bytes(data[:cut])
        read_error(path, "not a readable Parquet file", "truncated or corrupt")
    path.write_bytes(b"PAR1" + b"\x00" * 64 + b"PAR1")
    read_error(path, "not a readable Parquet file")
    path.write_bytes(b"")
    read_error(path, "not a readable Parquet file")


@pytest.mark.parametrize(
    ("table", "fragments"),
    [
        (
            pa.table({"t": [0.0, 1.0], "a": [1.0, 2.0], "b": ["x", "y"]}),
            ["column 'b' has type string", "numeric column of sensor readings", "NaN"],
        ),
        (pa.table({"a": [True, False]}), ["column 'a' has type bool", "numeric"]),
        (
            pa.table({"t": pa.array([0, 1], type=pa.timestamp("ns")), "a": [1.0, 2.0]}),
            ["column 't' has type timestamp[ns]", "timestamps in seconds"],
        ),
        (pa.table({"a": pa.array([[1.0], [2.0]])}), ["column 'a' has type list<"]),
        (
            pa.Table.from_arrays([pa.array([1.0]), pa.array([2.0])], names=["a", "a"]),
            ["duplicate column name 'a' (columns 1 and 2)"],
        ),
        (
            pa.table({"t": pa.array([], pa.float64()), "a": pa.array([], pa.float64())}),
            ["no frames"],
        ),
        (pa.table({"t": [0.0, 1.0]}), ["no sensor columns"]),
        (pa.table({"t": [0.0, None], "a": [1.0, 2.0]}), ["timestamp at frame 1 is nan"]),
        (pa.table({"t": [1.0, 0.0], "a": [1.0, 2.0]}), ["not strictly increasing"]),
        (pa.table({"a": [1.0, float("inf")]}), ["sensor 'a' is inf at frame 1"]),
        (
            pa.table({"a": [None, float("nan")]}, schema=pa.schema([("a", pa.float64())])),
            ["every frame value is missing"],
        ),
        (pa.table({"": [1.0]}), ["sensor 0 has an empty name"]),
    ],
)
def test_parquet_errors(tmp_path: Path, table: pa.Table, fragments: list[str]) -> None:
    read_error(write_parquet(tmp_path, table), *fragments)


# --------------------------------------------------------------------------------------
# errors common to all formats
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("ext", FORMATS)
def test_missing_file(tmp_path: Path, ext: str) -> None:
    read_error(tmp_path / f"nope{ext}", "no such file")


@pytest.mark.parametrize("ext", FORMATS)
def test_directory_instead_of_file(tmp_path: Path, ext: str) -> None:
    path = tmp_path / f"dir{ext}"
    path.mkdir()
    read_error(path, "is a directory; expected a log file")


@pytest.mark.parametrize("ext", FORMATS)
def test_unreadable_file(tmp_path: Path, ext: str, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / f"log{ext}"
    write_log(path, np.ones((2, 2)))

    def denied(*args: object, **kwargs: object) -> Any:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "open", denied)
    read_error(path, "cannot read the file (Permission denied)")


@pytest.mark.parametrize("name", ["log.txt", "log.TXT", "log.csv.gz", "log.bag"])
def test_unsupported_extension(tmp_path: Path, name: str) -> None:
    path = write_bytes(tmp_path, name, b"t,a\n0,1\n")
    ext = Path(name).suffix.lower()
    message = read_error(path)
    assert message == f"{path}: unsupported log format '{ext}' {EXPECTED}"


def test_no_extension(tmp_path: Path) -> None:
    path = write_bytes(tmp_path, "log", b"t,a\n0,1\n")
    read_error(path, "no file extension", EXPECTED)


def test_log_error_is_a_value_error_and_pickles() -> None:
    error = LogError("a/b.csv", "line 3 is\nbad; expected good")
    assert isinstance(error, ValueError)
    assert str(error) == "a/b.csv: line 3 is bad; expected good"
    clone = pickle.loads(pickle.dumps(error))
    assert (clone.path, clone.reason, str(clone)) == (error.path, error.reason, str(error))


# --------------------------------------------------------------------------------------
# SensorLog and the format registry
# --------------------------------------------------------------------------------------


def test_sensor_log_checks_and_coerces() -> None:
    log = SensorLog(np.array([[1, 2]]), None, ["a", "b"])  # type: ignore[arg-type]
    assert log.frames.dtype == np.float64
    assert log.sensor_names == ("a", "b")
    assert log == log and log != SensorLog(log.frames, None, ("a", "b"))
    with pytest.raises(ValueError, match="2 sensor names for 3 sensor columns"):
        SensorLog(np.ones((1, 3)), None, ("a", "b"))
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        SensorLog(np.ones(3), None, ("a",))
    with pytest.raises(ValueError, match="not strictly increasing"):
        SensorLog(np.ones((2, 1)), np.array([1.0, 1.0]), ("a",))
    with pytest.raises(ValueError, match="not a string"):
        SensorLog(np.ones((1, 1)), None, (3,))  # type: ignore[arg-type]


def test_register_format_hook(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(formats, "_READERS", dict(formats._READERS))
    monkeypatch.setattr(formats, "_WRITERS", dict(formats._WRITERS))

    def read_fake(path: Path) -> SensorLog:
        return SensorLog(np.array([[float(len(path.read_bytes()))]]), None, ("n",), str(path))

    register_format(".XYZ", read_fake)
    assert supported_formats() == (".csv", ".npz", ".parquet", ".mcap", ".db3", ".xyz")
    assert supported_formats(writable=True) == (".csv", ".npz", ".parquet")
    path = write_bytes(tmp_path, "log.xyz", b"12345")
    assert read_log(path).frames.tolist() == [[5.0]]
    read_error(tmp_path / "x.abc", "(expected .csv, .npz, .parquet, .mcap, .db3 or .xyz)")
    with pytest.raises(ValueError, match="already registered"):
        register_format(".xyz", read_fake)
    with pytest.raises(ValueError, match="already registered"):
        register_format(".mcap", read_fake)
    register_format(".xyz", read_fake, replace=True)
    with pytest.raises(ValueError, match=r"unsupported log format '\.xyz'"):
        write_log(tmp_path / "out.xyz", np.ones((1, 1)))
    with pytest.raises(ValueError, match="must look like"):
        register_format("xyz", read_fake)


# --------------------------------------------------------------------------------------
# write_log input validation: ValueError, nothing written
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"frames": np.ones((2, 2, 2))}, "frames have shape (2, 2, 2)"),
        ({"frames": np.ones((0, 2))}, "no frames"),
        ({"frames": np.ones((2, 0))}, "no sensor columns"),
        ({"frames": [["a", "b"]]}, "frames and timestamps must be numeric"),
        ({"frames": np.ones((2, 2)), "timestamps": [0.0]}, "timestamps have shape (1,)"),
        ({"frames": np.ones((2, 2)), "timestamps": [1.0, 0.0]}, "not strictly increasing"),
        ({"frames": np.ones((2, 2)), "timestamps": [0.0, np.nan]}, "frame 1 is nan"),
        ({"frames": np.ones((2, 2)), "sensor_names": ["a"]}, "1 sensor names for 2"),
        ({"frames": np.ones((2, 2)), "sensor_names": ["a", "a"]}, "duplicate sensor name"),
        ({"frames": np.ones((2, 2)), "sensor_names": ["a", "t"]}, "reserved"),
        ({"frames": np.ones((2, 2)), "sensor_names": ["a", " b"]}, "whitespace"),
        ({"frames": np.ones((2, 2)), "sensor_names": ["a", "b\n"]}, "unprintable"),
        ({"frames": np.ones((2, 2)), "sensor_names": ["a", "b\x00"]}, "unprintable"),
        ({"frames": np.ones((2, 2)), "sensor_names": "ab"}, "not one string"),
        ({"frames": [[1.0, np.inf]]}, "is inf at frame 0"),
        ({"frames": [[np.nan, np.nan]]}, "every frame value is missing"),
    ],
)
@pytest.mark.parametrize("ext", FORMATS)
def test_write_rejects_bad_input_before_writing(
    tmp_path: Path, ext: str, kwargs: dict[str, Any], fragment: str
) -> None:
    path = tmp_path / f"log{ext}"
    with pytest.raises(ValueError) as info:
        write_log(path, **kwargs)
    assert str(info.value).startswith(f"cannot write {path}: ")
    assert fragment in str(info.value)
    assert files_in(tmp_path) == []


def test_register_directory_format_hook(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(formats, "_DIRECTORY_READERS", list(formats._DIRECTORY_READERS))

    def read_fake(path: Path) -> SensorLog:
        return SensorLog(np.array([[float(len(list(path.iterdir())))]]), None, ("n",), str(path))

    formats.register_directory_format(lambda p: (p / "marker").exists(), read_fake)
    claimed = tmp_path / "claimed"
    claimed.mkdir()
    (claimed / "marker").write_text("")
    assert read_log(claimed).frames.tolist() == [[1.0]]
    (tmp_path / "plain").mkdir()
    read_error(tmp_path / "plain", "no file extension")
    (tmp_path / "plain.csv").mkdir()
    read_error(tmp_path / "plain.csv", "is a directory; expected a log file")


def test_write_unsupported_extension(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unsupported log format '\.db3' \(expected"):
        write_log(tmp_path / "log.db3", np.ones((2, 2)))
    assert files_in(tmp_path) == []


def test_write_csv_rejects_a_header_that_would_read_as_data(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="would read back as a data row"):
        write_log(tmp_path / "log.csv", np.ones((2, 2)), sensor_names=["1", "2.5"])
    assert files_in(tmp_path) == []
    write_log(tmp_path / "log.csv", np.ones((2, 2)), [0.0, 1.0], ["1", "2.5"])  # t: fine
    write_log(tmp_path / "log.npz", np.ones((2, 2)), sensor_names=["1", "2.5"])  # not CSV
    assert read_log(tmp_path / "log.csv").sensor_names == ("1", "2.5")


def test_write_needs_an_existing_directory(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_log(tmp_path / "missing" / "log.csv", np.ones((2, 2)))
    assert files_in(tmp_path) == []
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(IsADirectoryError, match="is a directory"):
        write_log(tmp_path / "dir.csv", np.ones((2, 2)))
    assert files_in(tmp_path) == ["dir.csv"]


# --------------------------------------------------------------------------------------
# atomicity
# --------------------------------------------------------------------------------------


def test_atomic_path_success(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.exists() and tmp != target
        assert not target.exists()
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    assert files_in(tmp_path) == ["out.bin"]


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
@pytest.mark.parametrize("existing", [True, False])
def test_atomic_path_failure_leaves_nothing(
    tmp_path: Path, error: BaseException, existing: bool
) -> None:
    target = tmp_path / "out.bin"
    if existing:
        target.write_bytes(b"old")
    with pytest.raises(type(error)), atomic_path(target) as tmp:
        tmp.write_bytes(b"partial new content")
        raise error
    assert files_in(tmp_path) == (["out.bin"] if existing else [])
    if existing:
        assert target.read_bytes() == b"old"


def test_atomic_path_failing_rename(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")

    def failing_replace(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("chronoception.io.atomic.os.replace", failing_replace)
    with pytest.raises(OSError, match="No space left"):
        atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"old"
    assert files_in(tmp_path) == ["out.bin"]


def test_atomic_writes_preserve_and_default_permissions(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    atomic_write_text(target, "a\r\nb\n")
    assert target.read_bytes() == b"a\r\nb\n"  # no newline translation
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    target.chmod(0o640)
    atomic_write_text(target, "é", encoding="utf-8")
    assert target.read_bytes() == "é".encode()
    assert stat.S_IMODE(target.stat().st_mode) == 0o640


def test_atomic_write_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        atomic_write_bytes(tmp_path / "no" / "such" / "file", b"x")
    with pytest.raises(UnicodeEncodeError):
        atomic_write_text(tmp_path / "x.txt", "é", encoding="ascii")
    assert files_in(tmp_path) == []


def _record_fsyncs(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The paths io.atomic flushes (through /proc/self/fd), in order."""
    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc to name the flushed files")
    flushed: list[str] = []
    real = os.fsync

    def fsync(fd: int) -> None:
        flushed.append(os.readlink(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr("chronoception.io.atomic.os.fsync", fsync)
    return flushed


def test_atomic_path_flushes_the_file_and_its_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    flushed = _record_fsyncs(monkeypatch)
    atomic_write_text(tmp_path / "out.txt", "x")
    assert Path(flushed[0]).parent == tmp_path and Path(flushed[0]).name.endswith(".tmp")
    assert flushed[1:] == [str(tmp_path)]  # the rename, after it


def test_atomic_directory_appears_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    flushed = _record_fsyncs(monkeypatch)
    target = tmp_path / "bag"
    with atomic_directory(target) as inner:
        assert inner.name == "bag" and not inner.exists() and not target.exists()
        (inner / "sub").mkdir(parents=True)
        (inner / "a.bin").write_bytes(b"a")
        (inner / "sub" / "b.bin").write_bytes(b"b")
    assert files_in(tmp_path) == ["bag"] and files_in(target) == ["a.bin", "sub"]
    assert (target / "sub" / "b.bin").read_bytes() == b"b"
    names = [Path(p).name for p in flushed]
    # every file, every directory (inside out), then the parent that holds the rename
    assert sorted(names[:4]) == ["a.bin", "b.bin", "bag", "sub"] and flushed[-1] == str(tmp_path)


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_atomic_directory_failure_leaves_nothing(tmp_path: Path, error: BaseException) -> None:
    with pytest.raises(type(error)), atomic_directory(tmp_path / "bag") as inner:
        inner.mkdir()
        (inner / "half.bin").write_bytes(b"partial")
        raise error
    assert files_in(tmp_path) == []


def test_atomic_directory_never_replaces(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    with pytest.raises(FileExistsError, match="exists already"), atomic_directory(tmp_path / "bag"):
        pass
    with pytest.raises(FileNotFoundError, match="does not exist"):
        with atomic_directory(tmp_path / "no" / "bag"):
            pass
    with pytest.raises(FileExistsError, match="created while writing"):
        with atomic_directory(tmp_path / "late") as inner:
            inner.mkdir()
            (tmp_path / "late").mkdir()  # another writer got there first
    assert files_in(tmp_path) == ["bag", "late"] and files_in(tmp_path / "late") == []


def test_training_tables_are_written_atomically(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """write_parquet (train's episodes and TD errors) goes through io.atomic: flushed, and a
    failure mid-write leaves the previous tables and no temporary file."""
    from chronoception.learning import IdealTimerConfig, TrainingConfig, train, write_parquet

    result = train(TrainingConfig(n_episodes=5, timer=IdealTimerConfig()))
    flushed = _record_fsyncs(monkeypatch)
    paths = write_parquet(result, tmp_path)
    assert files_in(tmp_path) == ["episodes.parquet", "td_errors.parquet"]
    assert [Path(p).name.startswith(".episodes.parquet.") for p in flushed[::2]] == [True, False]
    before = {name: path.read_bytes() for name, path in paths.items()}

    def broken(table: Any, where: Any, *args: Any, **kwargs: Any) -> None:
        Path(where).write_bytes(b"half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("chronoception.learning.result.pq.write_table", broken)
    with pytest.raises(OSError, match="No space left"):
        write_parquet(train(TrainingConfig(n_episodes=7, timer=IdealTimerConfig())), tmp_path)
    assert files_in(tmp_path) == ["episodes.parquet", "td_errors.parquet"]
    assert {name: path.read_bytes() for name, path in paths.items()} == before


def _failing_after_writing(real: Callable[[Path, SensorLog], None]) -> Callable[..., None]:
    def writer(path: Path, log: SensorLog) -> None:
        real(path, log)
        with path.open("ab") as f:
            f.write(b"\x00garbage")
        raise OSError(5, "Input/output error")

    return writer


@pytest.mark.parametrize("existing", [True, False])
@pytest.mark.parametrize("ext", FORMATS)
def test_write_log_failure_mid_write_leaves_no_trace(
    tmp_path: Path, ext: str, existing: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / f"log{ext}"
    old = np.array([[1.0, 2.0]])
    if existing:
        write_log(path, old)
        before = path.read_bytes()
    real = formats._WRITERS[ext]
    monkeypatch.setitem(formats._WRITERS, ext, _failing_after_writing(real))
    with pytest.raises(OSError, match="Input/output error"):
        write_log(path, np.ones((10, 3)), np.arange(10.0))
    assert files_in(tmp_path) == ([path.name] if existing else [])
    if existing:
        assert path.read_bytes() == before
        assert same_floats(read_log(path).frames, old)


@pytest.mark.parametrize(
    ("ext", "library", "name"),
    [
        (".csv", "pyarrow.csv", "write_csv"),
        (".npz", "numpy", "savez"),
        (".parquet", "pyarrow.parquet", "write_table"),
    ],
)
def test_write_log_library_failure(
    tmp_path: Path, ext: str, library: str, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / f"log{ext}"
    path.write_bytes(b"old content")

    def broken(table_or_file: Any, sink: Any = None, *args: Any, **kwargs: Any) -> None:
        target = sink if sink is not None and hasattr(sink, "write") else table_or_file
        if hasattr(target, "write"):
            target.write(b"half")
        raise MemoryError("simulated failure inside the library")

    monkeypatch.setattr(f"{library}.{name}", broken)
    with pytest.raises(MemoryError):
        write_log(path, np.ones((4, 2)), np.arange(4.0))
    assert path.read_bytes() == b"old content"
    assert files_in(tmp_path) == [path.name]

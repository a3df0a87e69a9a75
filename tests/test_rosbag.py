"""Tests for chronoception.io.rosbag: ROS 2 bags of sensor_msgs/msg/LaserScan."""

from __future__ import annotations

import itertools
import math
import os
import shutil
import stat
import sys
import warnings
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from chronoception.io import LogError, read_log, read_rosbag, supported_formats, write_rosbag
from chronoception.io import logs as logs_module

TS = get_typestore(Stores.ROS2_HUMBLE)
LaserScan = TS.types["sensor_msgs/msg/LaserScan"]
Header = TS.types["std_msgs/msg/Header"]
Time = TS.types["builtin_interfaces/msg/Time"]
String = TS.types["std_msgs/msg/String"]
SCAN = "sensor_msgs/msg/LaserScan"
STORAGES = ["mcap", "sqlite3"]
SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}
PLUGIN = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}

# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def read_error(path: Path, *fragments: str, topic: str | None = None, via_log: bool = False) -> str:
    """Read ``path``, expecting a one-line LogError naming the path and ``fragments``."""
    with pytest.raises(LogError) as info:
        if via_log:
            read_log(path)
        else:
            read_rosbag(path, topic)
    message = str(info.value)
    assert "\n" not in message and "\r" not in message
    assert message.startswith(f"{path}: "), message
    assert info.value.path == os.fspath(path)
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"
    return message


def same_floats(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shapes, NaN in the same places, every other value bit for bit."""
    if a.shape != b.shape:
        return False
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    bits_a = a.view(np.uint64)[~nan_a]
    bits_b = b.view(np.uint64)[~nan_b]
    return bool(np.array_equal(nan_a, nan_b) and np.array_equal(bits_a, bits_b))


def as_float32(frames: np.ndarray) -> np.ndarray:
    return np.asarray(frames, dtype=np.float64).astype(np.float32).astype(np.float64)


def nearest_ns(t: np.ndarray) -> np.ndarray:
    return np.array([round(Fraction(x) * 10**9) / 10**9 for x in t.tolist()])


def files_in(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def scan(
    stamp_ns: int,
    ranges: list[float] | np.ndarray,
    range_min: float = 0.0,
    range_max: float = 100.0,
    frame_id: str = "laser",
) -> Any:
    sec, nanosec = divmod(stamp_ns, 10**9)
    return LaserScan(
        header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id),
        angle_min=-1.0,
        angle_max=1.0,
        angle_increment=0.5,
        time_increment=0.0,
        scan_time=0.1,
        range_min=range_min,
        range_max=range_max,
        ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def raw_bag(
    path: Path,
    messages: list[tuple[str, str, Any]],
    storage: str = "mcap",
    empty_topics: tuple[tuple[str, str], ...] = (),
    compression: CompressionMode = CompressionMode.NONE,
) -> Path:
    """Write ``(topic, msgtype, message)`` in this order (record time = 1 ns, 2 ns, ...)."""
    writer = Writer(path, version=9, storage_plugin=PLUGIN[storage])
    writer.set_compression(compression, CompressionFormat.ZSTD)
    with writer:
        connections = {}
        for topic, msgtype in empty_topics:
            connections[topic] = writer.add_connection(topic, msgtype, typestore=TS)
        for k, (topic, msgtype, message) in enumerate(messages):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TS)
            writer.write(connections[topic], k + 1, TS.serialize_cdr(message, msgtype))
    return path


def scan_bag(path: Path, scans: list[Any], storage: str = "mcap", topic: str = "/scan") -> Path:
    return raw_bag(path, [(topic, SCAN, s) for s in scans], storage)


def storage_file(bag: Path) -> Path:
    (found,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    return found


# --------------------------------------------------------------------------------------
# round trips
# --------------------------------------------------------------------------------------


@st.composite
def laser_logs(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, bool]:
    """Frames, timestamps, and whether the timestamps must read back bit for bit."""
    n = draw(st.integers(1, 6))
    m = draw(st.integers(1, 5))
    values = st.one_of(
        st.floats(0.0, 60.0, width=64),
        st.sampled_from([np.nan, 0.0, -0.0, 5e-324, 1e-40, 0.1, 1 / 3, 59.99999999]),
    )
    frames = draw(hnp.arrays(np.float64, (n, m), elements=values))
    assume(not np.isnan(frames).all())
    kind = draw(st.sampled_from(["unix", "whole_ns", "any"]))
    if kind == "unix":  # at least 2**23 s: read back bit for bit
        base = draw(st.floats(2.0**23, 2e9))
        steps = draw(st.lists(st.floats(1e-6, 10.0), min_size=n, max_size=n))
        t = base + np.cumsum(steps)
    elif kind == "whole_ns":  # nearest float64 to whole nanoseconds: bit for bit too
        ns_values = draw(st.lists(st.integers(0, 10**13), min_size=n, max_size=n, unique=True))
        t = np.array([k / 10**9 for k in sorted(ns_values)])
    else:  # any small time: read back to the nearest nanosecond
        t = np.sort(np.array(draw(st.lists(st.floats(0.0, 1e4), min_size=n, max_size=n))))
    ns = [round(Fraction(x) * 10**9) for x in t.tolist()]
    assume(all(b > a for a, b in itertools.pairwise(ns)))
    return frames, t, kind != "any"


@pytest.mark.parametrize(
    ("storage", "examples"), [("mcap", 40), ("sqlite3", 12)]
)  # sqlite3 bags take ~0.15 s each to create
def test_round_trip_at_float32_precision(tmp_path: Path, storage: str, examples: int) -> None:
    @settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
    )
    @given(log=laser_logs())
    def check(log: tuple[np.ndarray, np.ndarray, bool]) -> None:
        frames, t, exact = log
        directory = tmp_path / f"case{len(list(tmp_path.iterdir()))}"
        directory.mkdir()
        bag = directory / "run"
        write_rosbag(bag, frames, t, storage=storage)  # type: ignore[arg-type]
        assert files_in(directory) == ["run"]  # no temporary directory left behind
        assert files_in(bag) == ["metadata.yaml", f"run{SUFFIX[storage]}"]
        for path in (bag, storage_file(bag)):
            for mode in ("nan", "max"):
                back = read_rosbag(path, out_of_range=mode)
                assert same_floats(back.frames, as_float32(frames))
                assert back.timestamps is not None
                assert same_floats(back.timestamps, nearest_ns(t))
                if exact:
                    assert same_floats(back.timestamps, t)
                assert back.sensor_names == tuple(f"beam_{k:03d}" for k in range(frames.shape[1]))
                assert back.source == str(path)
                assert back.frames.dtype == np.float64

    check()


def test_written_bag_is_a_standard_rosbag2(tmp_path: Path) -> None:
    frames = np.array([[1.0, np.nan, 2.5, 4.0], [0.5, 3.0, 4.0, 0.0]])
    t = np.array([1_700_000_000.25, 1_700_000_000.5])
    bag = tmp_path / "run"
    write_rosbag(
        bag,
        frames,
        t,
        topic="/robot/scan",
        frame_id="base_laser",
        range_min=0.0,
        range_max=12.0,
        angle_min=-math.pi / 2,
        angle_max=math.pi / 2,
    )
    meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["version"] == 8
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run.mcap"]
    assert info["message_count"] == 2
    (topic,) = info["topics_with_message_count"]
    assert topic["message_count"] == 2
    assert topic["topic_metadata"]["name"] == "/robot/scan"
    assert topic["topic_metadata"]["type"] == SCAN
    assert topic["topic_metadata"]["serialization_format"] == "cdr"
    assert topic["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    (qos,) = YAML(typ="safe").load(topic["topic_metadata"]["offered_qos_profiles"])
    assert (qos["reliability"], qos["durability"], qos["history"], qos["depth"]) == (1, 2, 1, 10)
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(bag.stat().st_mode) == 0o777 & ~umask  # not the 0o700 temporary

    with Reader(bag) as reader:  # read independently of read_rosbag
        (conn,) = reader.connections
        assert conn.msgdef.data  # the message definition is embedded
        got: list[tuple[int, Any]] = [
            (ns, TS.deserialize_cdr(raw, SCAN)) for _, ns, raw in reader.messages()
        ]
    assert [ns for ns, _ in got] == [1_700_000_000_250_000_000, 1_700_000_000_500_000_000]
    first = got[0][1]
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == (1_700_000_000, 250_000_000)
    assert first.header.frame_id == "base_laser"
    assert first.angle_min == pytest.approx(-math.pi / 2, rel=1e-7)
    assert first.angle_increment == pytest.approx(math.pi / 3, rel=1e-7)
    assert (first.range_min, first.range_max) == (0.0, 12.0)
    assert first.ranges.dtype == np.float32 and np.isnan(first.ranges[1])
    assert first.intensities.size == 0


def test_sqlite3_bag_and_default_range_max(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    write_rosbag(bag, [3.0, 7.5, np.nan], [0.0, 0.1, 0.2], storage="sqlite3")
    assert files_in(bag) == ["metadata.yaml", "run.db3"]
    with Reader(bag / "run.db3") as reader:
        scans: list[Any] = [TS.deserialize_cdr(raw, SCAN) for _, _, raw in reader.messages()]
    assert [s.range_max for s in scans] == [7.5, 7.5, 7.5]  # the largest value written
    assert [s.ranges.size for s in scans] == [1, 1, 1]  # 1-D frames: one beam
    back = read_rosbag(bag)
    assert same_floats(back.frames, np.array([[3.0], [7.5], [np.nan]]))


def test_read_log_reads_storage_files_through_the_registry(tmp_path: Path) -> None:
    assert {".mcap", ".db3"} <= set(supported_formats())
    assert ".mcap" not in supported_formats(writable=True)
    frames = np.array([[1.0, 2.0], [3.0, np.nan]])
    for storage in STORAGES:
        bag = tmp_path / storage
        write_rosbag(bag, frames, [1.0, 2.0], storage=storage)  # type: ignore[arg-type]
        log = read_log(storage_file(bag))
        assert same_floats(log.frames, frames)
        assert log.sensor_names == ("beam_000", "beam_001")
    lone = tmp_path / "LONE.MCAP"  # a storage file on its own, upper-case extension
    shutil.copy(storage_file(tmp_path / "mcap"), lone)
    assert same_floats(read_log(lone).frames, frames)
    with pytest.raises(ValueError, match=r"unsupported log format '\.mcap'"):
        logs_module.write_log(tmp_path / "x.mcap", frames)


@pytest.mark.skipif(
    not hasattr(logs_module, "register_directory_format"),
    reason="read_log dispatches directories only once logs.py has register_directory_format",
)
def test_read_log_reads_bag_directories(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    write_rosbag(bag, [[1.0, 2.0]], [5.0])
    assert read_log(bag).frames.tolist() == [[1.0, 2.0]]
    (tmp_path / "garbage").mkdir()
    (tmp_path / "garbage" / "metadata.yaml").write_text("{{{")
    read_error(tmp_path / "garbage", "not a readable ROS 2 bag", via_log=True)


def test_many_beams_are_named_with_enough_digits(tmp_path: Path) -> None:
    write_rosbag(tmp_path / "run", np.ones((2, 1001)), [0.0, 1.0])
    names = read_rosbag(tmp_path / "run").sensor_names
    assert names[:2] == ("beam_0000", "beam_0001") and names[-1] == "beam_1000"


def test_compressed_and_split_bags(tmp_path: Path) -> None:
    for mode in (CompressionMode.MESSAGE, CompressionMode.FILE):
        bag = raw_bag(
            tmp_path / mode.name,
            [("/scan", SCAN, scan(k * 10**8, [k, k + 1])) for k in range(3)],
            compression=mode,
        )
        assert read_rosbag(bag).frames.tolist() == [[0, 1], [1, 2], [2, 3]]
    # a bag split into two files: either file, or the directory, reads the whole bag
    first = scan_bag(tmp_path / "a", [scan(k * 10**9, [k]) for k in range(3)])
    second = scan_bag(tmp_path / "b", [scan(k * 10**9, [k]) for k in range(3, 5)])
    shutil.move(second / "b.mcap", first / "a_1.mcap")
    yaml = YAML(typ="safe")
    meta = yaml.load((first / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"].append("a_1.mcap")
    info["message_count"] = 5
    info["topics_with_message_count"][0]["message_count"] = 5
    with (first / "metadata.yaml").open("w") as f:
        yaml.dump(meta, f)
    for path in (first, first / "a.mcap", first / "a_1.mcap"):
        assert read_rosbag(path).frames[:, 0].tolist() == [0, 1, 2, 3, 4], path
    # a storage file that the metadata.yaml beside it does not list is read on its own
    shutil.copy(first / "a_1.mcap", first / "other.mcap")
    assert read_rosbag(first / "other.mcap").frames[:, 0].tolist() == [3, 4]


# --------------------------------------------------------------------------------------
# topics
# --------------------------------------------------------------------------------------


def two_topic_bag(path: Path, storage: str = "mcap") -> Path:
    messages: list[tuple[str, str, Any]] = []
    for k in range(3):
        messages.append(("/front", SCAN, scan(k * 10**9, [1.0 + k, 2.0])))
        messages.append(("/rear", SCAN, scan(k * 10**9 + 5, [7.0, 8.0, 9.0 + k])))
        messages.append(("/chatter", "std_msgs/msg/String", String(data=f"hi {k}")))
    return raw_bag(path, messages, storage)


@pytest.mark.parametrize("storage", STORAGES)
def test_topic_selection(tmp_path: Path, storage: str) -> None:
    bag = two_topic_bag(tmp_path / "run", storage)
    front = read_rosbag(bag, "/front")
    rear = read_rosbag(bag, topic="/rear")
    assert front.frames.tolist() == [[1.0, 2.0], [2.0, 2.0], [3.0, 2.0]]
    assert rear.frames[:, 2].tolist() == [9.0, 10.0, 11.0]
    assert rear.timestamps is not None
    assert rear.timestamps.tolist() == [5e-9, 1 + 5e-9, 2 + 5e-9]
    for path in (bag, storage_file(bag)):
        read_error(
            path,
            "has 2 sensor_msgs/msg/LaserScan topics ('/front', '/rear')",
            "--topic /front on the command line",
            "read_rosbag(path, topic='/front')",
        )
    read_error(storage_file(bag), "'/front', '/rear'", via_log=True)
    read_error(bag, "no topic '/nope'", "its LaserScan topics: '/front', '/rear'", topic="/nope")
    read_error(
        bag,
        "topic '/chatter' has type std_msgs/msg/String",
        "expected sensor_msgs/msg/LaserScan; its LaserScan topics: '/front', '/rear'",
        topic="/chatter",
    )


def test_single_laserscan_topic_is_chosen_among_others(tmp_path: Path) -> None:
    bag = raw_bag(
        tmp_path / "run",
        [("/chatter", "std_msgs/msg/String", String(data="x")), ("/scan", SCAN, scan(1, [2.0]))],
    )
    assert read_rosbag(bag).frames.tolist() == [[2.0]]


def test_no_laserscan_topic(tmp_path: Path) -> None:
    bag = raw_bag(tmp_path / "run", [("/chatter", "std_msgs/msg/String", String(data="x"))])
    read_error(
        bag,
        "no sensor_msgs/msg/LaserScan topic",
        "its topics: '/chatter' (std_msgs/msg/String)",
    )
    read_error(bag, "no topic '/scan'", "it has none", topic="/scan")
    empty = raw_bag(tmp_path / "empty", [])
    read_error(empty, "it has no topics")


def test_empty_topic(tmp_path: Path) -> None:
    bag = raw_bag(tmp_path / "run", [], empty_topics=(("/scan", SCAN),))
    read_error(bag, "topic '/scan' has no messages", "expected at least one")


# --------------------------------------------------------------------------------------
# ranges, beams and stamps
# --------------------------------------------------------------------------------------

RAW = [0.2, 0.5, 5.0, 10.0, 12.0, np.inf, -np.inf, np.nan, -1.0]


@pytest.mark.parametrize(
    ("mode", "expected"),
    [
        ("nan", [np.nan, 0.5, 5.0, 10.0, np.nan, np.nan, np.nan, np.nan, np.nan]),
        ("max", [np.nan, 0.5, 5.0, 10.0, 10.0, 10.0, np.nan, np.nan, np.nan]),
    ],
)
def test_out_of_range_readings(tmp_path: Path, mode: str, expected: list[float]) -> None:
    bag = scan_bag(
        tmp_path / "run",
        [
            scan(0, RAW, range_min=0.5, range_max=10.0),
            scan(1, RAW, range_min=0.5, range_max=np.inf),  # "max" needs a finite limit
            scan(2, [0.3] * len(RAW), range_min=0.25, range_max=0.3),  # float32 limits
        ],
    )
    log = read_rosbag(bag, out_of_range=mode)  # type: ignore[arg-type]
    assert same_floats(log.frames[0], np.array(expected))
    second = np.array(expected)
    second[4] = 12.0  # inside [0.5, inf]
    second[5] = np.nan  # +inf with an infinite range_max: missing in both modes
    assert same_floats(log.frames[1], second)
    assert same_floats(log.frames[2], np.full(len(RAW), float(np.float32(0.3))))
    with pytest.raises(ValueError, match="out_of_range must be 'nan' or 'max'"):
        read_rosbag(bag, out_of_range="clip")  # type: ignore[arg-type]


def test_all_readings_missing(tmp_path: Path) -> None:
    """Say what the readings were, and what to do, instead of "all NaN"."""
    bag = scan_bag(tmp_path / "run", [scan(0, [np.inf, np.nan]), scan(1, [200.0, -1.0])])
    read_error(
        bag,
        "no reading of topic '/scan' is usable: 1 of 4 +inf (no return within range), "
        "1 of 4 NaN (invalid reading), 1 of 4 below range_min, 1 of 4 above range_max",
        "out_of_range='max'",
    )


def test_all_readings_infinite(tmp_path: Path) -> None:
    """A bag whose every range is +inf (nothing in range): no returns, and the option to read
    them as range_max, which then reads (as constant beams)."""
    bag = scan_bag(tmp_path / "run", [scan(k, [np.inf] * 3, range_max=30.0) for k in range(4)])
    message = read_error(
        bag,
        "all 12 readings are +inf (no return within range)",
        "out_of_range='max' in Python, --out-of-range max on the command line",
    )
    assert "NaN" not in message
    assert read_rosbag(bag, out_of_range="max").frames.tolist() == [[30.0] * 3] * 4
    unbounded = scan_bag(tmp_path / "inf", [scan(k, [np.inf], range_max=np.inf) for k in range(2)])
    assert "out_of_range" not in read_error(unbounded, "all 2 readings are +inf")
    with pytest.raises(LogError, match="range_max is not finite"):
        read_rosbag(unbounded, out_of_range="max")


def test_no_beams(tmp_path: Path) -> None:
    bag = scan_bag(tmp_path / "run", [scan(0, [])])
    read_error(bag, "no sensor columns")


def test_scans_with_different_numbers_of_beams(tmp_path: Path) -> None:
    bag = scan_bag(tmp_path / "run", [scan(0, [1, 2, 3]), scan(1, [1, 2, 3]), scan(2, [1, 2])])
    read_error(bag, "message 2 of topic '/scan' has 2 beams, message 0 has 3", "same number")


@pytest.mark.parametrize("storage", STORAGES)
def test_unsorted_stamps_are_sorted(tmp_path: Path, storage: str) -> None:
    stamps = [3 * 10**9, 1 * 10**9, 2 * 10**9 + 7, 10**9 - 1]
    bag = scan_bag(tmp_path / "run", [scan(ns, [ns % 97]) for ns in stamps], storage)
    log = read_rosbag(bag)
    order = np.argsort(stamps)
    assert log.timestamps is not None
    assert log.timestamps.tolist() == [stamps[i] / 1e9 for i in order]
    assert log.frames[:, 0].tolist() == [stamps[i] % 97 for i in order]


def test_duplicate_stamps(tmp_path: Path) -> None:
    stamps = [5, 9, 7, 9]
    bag = scan_bag(tmp_path / "run", [scan(ns * 10**8, [1.0]) for ns in stamps])
    read_error(bag, "messages 1 and 3 of topic '/scan' have the same header stamp 0.9 s")


def test_stamps_equal_as_float64(tmp_path: Path) -> None:
    base = 1_700_000_000 * 10**9  # float64 resolves ~238 ns here
    bag = scan_bag(tmp_path / "run", [scan(base, [1.0]), scan(base + 1, [1.0])])
    read_error(bag, "not strictly increasing")


# --------------------------------------------------------------------------------------
# corrupt, truncated and wrong bags
# --------------------------------------------------------------------------------------


def test_missing_path_and_wrong_files(tmp_path: Path) -> None:
    read_error(tmp_path / "nope", "no such file or directory")
    read_error(tmp_path / "nope.mcap", "no such file or directory")
    (tmp_path / "log.csv").write_text("t,a\n0,1\n")
    read_error(tmp_path / "log.csv", "unsupported file '.csv'", "bag directory or its .mcap/.db3")


def test_empty_directory_and_directory_without_metadata(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    read_error(tmp_path / "empty", "is a directory without metadata.yaml", "expected a ROS 2 bag")
    bag = scan_bag(tmp_path / "run", [scan(0, [1.0])])
    (bag / "metadata.yaml").unlink()
    message = read_error(bag, "without metadata.yaml (it holds run.mcap: pass one of them)")
    assert "expected a ROS 2 bag directory" in message
    assert read_rosbag(bag / "run.mcap").frames.tolist() == [[1.0]]


@pytest.mark.parametrize(
    "text",
    [
        "",
        "garbage: [",
        "just some text",
        "rosbag2_bagfile_information: 3",
        "other: 1",
        "\x00\xff",
        "rosbag2_bagfile_information: {version: 8}",
        "rosbag2_bagfile_information: {version: 99}",
    ],
)
def test_garbage_metadata(tmp_path: Path, text: str) -> None:
    bag = scan_bag(tmp_path / "run", [scan(0, [1.0])])
    (bag / "metadata.yaml").write_text(text)
    read_error(bag, "not a readable ROS 2 bag", "metadata.yaml damaged")
    read_error(bag / "run.mcap", "not a readable ROS 2 bag")  # strict: the bag is broken


def test_metadata_lists_a_missing_file(tmp_path: Path) -> None:
    bag = scan_bag(tmp_path / "run", [scan(0, [1.0])], storage="sqlite3")
    (bag / "run.db3").unlink()
    read_error(bag, "not a readable ROS 2 bag", "missing")


@pytest.mark.parametrize("storage", STORAGES)
def test_truncated_storage_file(tmp_path: Path, storage: str) -> None:
    bag = scan_bag(tmp_path / "run", [scan(k, np.arange(50.0) + k) for k in range(40)], storage)
    path = storage_file(bag)
    data = path.read_bytes()
    cuts = [0, 8, 9, 30, len(data) // 3, len(data) // 2] if storage == "mcap" else [0, 100, 4096]
    for cut in cuts:
        path.write_bytes(data[:cut])
        for target in (bag, path):
            read_error(target, "not a readable ROS 2", "truncated")


@pytest.mark.parametrize("storage", STORAGES)
def test_garbage_storage_file(tmp_path: Path, storage: str) -> None:
    path = tmp_path / f"junk{SUFFIX[storage]}"
    rng = np.random.default_rng(0)
    path.write_bytes(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
    read_error(path, f"not a readable ROS 2 {SUFFIX[storage]} file")
    read_error(path, "not a readable", via_log=True)
    path.write_bytes(b"t,a\n0,1\n")
    read_error(path, "not a readable")


@pytest.mark.parametrize("storage", STORAGES)
def test_corrupted_bytes_never_escape_as_raw_exceptions(tmp_path: Path, storage: str) -> None:
    bag = scan_bag(tmp_path / "run", [scan(k, np.arange(20.0) + k) for k in range(30)], storage)
    path = storage_file(bag)
    data = path.read_bytes()
    rng = np.random.default_rng(1)
    outcomes = set()
    for _ in range(25):
        corrupt = bytearray(data)
        at = rng.integers(0, len(data), size=8)
        corrupt_values = rng.integers(0, 256, size=8, dtype=np.uint8)
        for i, v in zip(at, corrupt_values, strict=True):
            corrupt[int(i)] = int(v)
        path.write_bytes(bytes(corrupt))
        try:
            log = read_rosbag(bag)
            outcomes.add("read")
            assert log.frames.shape[1] == 20
        except LogError as exc:
            outcomes.add("error")
            assert "\n" not in str(exc) and str(exc).startswith(f"{bag}: ")
    assert outcomes  # either outcome is fine; any other exception fails the test


def test_message_that_is_not_a_laserscan(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/scan", SCAN, typestore=TS)
        writer.write(conn, 1, TS.serialize_cdr(scan(0, [1.0]), SCAN))
        writer.write(conn, 2, TS.serialize_cdr(String(data="not a scan"), "std_msgs/msg/String"))
    read_error(bag, "message 1 of topic '/scan' is not a valid sensor_msgs/msg/LaserScan")


def test_rosbags_missing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = scan_bag(tmp_path / "run", [scan(0, [1.0])])
    monkeypatch.setitem(sys.modules, "rosbags.rosbag2", None)
    read_error(bag, "needs the 'rosbags' package", "pip install rosbags")


# --------------------------------------------------------------------------------------
# write_rosbag: input validation, existing targets, atomicity
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"frames": np.ones((2, 2, 2))}, "frames have shape (2, 2, 2)"),
        ({"frames": np.ones((0, 2)), "timestamps": []}, "no frames"),
        ({"frames": np.ones((2, 0))}, "no sensor columns"),
        ({"timestamps": None}, "timestamps are required"),
        ({"timestamps": [0.0]}, "timestamps have shape (1,)"),
        ({"timestamps": [1.0, 0.5]}, "not strictly increasing"),
        ({"timestamps": [0.0, np.nan]}, "frame 1 is nan"),
        (
            {"timestamps": [-1.0, 0.0]},
            "timestamp at frame 0 is -1.0; expected seconds in [0, 2**31)",
        ),
        ({"timestamps": [0.0, 2.0**31]}, "timestamp at frame 1 is 2147483648.0"),
        ({"timestamps": [1.0, 1.0 + 1e-10]}, "round to the same nanosecond"),
        ({"frames": [[1.0, np.inf], [1.0, 1.0]]}, "is inf at frame 0"),
        ({"frames": [[np.nan, np.nan], [np.nan, np.nan]]}, "every frame value is missing"),
        ({"frames": [[1.0, 1e39], [1.0, 1.0]]}, "beam 1 is 1e+39 at frame 0, beyond float32"),
        ({"frames": [[1.0, -0.5], [1.0, 1.0]]}, "beam 1 is -0.5 at frame 0, outside [range_min"),
        ({"range_max": 1.5, "frames": [[1.0, 2.0], [1.0, 1.0]]}, "outside [range_min, range_max]"),
        ({"range_min": 2.0, "range_max": 1.0}, "range_min=2.0 > range_max=1.0"),
        ({"range_max": np.inf}, "range_max is inf; expected a finite number"),
        ({"range_min": np.nan}, "range_min is nan"),
        ({"angle_min": 1e39}, "angle_min=1e+39 is beyond float32"),
        ({"angle_max": "wide"}, "angle_max is 'wide'"),
        ({"topic": "scan"}, "topic 'scan' is not an absolute ROS topic name"),
        ({"topic": "/9scan"}, "not an absolute ROS topic name"),
        ({"topic": "/scan/"}, "not an absolute ROS topic name"),
        ({"frame_id": "a\x00b"}, "without NUL"),
        ({"storage": "rosbag1"}, "storage is 'rosbag1'; expected 'mcap' or 'sqlite3'"),
    ],
)
def test_write_rejects_bad_input_before_writing(
    tmp_path: Path, kwargs: dict[str, Any], fragment: str
) -> None:
    arguments: dict[str, Any] = {"frames": np.ones((2, 2)), "timestamps": [0.0, 1.0]}
    arguments.update(kwargs)
    frames, timestamps = arguments.pop("frames"), arguments.pop("timestamps")
    path = tmp_path / "run"
    with pytest.raises(ValueError) as info:
        write_rosbag(path, frames, timestamps, **arguments)
    assert str(info.value).startswith(f"cannot write {path}: "), str(info.value)
    assert fragment in str(info.value)
    assert files_in(tmp_path) == []


def test_write_target_named_like_a_storage_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"a ROS 2 bag is a directory.*run'.*run\.db3"):
        write_rosbag(tmp_path / "run.db3", [[1.0]], [0.0], storage="sqlite3")
    assert files_in(tmp_path) == []


def test_write_never_overwrites(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    write_rosbag(bag, [[1.0]], [0.0])
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    with pytest.raises(FileExistsError, match="exists already"):
        write_rosbag(bag, [[2.0]], [0.0])
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
    (tmp_path / "file").write_text("x")
    with pytest.raises(FileExistsError):
        write_rosbag(tmp_path / "file", [[2.0]], [0.0])
    (tmp_path / "emptydir").mkdir()
    with pytest.raises(FileExistsError):
        write_rosbag(tmp_path / "emptydir", [[2.0]], [0.0])
    assert files_in(tmp_path) == ["emptydir", "file", "run"]
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_rosbag(tmp_path / "no" / "run", [[2.0]], [0.0])
    assert files_in(tmp_path) == ["emptydir", "file", "run"]


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()])
@pytest.mark.parametrize("storage", STORAGES)
def test_failure_mid_write_leaves_nothing(
    tmp_path: Path, storage: str, error: BaseException, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = Writer.write
    calls = []

    def failing(self: Writer, *args: Any, **kwargs: Any) -> None:
        calls.append(1)
        if len(calls) == 3:
            raise error
        real(self, *args, **kwargs)

    monkeypatch.setattr(Writer, "write", failing)
    with pytest.raises(type(error)):
        write_rosbag(tmp_path / "run", np.ones((5, 3)), np.arange(5.0), storage=storage)  # type: ignore[arg-type]
    assert files_in(tmp_path) == []


def test_failing_rename_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def failing_rename(src: object, dst: object) -> None:
        raise OSError(5, "Input/output error")

    monkeypatch.setattr("chronoception.io.atomic.os.rename", failing_rename)
    with pytest.raises(OSError, match="Input/output error"):
        write_rosbag(tmp_path / "run", [[1.0]], [0.0])
    assert files_in(tmp_path) == []


# --------------------------------------------------------------------------------------
# truncated .mcap files: the complete chunks are read, and the loss is said in one line
# --------------------------------------------------------------------------------------


def top_level_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, start, end) of the records of an MCAP file (specification: opcode u8,
    length u64 little-endian, body), after the 8-byte magic."""
    out, at = [], 8
    while at + 9 <= len(data) - 8:
        op, length = data[at], int.from_bytes(data[at + 1 : at + 9], "little")
        out.append((op, at, at + 9 + length))
        at += 9 + length
    return out


CHUNK = 0x06


@pytest.fixture(scope="module")
def chunked_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    """A bag of 400 scans x 800 beams: rosbags closes a chunk after 1 MiB, so two chunks."""
    frames = (np.arange(400)[:, None] + np.arange(800)[None, :] / 1000.0).astype(np.float32)
    bag = tmp_path_factory.mktemp("chunked") / "run"
    write_rosbag(bag, frames, np.arange(400) / 10.0)
    chunks = [r for r in top_level_records((bag / "run.mcap").read_bytes()) if r[0] == CHUNK]
    assert len(chunks) == 2
    return bag, frames.astype(np.float64)


def cut_copy(bag: Path, where: Path, cut: int) -> Path:
    shutil.copytree(bag, where)
    data = (where / "run.mcap").read_bytes()
    (where / "run.mcap").write_bytes(data[:cut])
    return where


def test_truncated_mcap_reads_its_complete_chunks(
    tmp_path: Path, chunked_bag: tuple[Path, np.ndarray]
) -> None:
    from chronoception.io.rosbag import TruncatedBagWarning

    bag, frames = chunked_bag
    data = (bag / "run.mcap").read_bytes()
    first, second = [r for r in top_level_records(data) if r[0] == CHUNK]
    with warnings.catch_warnings():
        warnings.simplefilter("error", TruncatedBagWarning)
        whole = read_rosbag(bag)  # an intact bag reads without a warning ...
    assert np.array_equal(whole.frames, frames)
    # ... a bag cut inside its second chunk keeps the messages of the first
    cut = cut_copy(bag, tmp_path / "cut", (second[1] + second[2]) // 2)
    for target in (cut, cut / "run.mcap"):
        with pytest.warns(TruncatedBagWarning) as caught:
            log = read_rosbag(target)
        (warning,) = caught.list
        text = str(warning.message)
        k = log.n_frames
        assert 0 < k < 400 and np.array_equal(log.frames, frames[:k])
        assert log.timestamps is not None and np.allclose(log.timestamps, np.arange(k) / 10.0)
        assert "\n" not in text and text.startswith(f"{target}: run.mcap is truncated")
        assert f"read the {k} messages of topic '/scan'" in text
        assert f"{400 - k} of the 400 that metadata.yaml lists are lost" in text
    # a lone storage file has no metadata.yaml: how many were lost is not known
    lone = tmp_path / "lone.mcap"
    shutil.copy(cut / "run.mcap", lone)
    with pytest.warns(TruncatedBagWarning, match="how many is not known"):
        assert read_log(lone).n_frames == k
    # cut after the last chunk (inside the summary): nothing is lost
    late = cut_copy(bag, tmp_path / "late", second[2] + 20)
    with pytest.warns(TruncatedBagWarning, match="0 of the 400 that metadata.yaml lists"):
        assert np.array_equal(read_rosbag(late).frames, frames)
    # cut inside the first chunk: nothing to recover, one line that says so
    early = cut_copy(bag, tmp_path / "early", (first[1] + first[2]) // 2)
    read_error(early, "truncated before its first complete chunk", "no message can be recovered")


def test_truncated_split_and_compressed_bags(tmp_path: Path) -> None:
    """A split bag whose last file was cut off: every complete file and chunk is read."""
    from chronoception.io.rosbag import TruncatedBagWarning

    first = scan_bag(tmp_path / "a", [scan(k * 10**9, [k]) for k in range(3)])
    # the second file: a one-beam bag of its own, cut just after its (only) chunk
    tail = scan_bag(tmp_path / "b", [scan((10 + k) * 10**9, [10 + k]) for k in range(5)])
    data = (tail / "b.mcap").read_bytes()
    (only,) = [r for r in top_level_records(data) if r[0] == CHUNK]
    (first / "a_1.mcap").write_bytes(data[: only[2] + 3])
    yaml = YAML(typ="safe")
    meta = yaml.load((first / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"].append("a_1.mcap")
    info["topics_with_message_count"][0]["message_count"] = 8
    with (first / "metadata.yaml").open("w") as f:
        yaml.dump(meta, f)
    with pytest.warns(TruncatedBagWarning, match=r"a_1\.mcap is truncated.*0 of the 8 .* lost"):
        log = read_rosbag(first)
    assert log.frames[:, 0].tolist() == [0, 1, 2, 10, 11, 12, 13, 14]
    # message-compressed bags cannot be recovered from a cut file: one line says so
    packed = raw_bag(
        tmp_path / "packed",
        [("/scan", SCAN, scan(k, [1.0 + k])) for k in range(3)],
        compression=CompressionMode.MESSAGE,
    )
    path = storage_file(packed)
    path.write_bytes(path.read_bytes()[:-30])
    read_error(packed, "truncated", "message compression")

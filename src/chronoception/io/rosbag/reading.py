"""Reading ROS 2 bags: finding and opening a bag, decoding its LaserScans (and Twist
commands), salvaging a cut-off .mcap; :func:`read_rosbag`."""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from chronoception.io.logs import (
    LogError,
    SensorLog,
)
from chronoception.io.logs.log import _make_log

from ...arrays import FloatArray
from .messages import (
    _EXPECTED_BAG,
    _MCAP_MAGIC,
    _METADATA,
    _NS,
    LASER_SCAN,
    ROSBAG_EXTENSIONS,
    TWIST,
    OutOfRange,
    StrPath,
    TruncatedBagWarning,
    _decode,
    _one_line,
    _require_rosbags,
    _Scans,
    _typestore,
)
from .mount import _read_lidar_mount

if TYPE_CHECKING:
    from rosbags.interfaces import Connection


__all__ = ["is_rosbag_directory", "read_rosbag"]

#: receive times (ns) and (linear.x, angular.z) of a bag's velocity commands
_Commands = tuple[list[int], FloatArray]
#: ((x, y, yaw), upside down) of the LIDAR on the base (see :func:`_read_lidar_mount`)
_Placement = tuple[tuple[float, float, float], bool]


# --------------------------------------------------------------------------------------
# Finding and opening a bag
# --------------------------------------------------------------------------------------


def is_rosbag_directory(path: StrPath) -> bool:
    """Whether ``path`` is a directory holding a ``metadata.yaml`` (a ROS 2 bag, maybe broken).

    Parameters
    ----------
    path : str or os.PathLike
        Any path.

    Returns
    -------
    bool
        True for a directory with a ``metadata.yaml`` file in it.
    """
    p = Path(path)
    return p.is_dir() and (p / _METADATA).is_file()


def _bag_information(directory: Path) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` of ``directory/metadata.yaml``, or None if unreadable."""
    try:
        from ruamel.yaml import YAML  # a dependency of rosbags

        text = (directory / _METADATA).read_text(encoding="utf-8")
        info = YAML(typ="safe").load(text)["rosbag2_bagfile_information"]
    except Exception:
        return None
    return info if isinstance(info, dict) else None


def _listed_files(directory: Path) -> list[str] | None:
    """Names of the storage files that ``directory/metadata.yaml`` lists, or None."""
    info = _bag_information(directory)
    try:
        return [PurePath(str(x)).name for x in info["relative_file_paths"]]  # type: ignore[index]
    except Exception:
        return None


def _listed_in_metadata(storage_file: Path) -> bool:
    """Whether the ``metadata.yaml`` beside ``storage_file`` lists it.

    An unreadable or malformed ``metadata.yaml`` counts as listing it, so that reading the
    directory reports what is wrong with the bag rather than silently ignoring it.
    """
    names = _listed_files(storage_file.parent)
    return names is None or storage_file.name in names


def _bag_location(path: Path) -> Path:
    """The directory or file to open for ``path``, or a :class:`LogError`."""
    if not path.exists():
        raise LogError(
            path, "no such file or directory; expected a ROS 2 bag directory or its .mcap/.db3"
        )
    if path.is_dir():
        if (path / _METADATA).is_file():
            return path
        storage = sorted(p.name for p in path.iterdir() if p.suffix.lower() in ROSBAG_EXTENSIONS)
        hint = f" (it holds {', '.join(storage)}: pass one of them)" if storage else ""
        raise LogError(path, f"is a directory without {_METADATA}{hint}; {_EXPECTED_BAG}")
    if path.suffix.lower() not in ROSBAG_EXTENSIONS:
        raise LogError(
            path,
            f"unsupported file {path.suffix!r} for a ROS 2 bag; "
            "expected a bag directory or its .mcap/.db3 storage file",
        )
    if (path.parent / _METADATA).is_file() and _listed_in_metadata(path):
        return path.parent
    return path


@contextmanager
def _open_storage(path: Path, location: Path) -> Iterator[Any]:
    """Open a bag directory or storage file with rosbags; errors become :class:`LogError`.

    Yields the rosbags storage reader (``connections``, ``messages(connections)``).
    """
    from rosbags.rosbag2 import Reader

    key = "dir" if location.is_dir() else location.suffix.lower()
    what = "bag" if location.is_dir() else f"{location.suffix.lower()} file"
    try:
        storage = Reader.STORAGE_PLUGINS[key](location)
        storage.open()
    except PermissionError as exc:
        raise LogError(path, f"cannot read the bag ({exc.strerror or exc})") from None
    except Exception as exc:
        raise LogError(
            path,
            f"not a readable ROS 2 {what} ({_one_line(exc)}); expected a complete, "
            "uncorrupted bag: is it truncated, or is metadata.yaml damaged?",
        ) from None
    try:
        yield storage
    finally:
        with suppress(Exception):
            storage.close()


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


def _quoted(names: Sequence[str]) -> str:
    return ", ".join(repr(n) for n in names)


def _topic_types(connections: Sequence[Connection]) -> dict[str, list[str]]:
    types: dict[str, list[str]] = {}
    for conn in connections:
        seen = types.setdefault(conn.topic, [])
        if conn.msgtype not in seen:
            seen.append(conn.msgtype)
    return types


def _select_topic(path: Path, types: dict[str, list[str]], topic: str | None) -> str:
    """The LaserScan topic to read, given every topic's message types."""
    scans = [name for name, ts in types.items() if ts == [LASER_SCAN]]
    if topic is not None:
        if topic not in types:
            listing = f"its LaserScan topics: {_quoted(scans)}" if scans else "it has none"
            raise LogError(
                path, f"the bag has no topic {topic!r}; expected a {LASER_SCAN} topic ({listing})"
            )
        if types[topic] != [LASER_SCAN]:
            listing = f"; its LaserScan topics: {_quoted(scans)}" if scans else ""
            raise LogError(
                path,
                f"topic {topic!r} has type {' and '.join(types[topic])}; "
                f"expected {LASER_SCAN}{listing}",
            )
        return topic
    if len(scans) == 1:
        return scans[0]
    if scans:
        raise LogError(
            path,
            f"the bag has {len(scans)} {LASER_SCAN} topics ({_quoted(scans)}); "
            f"expected one of them chosen: --topic {scans[0]} on the command line, "
            f"read_rosbag(path, topic={scans[0]!r}) in Python",
        )
    others = ", ".join(f"{name!r} ({' and '.join(ts)})" for name, ts in types.items())
    held = f"its topics: {others}" if others else "it has no topics"
    raise LogError(path, f"the bag has no {LASER_SCAN} topic ({held}); expected one")


def _read_scans(path: Path, storage: Any, topic: str) -> _Scans:
    """Stamps (ns), ranges, range_min, range_max of every message of ``topic`` and the
    (angle_min, angle_max) and ``header.frame_id`` of its first."""
    connections = [c for c in storage.connections if c.topic == topic]
    formats = {getattr(c.ext, "serialization_format", "cdr") for c in connections}
    if formats != {"cdr"}:
        raise LogError(
            path,
            f"topic {topic!r} is serialised as {_quoted(sorted(formats))}; expected 'cdr'",
        )
    return _decode_scans(path, topic, (raw for _, _, raw in storage.messages(connections)))


def _decode_scans(path: Path, topic: str, messages: Iterator[bytes]) -> _Scans:
    """Stamps (ns), ranges, range_min and range_max of the CDR-serialised LaserScans
    ``messages``, and the (angle_min, angle_max) and ``header.frame_id`` of the first."""
    typestore = _typestore()
    from rosbags.typesys.stores.ros2_humble import sensor_msgs__msg__LaserScan

    stamps: list[int] = []
    ranges: list[NDArray[np.float32]] = []
    range_min: list[float] = []
    range_max: list[float] = []
    angles = (math.nan, math.nan)
    frame = ""
    k = 0
    while True:
        try:
            item = next(messages, None)
        except Exception as exc:
            raise LogError(
                path,
                f"cannot read the messages of topic {topic!r} after {k} of them "
                f"({_one_line(exc)}); expected an intact storage file (truncated?)",
            ) from None
        if item is None:
            break
        msg = _decode(typestore, item, LASER_SCAN, path, topic, k)
        assert isinstance(msg, sensor_msgs__msg__LaserScan)
        beams = np.asarray(msg.ranges, dtype=np.float32)
        if ranges and beams.shape != ranges[0].shape:
            raise LogError(
                path,
                f"message {k} of topic {topic!r} has {beams.size} beams, message 0 has "
                f"{ranges[0].size}; expected the same number of beams in every scan",
            )
        stamps.append(int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec))
        ranges.append(beams)
        range_min.append(float(msg.range_min))
        range_max.append(float(msg.range_max))
        if k == 0:
            angles = (float(msg.angle_min), float(msg.angle_max))
            frame = msg.header.frame_id
        k += 1
    if not ranges:
        raise LogError(path, f"topic {topic!r} has no messages; expected at least one {LASER_SCAN}")
    return stamps, ranges, range_min, range_max, angles, frame


def _apply_limits(
    path: Path,
    topic: str,
    ranges: NDArray[np.float32],
    range_min: NDArray[np.float32],
    range_max: NDArray[np.float32],
    out_of_range: OutOfRange,
) -> FloatArray:
    """float64 frames with missing readings as NaN (see the module docstring); a
    ``LogError`` saying what the readings were when none of them is usable."""
    low = range_min[:, None]
    high = range_max[:, None]
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= low) & (ranges <= high)
        frames = np.where(valid, ranges.astype(np.float64), np.nan)
        if out_of_range == "max":
            beyond = (ranges > high) & np.isfinite(high)  # includes +inf; never NaN
            frames = np.where(beyond, np.broadcast_to(high, ranges.shape), frames)
    if frames.size and np.isnan(frames).all():
        raise LogError(path, _why_all_missing(topic, ranges, low, high, out_of_range))
    return frames


def _why_all_missing(
    topic: str,
    ranges: NDArray[np.float32],
    low: NDArray[np.float32],
    high: NDArray[np.float32],
    out_of_range: OutOfRange,
) -> str:
    """What the readings [n, M] were when none of them is usable (one line, with what to
    do); ``low``, ``high``: each scan's range_min and range_max as columns [n, 1]."""
    finite = np.isfinite(ranges)
    with np.errstate(invalid="ignore"):
        kinds = [
            (np.isposinf(ranges), "+inf (no return within range)"),
            (np.isneginf(ranges), "-inf (too close to measure)"),
            (np.isnan(ranges), "NaN (invalid reading)"),
            (finite & (ranges < low), "below range_min"),
            (finite & (ranges > high), "above range_max"),
        ]
    total = ranges.size
    found = [(int(mask.sum()), text) for mask, text in kinds if mask.any()]
    if len(found) == 1:
        what = f"all {total} readings are {found[0][1]}"
    else:
        what = ", ".join(f"{count} of {total} {text}" for count, text in found)
    far = bool((np.isposinf(ranges) | (finite & (ranges > high))).any())
    if far and out_of_range == "nan" and bool(np.isfinite(high).any()):
        hint = (
            "; or read no-return beams as range_max: out_of_range='max' in Python, "
            "--out-of-range max on the command line"
        )
    elif far and out_of_range == "max":
        hint = " (range_max is not finite, so out_of_range='max' cannot stand in for them)"
    else:
        hint = ""
    return (
        f"no reading of topic {topic!r} is usable: {what}; expected some finite ranges "
        f"within [range_min, range_max]{hint}"
    )


def _beam_names(n_beams: int) -> tuple[str, ...]:
    width = max(3, len(str(n_beams - 1)))
    return tuple(f"beam_{k:0{width}d}" for k in range(n_beams))


def read_rosbag(
    path: StrPath,
    topic: str | None = None,
    *,
    out_of_range: OutOfRange = "nan",
    command_topic: str | None = None,
) -> SensorLog:
    """Read the LaserScan messages of a ROS 2 bag as a sensor log (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        A bag directory (with ``metadata.yaml``) or one of its ``.mcap``/``.db3`` files,
        or a lone storage file.
    topic : str, optional
        The ``sensor_msgs/msg/LaserScan`` topic to read, e.g. ``"/scan"``. By default the
        bag's only LaserScan topic.
    out_of_range : {"nan", "max"}, default "nan"
        What ``+inf`` and readings above ``range_max`` become: ``NaN`` (missing), or
        ``range_max``. ``NaN``, ``-inf`` and readings below ``range_min`` are always
        ``NaN``.
    command_topic : str, optional
        The ``geometry_msgs/msg/Twist`` topic of the robot's velocity commands. By
        default the bag's only Twist topic, if it has one.

    Returns
    -------
    SensorLog
        Frames float64 ``[N scans, M beams]`` sorted by stamp, timestamps in absolute
        seconds (``header.stamp``), names ``beam_000``, ..., ``source`` set to ``path``;
        ``lidar`` (angle_min, angle_max, range_max) of the first scan (the beams in
        counter-clockwise order: a scan whose angles decrease, ``angle_max <
        angle_min``, is read with its beams reversed and its two angles swapped); ``commands``
        [N, 2] (``linear.x``, ``angular.z`` of the last command whose receive time is
        at or before each scan's stamp; zero before the first), or None without a
        command topic (or when a truncated ``.mcap`` is salvaged); ``lidar_mount`` (x,
        y, yaw) of the LIDAR on the base from ``/tf_static`` (see
        :func:`_read_lidar_mount`), or None without it (or when a truncated ``.mcap``
        is salvaged). An upside-down LIDAR (e.g. rolled by pi) sees the mirror image of
        an upright one's scan: it is read as the upright counter-clockwise LIDAR with
        the same mount, its beams reversed and ``lidar`` (-angle_max, -angle_min,
        range_max) (a clockwise one upside down keeps its beams' order); if its angles
        are not finite, its scans are read as recorded and ``lidar_mount`` is None.

    Raises
    ------
    LogError
        For any problem with the bag or topic (one line: path, what is wrong, what is
        expected).
    ValueError
        If ``out_of_range`` is neither ``"nan"`` nor ``"max"``.

    Warns
    -----
    TruncatedBagWarning
        When an ``.mcap`` file was cut off: the messages of its complete chunks are
        returned, and the warning says how many were lost.

    Examples
    --------
    >>> log = read_rosbag("run1", topic="/scan")  # doctest: +SKIP
    >>> log.frames.shape, log.sensor_names[:2]  # doctest: +SKIP
    ((12000, 365), ('beam_000', 'beam_001'))
    """
    if out_of_range not in ("nan", "max"):
        raise ValueError(f"out_of_range must be 'nan' or 'max', got {out_of_range!r}")
    p = Path(path)
    location = _bag_location(p)
    _require_rosbags(p)
    files = _storage_files(location)
    if any(_cut_off(f) for f in files):
        # the salvage of a cut-off .mcap reads no commands and no tf
        name, scans = _salvage_mcap(p, location, files, topic)
        return _scan_log(p, name, scans, None, None, out_of_range)
    name, scans, commands, placed = _read_whole_bag(p, location, topic, command_topic)
    return _scan_log(p, name, scans, commands, placed, out_of_range)


def _read_whole_bag(
    path: Path, location: Path, topic: str | None, command_topic: str | None
) -> tuple[str, _Scans, _Commands | None, _Placement | None]:
    """The LaserScan topic chosen, its scans, the velocity commands (None without a command
    topic) and where the LIDAR sits (None without it) of a bag with no cut-off file."""
    commands = None
    with _open_storage(path, location) as storage:
        types = _topic_types(storage.connections)
        name = _select_topic(path, types, topic)
        scans = _read_scans(path, storage, name)
        twist = _select_command_topic(path, types, command_topic)
        if twist is not None:
            commands = _read_commands(path, storage, twist)
        frame = scans[5]  # the first scan's header.frame_id
        placed = _read_lidar_mount(path, storage, types, frame)
    return name, scans, commands, placed


def _scan_log(
    path: Path,
    topic: str,
    scans: _Scans,
    commands: _Commands | None,
    placed: _Placement | None,
    out_of_range: OutOfRange,
) -> SensorLog:
    """The sensor log of ``topic``'s scans: sorted by stamp, the beams counter-clockwise,
    the missing readings NaN; the command at each scan, ``lidar`` and the mount."""
    stamps, ranges, range_min, range_max, angles, _ = scans
    ns, order = _stamp_order(path, topic, stamps)
    raw_ranges = np.stack(ranges)[order]
    angles, reversed_beams, mount = _counter_clockwise(angles, placed)
    if reversed_beams:
        raw_ranges = raw_ranges[:, ::-1]
    low = np.array(range_min, dtype=np.float32)[order]
    high = np.array(range_max, dtype=np.float32)[order]
    frames = _apply_limits(path, topic, raw_ranges, low, high, out_of_range)
    timestamps = np.array([stamps[i] / _NS for i in order.tolist()], dtype=np.float64)
    per_scan = None
    if commands is not None:
        per_scan = _commands_at(ns[order], *commands)
    lidar = None
    if np.isfinite(angles).all() and angles[1] > angles[0] and float(high[0]) > 0:
        lidar = (angles[0], angles[1], float(high[0]))
    names = _beam_names(frames.shape[1])
    return _make_log(path, frames, timestamps, names, per_scan, lidar, mount)


def _stamp_order(
    path: Path, topic: str, stamps: list[int]
) -> tuple[NDArray[np.int64], NDArray[np.intp]]:
    """The stamps (ns) as an array and the order that sorts the scans by them; a
    ``LogError`` naming the first two scans with the same stamp."""
    ns = np.array(stamps, dtype=np.int64)
    order = np.argsort(ns, kind="stable")
    same = np.flatnonzero(np.diff(ns[order]) == 0)
    if same.size:
        i, j = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise LogError(
            path,
            f"messages {i} and {j} of topic {topic!r} have the same header stamp "
            f"{stamps[i] / _NS!r} s; expected one scan per stamp (strictly increasing "
            "timestamps)",
        )
    return ns, order


def _counter_clockwise(
    angles: tuple[float, float], placed: _Placement | None
) -> tuple[tuple[float, float], bool, tuple[float, float, float] | None]:
    """The first scan's (angle_min, angle_max) with its beams counter-clockwise, as an
    upright LIDAR's; whether the beams are reversed for that; and the mount (x, y, yaw),
    None without one or for an upside-down LIDAR whose angles are not finite."""
    mount: tuple[float, float, float] | None = None
    upside_down = False
    if placed is not None:
        mount, upside_down = placed
    known = bool(np.isfinite(angles).all())
    if upside_down and not known:
        mount, upside_down = None, False  # which way its scans turn is not known
    clockwise = known and angles[1] < angles[0]
    if clockwise:
        # a scanner that sweeps clockwise (negative angle_increment): its beams reversed,
        # so that beam 0 is at the smallest angle and the angles increase, as the scan
        # matcher's geometry (and REP 103's counter-clockwise angles) expect
        angles = (angles[1], angles[0])
    if upside_down:
        # its beam at angle a points at the base's psi - a: the mirror image of an
        # upright LIDAR's scan with mount yaw psi, whose beams go from -angle_max to
        # -angle_min (see _read_lidar_mount); its beams reversed, so that they increase
        angles = (-angles[1], -angles[0])
    return angles, clockwise != upside_down, mount  # both: reversed twice


def _select_command_topic(path: Path, types: dict[str, list[str]], topic: str | None) -> str | None:
    """The Twist topic of the velocity commands: ``topic``, or the bag's only one, or None."""
    twists = [name for name, ts in types.items() if ts == [TWIST]]
    if topic is not None:
        if types.get(topic) != [TWIST]:
            listing = f"its Twist topics: {_quoted(twists)}" if twists else "it has none"
            raise LogError(
                path, f"the bag has no {TWIST} topic {topic!r}; expected one ({listing})"
            )
        return topic
    if len(twists) > 1:
        raise LogError(
            path,
            f"the bag has {len(twists)} {TWIST} topics ({_quoted(twists)}); expected the "
            f"command topic chosen: --command-topic {twists[0]} on the command line, "
            f"read_rosbag(path, command_topic={twists[0]!r}) in Python",
        )
    return twists[0] if twists else None


def _read_commands(path: Path, storage: Any, topic: str) -> tuple[list[int], FloatArray]:
    """Receive times (ns) and (linear.x, angular.z) of every Twist on ``topic``."""
    typestore = _typestore()
    connections = [c for c in storage.connections if c.topic == topic]
    times: list[int] = []
    values: list[tuple[float, float]] = []
    for k, (_, ns, raw) in enumerate(storage.messages(connections)):
        msg = _decode(typestore, raw, TWIST, path, topic, k)
        times.append(int(ns))
        values.append((float(msg.linear.x), float(msg.angular.z)))
    arr = np.array(values, dtype=np.float64).reshape(-1, 2)
    if not np.all(np.isfinite(arr)):
        raise LogError(
            path, f"topic {topic!r} has a command that is not finite; expected finite commands"
        )
    return times, arr


def _commands_at(scan_ns: NDArray[np.int64], times: list[int], values: FloatArray) -> FloatArray:
    """The last command received at or before each scan (zero before the first)."""
    t = np.array(times, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    t, v = t[order], values[order]
    idx = np.searchsorted(t, scan_ns, side="right") - 1
    out = np.zeros((scan_ns.size, 2))
    have = idx >= 0
    out[have] = v[idx[have]]
    return out


def _cut_off(storage_file: Path) -> bool:
    """Whether an .mcap file starts with the MCAP magic but does not end with it (cut off)."""
    if storage_file.suffix.lower() != ".mcap":
        return False
    try:
        size = storage_file.stat().st_size
        with storage_file.open("rb") as f:
            head = f.read(len(_MCAP_MAGIC))
            f.seek(max(size - len(_MCAP_MAGIC), 0))
            tail = f.read(len(_MCAP_MAGIC))
    except OSError:
        return False
    return size > len(_MCAP_MAGIC) and head == _MCAP_MAGIC and tail != _MCAP_MAGIC


def _storage_files(location: Path) -> list[Path]:
    """The storage files of a bag directory (as its metadata.yaml lists them), or the file."""
    if not location.is_dir():
        return [location]
    names = _listed_files(location)
    return [] if names is None else [location / name for name in names]


def _salvage_mcap(
    path: Path, location: Path, files: list[Path], topic: str | None
) -> tuple[str, _Scans]:
    """Read the complete chunks of .mcap files of which some were cut off; warn what was lost.

    A recorder that stops abruptly leaves an .mcap file without its summary and footer,
    which an indexed reader (rosbags) refuses.  Its records are still in order, so the
    sequential reader of the ``mcap`` library (``mcap.stream_reader.StreamReader``) reads
    every complete chunk up to the cut; the messages in the cut chunk and after it are lost.
    """
    try:
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader
    except ImportError as exc:
        raise LogError(
            path,
            f"an .mcap file of the bag is truncated, and reading what is left needs the "
            f"'mcap' package ({exc}); expected it installed (pip install mcap)",
        ) from None
    info = _bag_information(location) if location.is_dir() else None
    mode = str((info or {}).get("compression_mode") or "").lower()
    if mode not in ("", "none"):
        raise LogError(
            path,
            f"an .mcap file of the bag is truncated, and its messages are compressed "
            f"({mode} compression), which cannot be recovered; expected a complete bag",
        )
    types: dict[str, list[str]] = {}
    encodings: dict[str, set[str]] = {}
    raw: dict[str, list[bytes]] = {}
    cut: list[str] = []
    for storage_file in files:
        ends_early = _cut_off(storage_file)
        schemas: dict[int, str] = {}
        channels: dict[int, str] = {}
        try:
            with storage_file.open("rb") as stream:
                for record in StreamReader(stream).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, Channel):
                        channels[record.id] = record.topic
                        seen = types.setdefault(record.topic, [])
                        msgtype = schemas.get(record.schema_id, "")
                        if msgtype not in seen:
                            seen.append(msgtype)
                        encodings.setdefault(record.topic, set()).add(record.message_encoding)
                    elif isinstance(record, Message) and record.channel_id in channels:
                        raw.setdefault(channels[record.channel_id], []).append(record.data)
        except Exception as exc:
            if not ends_early:
                raise LogError(
                    path,
                    f"not a readable ROS 2 .mcap file {storage_file.name} ({_one_line(exc)}); "
                    "expected an intact storage file",
                ) from None
            cut.append(storage_file.name)  # the records up to the cut are read

    def nothing_left(what: str) -> LogError:
        return LogError(
            path,
            f"not a readable ROS 2 .mcap file: {', '.join(cut)} is truncated before its first "
            f"complete chunk{what}, so no message can be recovered; expected a complete bag",
        )

    if not raw:
        raise nothing_left("")
    name = _select_topic(path, types, topic)
    messages = raw.get(name, [])
    if not messages:
        raise nothing_left(f" of topic {name!r}")
    if encodings.get(name, {"cdr"}) != {"cdr"}:
        raise LogError(
            path,
            f"topic {name!r} is serialised as {_quoted(sorted(encodings[name]))}; expected 'cdr'",
        )
    listed = None
    for entry in (info or {}).get("topics_with_message_count") or []:
        with suppress(Exception):
            if entry["topic_metadata"]["name"] == name:
                listed = int(entry["message_count"])
    if listed is not None and listed >= len(messages):
        lost = f"{listed - len(messages)} of the {listed} that metadata.yaml lists are lost"
    else:
        lost = (
            "the messages after them are lost (how many is not known: the file's summary "
            "was cut off too)"
        )
    warnings.warn(
        f"{os.fspath(path)}: {', '.join(cut)} is truncated (the recording was cut off): read "
        f"the {len(messages)} messages of topic {name!r} in its complete chunks; {lost}",
        TruncatedBagWarning,
        stacklevel=3,
    )
    return name, _decode_scans(path, name, iter(messages))


def _read_registered(path: Path) -> SensorLog:
    """The :func:`chronoception.io.logs.read_log` reader for ``.mcap`` and ``.db3``."""
    return read_rosbag(path)

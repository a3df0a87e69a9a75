"""ROS 2 bags of ``sensor_msgs/msg/LaserScan``: LIDAR scans as sensor logs.

A 2-D LIDAR recorded as a ROS 2 bag is a sensor log (see :mod:`chronoception.io.logs`):
one frame per scan, one sensor per beam. :func:`read_rosbag` reads one LaserScan topic of
a bag into a :class:`~chronoception.io.logs.SensorLog`; :func:`write_rosbag` writes frames
as a new bag. Both use the pure-Python ``rosbags`` library (no ROS installation needed).
Importing :mod:`chronoception.io` registers ``.mcap`` and ``.db3`` files, and directories
holding a ``metadata.yaml`` (through ``register_directory_format`` of
:mod:`chronoception.io.logs`), with :func:`~chronoception.io.logs.read_log`, which then
reads them exactly as ``read_rosbag(path)`` does (default topic, ``out_of_range="nan"``).

Formats
-------
ROS 2 bag (``.mcap``, ``.db3``)
    A bag is a directory holding ``metadata.yaml`` and one or more storage files, either
    MCAP (``.mcap``, storage plugin ``mcap``) or SQLite 3 (``.db3``, storage plugin
    ``sqlite3``), with CDR-serialised messages. Bags of metadata versions 1 to 9 are read,
    also zstd-compressed ones (file or message compression).

    * Either the bag directory or one of its storage files may be given. A storage file
      is read as the whole bag it belongs to (every file of a split bag, in order) when
      the ``metadata.yaml`` beside it lists it; a storage file with no ``metadata.yaml``
      beside it (or one that does not list it) is read on its own. The extension is
      matched case-insensitively.
    * Topic: the ``topic`` argument, e.g. ``"/scan"``, which must have the type
      ``sensor_msgs/msg/LaserScan``. Without it the bag must have exactly one LaserScan
      topic, which is read; with several the error lists them. Other topics are ignored.
      Messages are decoded with the standard LaserScan definition (the same in every ROS
      2 distribution).
    * Frames: one per message, the message's ``ranges`` (float32, converted exactly to
      float64). Every message must have the same number ``M`` of beams (at least one).
    * Missing readings, following REP 117, with ``out_of_range="nan"`` (the default):
      ``NaN`` (an invalid reading), ``+inf`` (no return within range), ``-inf`` (too
      close) and every finite value outside ``[range_min, range_max]`` of its message
      read as ``NaN``. With ``out_of_range="max"`` (like a simulated LIDAR whose misses
      read its maximum range), ``+inf`` and values above ``range_max`` read as
      ``range_max`` instead, when that is finite; everything else is as with ``"nan"``.
      Limits are compared in float32, as stored.
    * Sensor names: ``beam_000``, ``beam_001``, ... (three digits, more from 1001 beams
      on). Beam ``k`` points at ``angle_min + k * angle_increment`` of its message. The
      angles, ``intensities``, ``frame_id``, range limits, ``time_increment`` and
      ``scan_time`` are not returned, and they are not compared between messages.
    * Timestamps: each message's ``header.stamp`` in absolute seconds (not shifted to
      start at zero), the integer nanoseconds ``sec * 10**9 + nanosec`` divided by
      ``1e9`` and correctly rounded to float64 (for present-day stamps, about 1.7e9 s,
      float64 resolves about 0.24 microseconds). The time at which the bag recorded a
      message is not used. Frames are sorted by stamp whatever their order in the bag;
      two messages with the same stamp are an error.
    * Written as (:func:`write_rosbag`): a new bag directory ``<name>/`` holding
      ``metadata.yaml`` (bag format version 8, ``ros_distro: rosbags``) and one storage
      file, ``<name>.mcap`` or ``<name>.db3``, with one topic of type
      ``sensor_msgs/msg/LaserScan`` (message definition and RIHS01 type hash included,
      offered QoS: reliable, volatile, keep last 10, default deadline, lifespan and
      liveliness). Frame ``i`` is one message: ``header.stamp`` = timestamp ``i``
      rounded to the nearest nanosecond (also the message's record time in the bag),
      ``header.frame_id``, ``ranges`` = the frame as float32 with ``NaN`` for a missing
      value (REP 117's "invalid reading": the writer cannot know that it was a miss),
      ``intensities`` empty, ``angle_min``/``angle_max`` as given with ``angle_increment
      = (angle_max - angle_min) / (M - 1)`` (0 for one beam), ``range_min`` and
      ``range_max`` as given (by default ``range_max`` is the largest value written),
      ``time_increment`` and ``scan_time`` 0 (unknown).

Truncated ``.mcap`` files
    A recorder that stops abruptly (power loss, a killed process) leaves an ``.mcap``
    file without its summary and closing magic, which the indexed reader refuses. Such a
    file (it starts with the MCAP magic but does not end with it) is read sequentially
    with the ``mcap`` library's ``StreamReader``, up to its last complete chunk: every
    message in a complete chunk is read as usual, the messages of the cut chunk and
    after it are lost, and a :class:`TruncatedBagWarning` says, in one line naming the
    path, how many messages were read and how many were lost (from the message count in
    ``metadata.yaml``; without one, how many is not known). Every other file of a split
    bag is read whole. A cut file with nothing complete in it, or a bag with per-message
    compression, is an error.

Rules
-----
The rules of :mod:`chronoception.io.logs` apply: at least one message, at least one beam,
not every reading missing, strictly increasing (and so distinct) timestamps. Reading
checks them and raises :class:`~chronoception.io.logs.LogError`. :func:`write_rosbag`
raises :class:`ValueError` before writing anything when its input breaks them, and also
when a timestamp is outside ``[0, 2**31)`` s or two of them round to the same nanosecond,
when a value is outside ``[range_min, range_max]`` or beyond float32, or when the topic is
not an absolute ROS name such as ``/scan``.

What :func:`write_rosbag` writes, :func:`read_rosbag` reads back (with either
``out_of_range``): the frames rounded to float32, i.e. exactly
``np.float32(frames).astype(np.float64)`` (``NaN`` as ``NaN``, ``-0.0`` as ``-0.0``), the
timestamps rounded to the nearest nanosecond (so exactly the same float64 for every stamp
of at least ``2**23`` s, about 97 days, e.g. Unix times, and for every stamp that is the
float64 nearest to a whole number of nanoseconds, e.g. ``0.1`` or ``12.000000001``), and
the names ``beam_000``, ... Unlike the other formats, a bag does not keep sensor names or
float64 values, so :func:`~chronoception.io.logs.write_log` cannot write ``.mcap`` or
``.db3``: use :func:`write_rosbag`.

Errors
------
Every problem reading a bag raises :class:`~chronoception.io.logs.LogError` with one line
``<path>: <what is wrong>; <what is expected>``, never a raw ``rosbags`` exception: a
missing path, a directory without ``metadata.yaml``, garbage or incomplete
``metadata.yaml``, a missing, truncated or corrupt storage file, an undecodable message,
a missing topic, a topic of another type, no or several LaserScan topics when ``topic`` is
not given (the message names the ``--topic`` option and the ``topic=`` argument), an empty
topic, no usable reading at all (the message says what the readings were, e.g. every one
``+inf``: no return within range, and points to ``out_of_range="max"``), scans with different numbers of beams (naming the message
index, 0-based in the order the bag stores the topic's messages), equal stamps, and a
missing ``rosbags`` installation. :func:`write_rosbag` raises :class:`ValueError` for bad
input, :class:`FileExistsError` if the target exists (a bag is never overwritten or
merged, as with ``ros2 bag record``: delete it first) and :class:`FileNotFoundError` if
the target's directory does not exist. It writes the bag into a temporary directory next
to the target and renames it onto the target only when complete: if writing fails,
nothing remains.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from fractions import Fraction
from functools import cache
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chronoception.io.atomic import atomic_directory
from chronoception.io.logs import (
    LogError,
    SensorLog,
    register_directory_format,
    register_format,
    supported_formats,
)
from chronoception.io.logs.log import _log_to_write, _make_log

from ..arrays import FloatArray

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

__all__ = [
    "COMMAND_TOPIC",
    "LASER_SCAN",
    "ROSBAG_EXTENSIONS",
    "TWIST",
    "TruncatedBagWarning",
    "is_rosbag_directory",
    "read_rosbag",
    "write_rosbag",
]

StrPath = str | os.PathLike[str]
OutOfRange = Literal["nan", "max"]
#: stamps (ns), ranges, range_min, range_max of every scan; (angle_min, angle_max)
_Scans = tuple[list[int], list[NDArray[np.float32]], list[float], list[float], tuple[float, float]]
Storage = Literal["mcap", "sqlite3"]

#: The ROS 2 message type read and written.
LASER_SCAN = "sensor_msgs/msg/LaserScan"
#: The velocity commands (``linear.x`` m/s, ``angular.z`` rad/s) read and written.
TWIST = "geometry_msgs/msg/Twist"
#: The command topic :func:`write_rosbag` writes by default.
COMMAND_TOPIC = "/cmd_vel"
#: Storage file extensions, registered with :func:`chronoception.io.logs.read_log`.
ROSBAG_EXTENSIONS = (".mcap", ".db3")

_METADATA = "metadata.yaml"
_STORAGE_SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}
_BAG_VERSION: Literal[8] = 8
_MAX_SECONDS = 2**31  # header.stamp.sec is an int32
_NS = 10**9
_EXPECTED_BAG = "expected a ROS 2 bag directory (metadata.yaml and a .mcap or .db3 file)"
_TOPIC_NAME = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")
_MAX_REASON = 240
#: every MCAP file starts and ends with these bytes (MCAP specification, "Magic")
_MCAP_MAGIC = b"\x89MCAP0\r\n"


class TruncatedBagWarning(UserWarning):
    """A bag's .mcap file was cut off: the messages of its complete chunks were read."""


# --------------------------------------------------------------------------------------
# rosbags, imported on first use (it takes ~0.2 s, and ~0.4 s more for the typestore)
# --------------------------------------------------------------------------------------


def _require_rosbags(path: StrPath) -> None:
    try:
        import rosbags.rosbag2
        import rosbags.typesys  # noqa: F401
    except ImportError as exc:
        raise LogError(
            path,
            f"reading ROS 2 bags needs the 'rosbags' package ({exc}); "
            "expected it installed (pip install rosbags)",
        ) from None


@cache
def _typestore() -> Typestore:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _one_line(exc: BaseException) -> str:
    """A library exception as a short one-line text (its type when it has no message)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    if len(text) > _MAX_REASON:
        text = text[: _MAX_REASON - 3] + "..."
    return text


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
    (angle_min, angle_max) of its first."""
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
    ``messages``, and the (angle_min, angle_max) of the first."""
    typestore = _typestore()
    from rosbags.typesys.stores.ros2_humble import sensor_msgs__msg__LaserScan

    stamps: list[int] = []
    ranges: list[NDArray[np.float32]] = []
    range_min: list[float] = []
    range_max: list[float] = []
    angles = (math.nan, math.nan)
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
        try:
            msg = typestore.deserialize_cdr(item, LASER_SCAN)
        except Exception as exc:
            raise LogError(
                path,
                f"message {k} of topic {topic!r} is not a valid {LASER_SCAN} "
                f"({_one_line(exc)}); expected CDR-serialised {LASER_SCAN} messages",
            ) from None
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
        k += 1
    if not ranges:
        raise LogError(path, f"topic {topic!r} has no messages; expected at least one {LASER_SCAN}")
    return stamps, ranges, range_min, range_max, angles


def _apply_limits(
    ranges: NDArray[np.float32],
    range_min: NDArray[np.float32],
    range_max: NDArray[np.float32],
    out_of_range: OutOfRange,
) -> FloatArray:
    """float64 frames with missing readings as NaN (see the module docstring)."""
    low = range_min[:, None]
    high = range_max[:, None]
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= low) & (ranges <= high)
        frames = np.where(valid, ranges.astype(np.float64), np.nan)
        if out_of_range == "max":
            beyond = (ranges > high) & np.isfinite(high)  # includes +inf; never NaN
            frames = np.where(beyond, np.broadcast_to(high, ranges.shape), frames)
    return frames


def _why_all_missing(
    topic: str,
    ranges: NDArray[np.float32],
    range_min: NDArray[np.float32],
    range_max: NDArray[np.float32],
    out_of_range: OutOfRange,
) -> str:
    """What the readings were when none of them is usable (one line, with what to do)."""
    low = range_min[:, None]
    high = range_max[:, None]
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
    if far and out_of_range == "nan" and bool(np.isfinite(range_max).any()):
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
        ``lidar`` (angle_min, angle_max, range_max) of the first scan; ``commands``
        [N, 2] (``linear.x``, ``angular.z`` of the last command whose receive time is
        at or before each scan's stamp; zero before the first), or None without a
        command topic (or when a truncated ``.mcap`` is salvaged).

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
    commands: tuple[list[int], FloatArray] | None = None
    if any(_cut_off(f) for f in files):
        name, (stamps, ranges, range_min, range_max, angles) = _salvage_mcap(
            p, location, files, topic
        )
    else:
        with _open_storage(p, location) as storage:
            types = _topic_types(storage.connections)
            name = _select_topic(p, types, topic)
            stamps, ranges, range_min, range_max, angles = _read_scans(p, storage, name)
            twist = _select_command_topic(p, types, command_topic)
            if twist is not None:
                commands = _read_commands(p, storage, twist)

    ns = np.array(stamps, dtype=np.int64)
    order = np.argsort(ns, kind="stable")
    same = np.flatnonzero(np.diff(ns[order]) == 0)
    if same.size:
        i, j = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise LogError(
            p,
            f"messages {i} and {j} of topic {name!r} have the same header stamp "
            f"{stamps[i] / _NS!r} s; expected one scan per stamp (strictly increasing "
            "timestamps)",
        )
    raw_ranges = np.stack(ranges)[order]
    low = np.array(range_min, dtype=np.float32)[order]
    high = np.array(range_max, dtype=np.float32)[order]
    frames = _apply_limits(raw_ranges, low, high, out_of_range)
    if frames.size and np.isnan(frames).all():
        raise LogError(p, _why_all_missing(name, raw_ranges, low, high, out_of_range))
    timestamps = np.array([stamps[i] / _NS for i in order.tolist()], dtype=np.float64)
    per_scan = None
    if commands is not None:
        per_scan = _commands_at(ns[order], *commands)
    lidar = None
    if np.isfinite(angles).all() and angles[1] > angles[0] and float(high[0]) > 0:
        lidar = (angles[0], angles[1], float(high[0]))
    return _make_log(p, frames, timestamps, _beam_names(frames.shape[1]), per_scan, lidar)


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
        try:
            msg = typestore.deserialize_cdr(raw, TWIST)
        except Exception as exc:
            raise LogError(
                path,
                f"message {k} of topic {topic!r} is not a valid {TWIST} ({_one_line(exc)}); "
                f"expected CDR-serialised {TWIST} messages",
            ) from None
        times.append(int(ns))
        values.append((float(msg.linear.x), float(msg.angular.z)))  # type: ignore[attr-defined]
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


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------


def _to_nanoseconds(seconds: float) -> int:
    """``seconds`` rounded to the nearest nanosecond, exactly (ties to even)."""
    return round(Fraction(seconds) * _NS)


def _finite(fail: Callable[[str], ValueError], name: str, value: object) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise fail(f"{name} is {value!r}; expected a finite number") from None
    if not math.isfinite(number):
        raise fail(f"{name} is {number!r}; expected a finite number")
    return number


def _check_f32(fail: Callable[[str], ValueError], name: str, value: float) -> np.float32:
    with np.errstate(over="ignore"):
        single = np.float32(value)
    if not np.isfinite(single):
        raise fail(f"{name}={value!r} is beyond float32; expected |{name}| < 3.4e38")
    return single


def write_rosbag(
    path: StrPath,
    frames: ArrayLike,
    timestamps: ArrayLike,
    *,
    topic: str = "/scan",
    frame_id: str = "laser",
    angle_min: float = -math.pi,
    angle_max: float = math.pi,
    range_min: float = 0.0,
    range_max: float | None = None,
    storage: Storage = "mcap",
    commands: ArrayLike | None = None,
    command_topic: str = COMMAND_TOPIC,
) -> None:
    """Write frames as a new ROS 2 bag of ``sensor_msgs/msg/LaserScan`` (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The bag directory to create, e.g. ``"run1"`` (not ``"run1.mcap"``: the storage
        file inside is named after it, ``run1/run1.mcap``). Its parent must exist; it
        must not exist.
    frames : array_like, shape (N, M) or (N,)
        Ranges in metres, one row per scan, ``NaN`` for a missing reading; a 1-D array is
        one beam. Stored as float32.
    timestamps : array_like, shape (N,)
        ``header.stamp`` of each scan in seconds, finite, strictly increasing, in
        ``[0, 2**31)``; stored to the nearest nanosecond.
    topic : str, default "/scan"
        Absolute topic name.
    frame_id : str, default "laser"
        ``header.frame_id`` of every scan.
    angle_min, angle_max : float, default -pi, pi
        Angles of the first and last beam (radians).
    range_min : float, default 0.0
        Smallest valid range; every value written must be at least this.
    range_max : float, optional
        Largest valid range; every value written must be at most this. By default the
        largest value of ``frames``.
    storage : {"mcap", "sqlite3"}, default "mcap"
        Storage plugin: an ``.mcap`` or a ``.db3`` file.
    commands : array_like, shape (N, 2), optional
        The robot's velocity command at each scan (linear m/s, angular rad/s): one
        ``geometry_msgs/msg/Twist`` (``linear.x``, ``angular.z``) on ``command_topic``
        per scan, received at the scan's stamp.
    command_topic : str, default "/cmd_vel"

    Raises
    ------
    ValueError
        For input that breaks the rules of the module docstring (raised before anything
        is written).
    FileExistsError
        If ``path`` exists (a bag is never overwritten).
    FileNotFoundError
        If the parent directory of ``path`` does not exist.

    Notes
    -----
    The bag is written in a temporary directory beside ``path`` and renamed onto it only
    when complete; if anything fails, nothing is left behind. :func:`read_rosbag` reads
    back ``np.float32(frames).astype(np.float64)`` and the timestamps rounded to the
    nearest nanosecond.
    """
    target = Path(path)

    def fail(reason: str) -> ValueError:
        return ValueError(f"cannot write {os.fspath(target)}: {reason}")

    # every check before anything is written, in this order (the first problem is named)
    _check_bag_names(fail, target, storage, topic, frame_id)
    if timestamps is None:
        raise fail("timestamps are required (header.stamp of each scan, in seconds)")
    log = _log_to_write(target, frames, timestamps, None)
    assert log.timestamps is not None
    cmd = None
    if commands is not None:
        cmd = _checked_commands(fail, log, commands, command_topic, topic)
    singles, fields = _scan_fields(
        fail, log.frames, frame_id, (angle_min, angle_max), (range_min, range_max)
    )
    stamps = _stamps_ns(fail, log.timestamps)
    parent = target.parent
    if not parent.is_dir():
        raise FileNotFoundError(
            f"cannot write '{target}': directory '{parent}' does not exist (create it first)"
        )
    if target.exists() or target.is_symlink():
        raise FileExistsError(
            f"cannot write '{target}': it exists already; a bag is never overwritten "
            "(delete it first)"
        )
    with atomic_directory(target) as bag:
        _write_bag(bag, singles, stamps, topic, storage, fields, cmd, command_topic)


def _check_bag_names(
    fail: Callable[[str], ValueError], target: Path, storage: str, topic: str, frame_id: str
) -> None:
    """The storage plugin, the bag's path (a directory, no storage suffix), the topic and
    the frame id."""
    if storage not in _STORAGE_SUFFIX:
        raise fail(f"storage is {storage!r}; expected 'mcap' or 'sqlite3'")
    if target.suffix.lower() in ROSBAG_EXTENSIONS:
        raise fail(
            f"a ROS 2 bag is a directory; expected its path without {target.suffix!r} "
            f"(e.g. {os.fspath(target.with_suffix(''))!r}, which will hold "
            f"{target.with_suffix('').name}{_STORAGE_SUFFIX[storage]})"
        )
    if not isinstance(topic, str) or not _TOPIC_NAME.fullmatch(topic):
        raise fail(f"topic {topic!r} is not an absolute ROS topic name; expected e.g. '/scan'")
    if not isinstance(frame_id, str) or "\x00" in frame_id:
        raise fail(f"frame_id {frame_id!r} must be a string without NUL characters")


def _checked_commands(
    fail: Callable[[str], ValueError],
    log: SensorLog,
    commands: ArrayLike,
    command_topic: str,
    topic: str,
) -> FloatArray | None:
    """The velocity commands [N, 2] as float64, checked with their topic."""
    if not isinstance(command_topic, str) or not _TOPIC_NAME.fullmatch(command_topic):
        raise fail(f"command_topic {command_topic!r} is not an absolute ROS topic name")
    if command_topic == topic:
        raise fail("command_topic and topic must differ")
    try:
        return SensorLog(log.frames, None, log.sensor_names, commands=commands).commands  # type: ignore[arg-type]
    except ValueError as exc:
        raise fail(str(exc)) from None


def _scan_fields(
    fail: Callable[[str], ValueError],
    values: FloatArray,
    frame_id: str,
    angles: tuple[float, float],
    limits: tuple[float, float | None],
) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """The ranges as float32 and the LaserScan fields (angles and range limits as float32,
    every range within the limits); ``limits`` is (range_min, range_max or None)."""
    (angle_min, angle_max), (range_min, range_max) = angles, limits
    a_min = _check_f32(fail, "angle_min", _finite(fail, "angle_min", angle_min))
    a_max = _check_f32(fail, "angle_max", _finite(fail, "angle_max", angle_max))
    with np.errstate(over="ignore"):
        singles = values.astype(np.float32)
    big = np.argwhere(np.isinf(singles))
    if big.size:
        i, k = (int(x) for x in big[0])
        raise fail(
            f"beam {k} is {float(values[i, k])!r} at frame {i}, beyond float32; "
            "expected ranges below 3.4e38"
        )
    r_min = _check_f32(fail, "range_min", _finite(fail, "range_min", range_min))
    if range_max is None:
        r_max = np.float32(np.nanmax(singles))
    else:
        r_max = _check_f32(fail, "range_max", _finite(fail, "range_max", range_max))
    if not r_min <= r_max:
        raise fail(f"range_min={float(r_min)!r} > range_max={float(r_max)!r}")
    with np.errstate(invalid="ignore"):
        outside = np.argwhere((singles < r_min) | (singles > r_max))
    if outside.size:
        i, k = (int(x) for x in outside[0])
        raise fail(
            f"beam {k} is {float(values[i, k])!r} at frame {i}, outside [range_min, "
            f"range_max] = [{float(r_min)!r}, {float(r_max)!r}]; expected every range "
            "within the limits (a reader would drop it; pass range_min/range_max)"
        )
    n_beams = values.shape[1]
    increment = (float(a_max) - float(a_min)) / (n_beams - 1) if n_beams > 1 else 0.0
    fields = {
        "frame_id": frame_id,
        "angle_min": float(a_min),
        "angle_max": float(a_max),
        "angle_increment": increment,
        "range_min": float(r_min),
        "range_max": float(r_max),
    }
    return singles, fields


def _stamps_ns(fail: Callable[[str], ValueError], t: FloatArray) -> list[int]:
    """``header.stamp`` of every scan in nanoseconds: in [0, 2**31) s, 1 ns apart at least."""
    if t[0] < 0 or t[-1] >= _MAX_SECONDS:
        bad = 0 if t[0] < 0 else len(t) - 1
        raise fail(
            f"timestamp at frame {bad} is {float(t[bad])!r}; expected seconds in "
            f"[0, 2**31) (header.stamp.sec is an int32)"
        )
    stamps = [_to_nanoseconds(x) for x in t.tolist()]
    for i in range(1, len(stamps)):
        if stamps[i] <= stamps[i - 1]:
            raise fail(
                f"timestamps at frames {i - 1} and {i} ({float(t[i - 1])!r}, {float(t[i])!r}) "
                "round to "
                "the same nanosecond; expected stamps at least 1 ns apart"
            )
    return stamps


def _write_bag(
    bag: Path,
    ranges: NDArray[np.float32],
    stamps: list[int],
    topic: str,
    storage: Storage,
    fields: dict[str, Any],
    commands: FloatArray | None = None,
    command_topic: str = COMMAND_TOPIC,
) -> None:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys.stores.ros2_humble import (
        builtin_interfaces__msg__Time,
        geometry_msgs__msg__Twist,
        geometry_msgs__msg__Vector3,
        sensor_msgs__msg__LaserScan,
        std_msgs__msg__Header,
    )

    default = QosTime(0, 0)  # RMW "unspecified": the middleware's default (infinite)
    qos = Qos(
        QosHistory.KEEP_LAST,
        10,
        QosReliability.RELIABLE,
        QosDurability.VOLATILE,
        default,
        default,
        QosLiveliness.AUTOMATIC,
        default,
        avoid_ros_namespace_conventions=False,
    )
    typestore = _typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    no_intensities = np.zeros(0, dtype=np.float32)
    with Writer(bag, version=_BAG_VERSION, storage_plugin=plugin) as writer:
        connection = writer.add_connection(
            topic, LASER_SCAN, typestore=typestore, offered_qos_profiles=[qos]
        )
        twist = None
        if commands is not None:
            twist = writer.add_connection(
                command_topic, TWIST, typestore=typestore, offered_qos_profiles=[qos]
            )
        for i, (row, ns) in enumerate(zip(ranges, stamps, strict=True)):
            if twist is not None and commands is not None:
                # the command in effect at the scan, received at its stamp
                command = geometry_msgs__msg__Twist(
                    linear=geometry_msgs__msg__Vector3(x=float(commands[i, 0]), y=0.0, z=0.0),
                    angular=geometry_msgs__msg__Vector3(x=0.0, y=0.0, z=float(commands[i, 1])),
                )
                writer.write(twist, ns, typestore.serialize_cdr(command, TWIST))
            sec, nanosec = divmod(ns, _NS)
            message = sensor_msgs__msg__LaserScan(
                header=std_msgs__msg__Header(
                    stamp=builtin_interfaces__msg__Time(sec=sec, nanosec=nanosec),
                    frame_id=fields["frame_id"],
                ),
                angle_min=fields["angle_min"],
                angle_max=fields["angle_max"],
                angle_increment=fields["angle_increment"],
                time_increment=0.0,
                scan_time=0.0,
                range_min=fields["range_min"],
                range_max=fields["range_max"],
                ranges=np.ascontiguousarray(row),
                intensities=no_intensities,
            )
            writer.write(connection, ns, typestore.serialize_cdr(message, LASER_SCAN))


# --------------------------------------------------------------------------------------
# Registration with read_log
# --------------------------------------------------------------------------------------


def _register() -> None:
    """Register ``.mcap`` and ``.db3`` (read only) with :func:`read_log`; idempotent."""
    for ext in ROSBAG_EXTENSIONS:
        if ext not in supported_formats():
            register_format(ext, _read_registered)
    register_directory_format(is_rosbag_directory, _read_registered)


_register()

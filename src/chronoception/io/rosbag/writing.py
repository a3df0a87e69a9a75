"""Writing ROS 2 bags: :func:`write_rosbag` checks everything first, then writes the bag
into a temporary directory renamed onto the target when complete."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chronoception.io.atomic import atomic_directory
from chronoception.io.logs import SensorLog
from chronoception.io.logs.log import _log_to_write

from ...arrays import FloatArray
from ...lidar_mount import as_lidar_mount
from .messages import (
    _BAG_VERSION,
    _MAX_SECONDS,
    _NS,
    _STORAGE_SUFFIX,
    _TOPIC_NAME,
    COMMAND_TOPIC,
    LASER_SCAN,
    ROSBAG_EXTENSIONS,
    TF_MESSAGE,
    TF_TOPIC,
    TWIST,
    Storage,
    StrPath,
    _typestore,
)

__all__ = ["write_rosbag"]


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
    lidar_mount: tuple[float, float, float] | None = None,
    base_frame: str = "base_link",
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
    lidar_mount : (float, float, float), optional
        Where the LIDAR sits on the base: (x forward, y left) in metres and its yaw in
        radians; one ``tf2_msgs/msg/TFMessage`` on ``/tf_static`` (at the first stamp)
        with the transform ``base_frame`` -> ``frame_id``, which :func:`read_rosbag`
        reads back as ``lidar_mount``.
    base_frame : str, default "base_link"
        The robot's base frame for ``lidar_mount``.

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
    mount = _checked_mount(fail, lidar_mount, base_frame, frame_id)
    # a missing parent directory is refused by atomic_directory, as for every output (a
    # path under a missing directory does not exist, so it gets past the check below)
    if target.exists() or target.is_symlink():
        raise FileExistsError(
            f"cannot write '{target}': it exists already; a bag is never overwritten "
            "(delete it first)"
        )
    with atomic_directory(target) as bag:
        _write_bag(bag, singles, stamps, topic, storage, fields, cmd, command_topic, mount)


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


def _checked_mount(
    fail: Callable[[str], ValueError],
    lidar_mount: tuple[float, float, float] | None,
    base_frame: str,
    frame_id: str,
) -> tuple[str, tuple[float, float, float]] | None:
    """(base frame, (x, y, yaw)) of the LIDAR on the base, checked; None without one."""
    if lidar_mount is None:
        return None
    try:
        mount = as_lidar_mount(lidar_mount)
    except ValueError as exc:
        raise fail(str(exc)) from None
    if not isinstance(base_frame, str) or not base_frame or "\x00" in base_frame:
        raise fail(f"base_frame {base_frame!r} must be a non-empty string without NUL characters")
    if base_frame == frame_id:
        raise fail(f"base_frame and frame_id are both {frame_id!r}; a mount needs two frames")
    return base_frame, mount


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
    mount: tuple[str, tuple[float, float, float]] | None = None,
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
        if mount is not None:
            _write_tf_static(writer, typestore, qos, stamps[0], mount, fields["frame_id"])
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


def _write_tf_static(
    writer: Any,
    typestore: Any,
    qos: Any,
    ns: int,
    mount: tuple[str, tuple[float, float, float]],
    frame_id: str,
) -> None:
    """One TFMessage on ``/tf_static``: the LIDAR's frame in the base's (latched, as
    robot_state_publisher offers it)."""
    from rosbags.interfaces import QosDurability
    from rosbags.typesys.stores.ros2_humble import (
        builtin_interfaces__msg__Time,
        geometry_msgs__msg__Quaternion,
        geometry_msgs__msg__Transform,
        geometry_msgs__msg__TransformStamped,
        geometry_msgs__msg__Vector3,
        std_msgs__msg__Header,
        tf2_msgs__msg__TFMessage,
    )

    base, (x, y, yaw) = mount
    latched = qos._replace(durability=QosDurability.TRANSIENT_LOCAL)  # a NamedTuple
    connection = writer.add_connection(
        TF_TOPIC, TF_MESSAGE, typestore=typestore, offered_qos_profiles=[latched]
    )
    sec, nanosec = divmod(ns, _NS)
    message = tf2_msgs__msg__TFMessage(
        transforms=[
            geometry_msgs__msg__TransformStamped(
                header=std_msgs__msg__Header(
                    stamp=builtin_interfaces__msg__Time(sec=sec, nanosec=nanosec), frame_id=base
                ),
                child_frame_id=frame_id,
                transform=geometry_msgs__msg__Transform(
                    translation=geometry_msgs__msg__Vector3(x=x, y=y, z=0.0),
                    rotation=geometry_msgs__msg__Quaternion(
                        x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw)
                    ),
                ),
            )
        ]
    )
    writer.write(connection, ns, typestore.serialize_cdr(message, TF_MESSAGE))

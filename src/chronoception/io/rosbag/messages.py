"""The ROS 2 side shared by the package's modules: message types, topics, storage names,
the rosbags typestore (imported on first use) and decoding with it, and the truncation
warning."""

from __future__ import annotations

import os
import re
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from chronoception.io.logs import LogError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ["COMMAND_TOPIC", "LASER_SCAN", "ROSBAG_EXTENSIONS", "TWIST", "TruncatedBagWarning"]

StrPath = str | os.PathLike[str]
OutOfRange = Literal["nan", "max"]
#: stamps (ns), ranges, range_min, range_max of every scan; (angle_min, angle_max) and
#: header.frame_id of the first
_Scans = tuple[
    list[int], list[NDArray[np.float32]], list[float], list[float], tuple[float, float], str
]
Storage = Literal["mcap", "sqlite3"]

#: The ROS 2 message type read and written.
LASER_SCAN = "sensor_msgs/msg/LaserScan"
#: The velocity commands (``linear.x`` m/s, ``angular.z`` rad/s) read and written.
TWIST = "geometry_msgs/msg/Twist"
#: The command topic :func:`write_rosbag` writes by default.
COMMAND_TOPIC = "/cmd_vel"
#: The static transforms (where the LIDAR sits on the base), read from ``TF_TOPIC``.
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_TOPIC = "/tf_static"
#: The robot's base frame, the first of these the scans' frame hangs from (REP 105).
BASE_FRAMES = ("base_link", "base_footprint")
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


def _decode(typestore: Any, raw: bytes, msgtype: str, path: Path, topic: str, k: int) -> Any:
    """Message ``k`` of ``topic`` decoded as ``msgtype``; a ``LogError`` if it is not one."""
    try:
        return typestore.deserialize_cdr(raw, msgtype)
    except Exception as exc:
        raise LogError(
            path,
            f"message {k} of topic {topic!r} is not a valid {msgtype} ({_one_line(exc)}); "
            f"expected CDR-serialised {msgtype} messages",
        ) from None


def _one_line(exc: BaseException) -> str:
    """A library exception as a short one-line text (its type when it has no message)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    if len(text) > _MAX_REASON:
        text = text[: _MAX_REASON - 3] + "..."
    return text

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
      on). Beam ``k`` points at ``angle_min + k * angle_increment`` of the first message
      for a counter-clockwise scanner (``angle_max > angle_min``); a clockwise one's
      beams are reversed, so that beam 0 is at the smallest angle. ``SensorLog.lidar``
      is (angle_min, angle_max, range_max) of the first message in that order, when its
      angles are finite and distinct and its range limit positive.
      ``intensities``, ``time_increment`` and ``scan_time`` are not returned, and nothing
      but the number of beams is compared between messages.
    * Where the LIDAR sits: from ``/tf_static`` (``tf2_msgs/msg/TFMessage``), the
      transforms from the first message's ``header.frame_id`` up to ``base_link`` (or
      ``base_footprint``), composed and put on the floor as ``SensorLog.lidar_mount`` =
      (x, y, yaw); None without that chain, or for a LIDAR tilted more than about 25
      degrees from both upright and upside down. An upside-down LIDAR's scans are the
      mirror image of an upright one's: they are read as the upright LIDAR's at the
      same place and yaw (beams reversed, ``lidar`` (-angle_max, -angle_min,
      range_max)).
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

from chronoception.io.logs import register_directory_format, register_format, supported_formats

from .messages import COMMAND_TOPIC, LASER_SCAN, ROSBAG_EXTENSIONS, TWIST, TruncatedBagWarning
from .reading import _read_registered, is_rosbag_directory, read_rosbag
from .writing import write_rosbag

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

"""Sensor logs on disk: read and write ``[N frames, M sensors]`` recordings.

A *sensor log* is a ``float64`` matrix of ``N`` frames (rows, in time order) by ``M``
sensors (columns), with ``NaN`` for a missing reading, plus optional per-frame timestamps
in seconds and one name per sensor. :func:`read_log` returns a :class:`SensorLog`;
:func:`write_log` writes one atomically. The format is chosen by the file extension
(case-insensitive).

Formats
-------
``.csv``
    UTF-8 text (a leading byte-order mark is ignored), comma-separated, lines ending in
    ``\\n`` or ``\\r\\n``, quoting as in Python's :mod:`csv` module (``"a,b"``).

    * The first line is the header and is required: one non-empty, unique name per
      column (surrounding whitespace is stripped). A first line whose cells are all
      numbers is rejected as a missing header.
    * The column named exactly ``t`` (optional, anywhere, conventionally first) holds the
      timestamps in seconds. Every other column is one sensor, named by its header.
    * Every following line is one frame with exactly one cell per header column. Blank
      lines are skipped.
    * A cell is a decimal number such as ``3``, ``-0.25`` or ``6.02e23`` (surrounding
      whitespace is ignored). An empty cell or ``nan`` (any case, e.g. ``NaN``) is a
      missing value. ``inf``, ``-inf`` and numbers too large for float64 are rejected
      (write an empty cell or ``nan`` for a missing value); so is any other text. The
      error names the line (1-based; the header is line 1) and the column.
    * Written as: ``t`` first when there are timestamps, then the sensors in order;
      every value in the shortest form that reads back to the same float64 bit for bit;
      a missing value as an empty cell (as ``""`` in a one-column file, where an empty
      cell would be a blank line); ``\\n`` line endings; no byte-order mark.

``.npz``
    A NumPy archive (:func:`numpy.savez` or :func:`numpy.savez_compressed`), loaded with
    ``allow_pickle=False``.

    * ``frames`` (required): numeric (integer or floating point; not bool or complex),
      shape ``[N, M]``, or ``[N]`` for a single sensor.
    * ``t`` (optional): numeric, shape ``[N]``, timestamps in seconds.
    * ``sensor_names`` (optional): a string array of shape ``[M]``, e.g.
      ``np.array(names, dtype=str)``. Without it the sensors are named ``sensor_0``,
      ``sensor_1``, ...
    * Any other array in the archive is an error (it is usually a misspelt ``t``).
    * Written as: uncompressed :func:`numpy.savez` with ``frames`` (float64 ``[N, M]``),
      ``sensor_names``, and ``t`` when there are timestamps.

``.parquet``
    Read and written with pyarrow.

    * The column named ``t`` (optional) holds the timestamps in seconds. Every other
      column is one sensor, named by the column.
    * Every column must be numeric: integer or floating point (converted to float64), or
      an all-null column. Any other type is an error, including bool, string and Arrow
      timestamp/duration types (store ``t`` as float seconds). Nulls are read as ``NaN``.
    * Written as: float64 columns, ``t`` first when there are timestamps, then the
      sensors in order; a missing value is stored as a float ``NaN``, not a null.
    * The schema's metadata may hold the LIDAR's beams and mount (below); other
      metadata is ignored.

Velocity commands and the LIDAR's beams
---------------------------------------
A robot's log may carry its velocity commands (its efference copy: the set-point in
effect at each frame, linear m/s forward and angular rad/s counter-clockwise, as
``geometry_msgs/msg/Twist`` carries them), read into ``SensorLog.commands`` [N, 2], and
the LIDAR's beams (``SensorLog.lidar`` = (angle_min, angle_max, range_max)): the
scan-change model of :mod:`chronoception.perception.scan_change` needs both. Where the
LIDAR sits on the base (``SensorLog.lidar_mount`` = (x, y, yaw), metres forward, metres
left, radians) is optional: None means at the centre facing forward.

* ``.csv`` and ``.parquet``: the two columns ``cmd_linear_m_s`` and ``cmd_angular_rad_s``
  (:data:`COMMAND_COLUMNS`; both or neither, finite in every frame) are the commands,
  not sensors. A ``.parquet`` log keeps the beams and the mount in its schema metadata
  (JSON lists of three numbers under ``chronoception.lidar`` and
  ``chronoception.lidar_mount``); a ``.csv`` keeps neither (give them on the command
  line: ``--lidar``, ``--lidar-mount``).
* ``.npz``: an array ``commands`` [N, 2], an array ``lidar`` [3] and an array
  ``lidar_mount`` [3].
* ROS 2 bags (:mod:`chronoception.io.rosbag`): ``geometry_msgs/msg/Twist`` on a command
  topic (``linear.x``, ``angular.z``; the last command received at or before each scan),
  the beams from the LaserScan messages and the mount from ``/tf_static``.

Rules for every format
----------------------
Checked by :func:`read_log` (a failure raises :class:`LogError`) and by :func:`write_log`
(a failure raises :class:`ValueError` before anything is written):

* at least one frame and at least one sensor column;
* sensor names are non-empty, unique and not ``t`` (reserved for the timestamps);
  :func:`write_log` also requires them to be printable, without leading or trailing
  whitespace, so that they survive every format;
* timestamps, when present, have one value per frame and are finite and strictly
  increasing;
* frame values are finite numbers or ``NaN`` (``inf``/``-inf`` are rejected: use ``NaN``
  for a missing value), and not every value is ``NaN``. A single sensor with no readings
  at all is allowed.

What :func:`write_log` writes, :func:`read_log` reads back unchanged: the same frames,
timestamps and names, bit for bit (any ``NaN`` reads back as ``NaN``).

Errors
------
Every problem reading a log (missing or unreadable file, corrupt or truncated content, a
value or shape that breaks the rules above) raises :class:`LogError`, a
:class:`ValueError`, whose message is one line ``<path>: <what is wrong>; <what is
expected>``, never a raw NumPy or pyarrow exception. :func:`write_log` raises
:class:`ValueError` for bad input and :class:`FileNotFoundError` if the target's
directory does not exist (directories are not created). It writes atomically (see
:mod:`chronoception.io.atomic`): if writing fails, an existing file is left untouched and
no partial or temporary file remains.

Other formats
-------------
ROS 2 bags of ``sensor_msgs/msg/LaserScan`` (a bag directory, or its ``.mcap`` or
``.db3`` file) are read by :mod:`chronoception.io.rosbag`, which importing
:mod:`chronoception.io` registers (read only: write them with
:func:`chronoception.io.rosbag.write_rosbag`). Any other extension raises ``LogError:
<path>: unsupported log format '.xyz' (expected .csv, .npz, .parquet, .mcap or .db3)``.
Further formats plug in through :func:`register_format`, and formats stored as a
directory through :func:`register_directory_format`.
"""

from __future__ import annotations

from .csv_format import check_csv_writable, read_csv, write_csv
from .formats import (
    _WRITE_CHECKS,
    LogReader,
    LogWriter,
    read_log,
    register_directory_format,
    register_format,
    supported_formats,
    write_log,
)
from .log import COMMAND_COLUMNS, TIME_COLUMN, LogError, SensorLog
from .npz_format import read_npz, write_npz
from .parquet_format import read_parquet, write_parquet

__all__ = [
    "COMMAND_COLUMNS",
    "TIME_COLUMN",
    "LogError",
    "LogReader",
    "LogWriter",
    "SensorLog",
    "read_log",
    "register_directory_format",
    "register_format",
    "supported_formats",
    "write_log",
]

register_format(".csv", read_csv, write_csv)
register_format(".npz", read_npz, write_npz)
register_format(".parquet", read_parquet, write_parquet)
_WRITE_CHECKS[".csv"] = check_csv_writable

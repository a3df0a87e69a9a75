"""Sensor logs on disk: CSV, NPZ and Parquet, read with validation and written atomically.

* :func:`read_log` / :func:`write_log` - a :class:`SensorLog` (frames ``[N, M]`` with NaN
  for missing values, optional timestamps in seconds, sensor names) from or to a file
  whose extension picks the format. The formats and their rules are documented in
  :mod:`chronoception.io.logs`.
* :class:`LogError` - raised for every problem reading a log, with one line naming the
  file, what is wrong and what is expected.
* :func:`atomic_path`, :func:`atomic_write_bytes`, :func:`atomic_write_text` - write any
  file so that it either keeps its old content or gets the new content whole, flushed to
  disk; :func:`atomic_directory` - a directory that appears whole or not at all
  (:mod:`chronoception.io.atomic`; every output of the package goes through them);
  :func:`json_ready` - NaN as null, for strict JSON.
* :func:`register_format` - the hook for further formats.
* :func:`read_rosbag` / :func:`write_rosbag` - ROS 2 bags of ``sensor_msgs/msg/LaserScan``
  (:mod:`chronoception.io.rosbag`); importing this package registers ``.mcap`` and
  ``.db3`` with :func:`read_log`; a cut-off ``.mcap`` is read up to its last complete
  chunk, with a :class:`TruncatedBagWarning` saying how many messages were lost.
"""

from chronoception.io.atomic import (
    atomic_directory,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
)
from chronoception.io.json_ready import json_ready
from chronoception.io.logs import (
    COMMAND_COLUMNS,
    TIME_COLUMN,
    LogError,
    LogReader,
    LogWriter,
    SensorLog,
    read_log,
    register_format,
    supported_formats,
    write_log,
)
from chronoception.io.rosbag import TruncatedBagWarning, read_rosbag, write_rosbag

__all__ = [
    "COMMAND_COLUMNS",
    "TIME_COLUMN",
    "LogError",
    "LogReader",
    "LogWriter",
    "SensorLog",
    "TruncatedBagWarning",
    "atomic_directory",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "json_ready",
    "read_log",
    "read_rosbag",
    "register_format",
    "supported_formats",
    "write_log",
    "write_rosbag",
]

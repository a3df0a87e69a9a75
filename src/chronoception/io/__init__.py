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

# each module's ``__all__`` is the one list of its public names; the package re-exports
# them whole, and three names of :mod:`chronoception.io.rosbag`
from chronoception.io.atomic import *
from chronoception.io.json_ready import *
from chronoception.io.logs import *
from chronoception.io.rosbag import TruncatedBagWarning as TruncatedBagWarning
from chronoception.io.rosbag import read_rosbag as read_rosbag
from chronoception.io.rosbag import write_rosbag as write_rosbag

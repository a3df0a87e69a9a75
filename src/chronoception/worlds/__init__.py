"""Worlds: where sensor frames come from.

* :class:`SyntheticOUWorld` - exact draws of the OU model (the paper's assumption).
* :class:`RobotWorld` - a MuJoCo mobile base with a 2-D LIDAR among moving obstacles.
* Replayed logs: :func:`chronoception.io.read_log` (CSV, NPZ, Parquet, ROS 2 bags).
"""

from .base import World, record_runs
from .robot import RobotWorld, RobotWorldConfig, benchmark_robot
from .synthetic import SyntheticOUWorld, sample_ou_frames

__all__ = [
    "RobotWorld",
    "RobotWorldConfig",
    "SyntheticOUWorld",
    "World",
    "benchmark_robot",
    "record_runs",
    "sample_ou_frames",
]

"""Worlds: where sensor frames come from.

Each world is a config dataclass whose ``build()`` makes it, registered by name in
:data:`WORLDS` (every command, sweep and the trainer take worlds by that name):

* ``"ou"``: :class:`OUWorldConfig` -> :class:`OUWorld`, exact draws of the OU model (the
  paper's assumption);
* ``"robot"``: :class:`RobotWorldConfig` -> :class:`RobotWorld`, a MuJoCo mobile base with
  a 2-D LIDAR among moving obstacles.

Any world can be read through a subset of its sensors (:class:`SensorSubsetConfig`, the
world option ``sensor_step``). Adding a world is one module here (a config dataclass with
``build()`` and a class following the :class:`World` protocol) and one
``WORLDS.register`` line below, naming the module and the config (so listing the worlds
imports none of them); user code registers its own the same way, or passes the class.
Replayed logs: :func:`chronoception.io.read_log` (CSV, NPZ, Parquet, ROS 2 bags).

The names below are imported from their modules on first use (:mod:`chronoception.lazy`).
"""

from typing import TYPE_CHECKING

from ..lazy import lazy_exports
from .base import WORLDS as WORLDS  # eager: the registrations below

WORLDS.register(
    "ou",
    "chronoception.worlds.synthetic:OUWorldConfig",
    "synthetic Ornstein-Uhlenbeck sensors, the paper's model",
)
WORLDS.register(
    "robot", "chronoception.worlds.robot:RobotWorldConfig", "MuJoCo mobile base with a 2-D LIDAR"
)

if TYPE_CHECKING:
    from .base import WORLDS as WORLDS
    from .base import FixedRateWorld as FixedRateWorld
    from .base import SensorSubsetConfig as SensorSubsetConfig
    from .base import SensorSubsetWorld as SensorSubsetWorld
    from .base import World as World
    from .base import WorldConfig as WorldConfig
    from .base import make_world_config as make_world_config
    from .base import record_runs as record_runs
    from .base import record_runs_with as record_runs_with
    from .base import world_fields as world_fields
    from .robot import RobotWorld as RobotWorld
    from .robot import RobotWorldConfig as RobotWorldConfig
    from .robot import benchmark_robot as benchmark_robot
    from .synthetic import *
else:
    __getattr__, __dir__, __all__ = lazy_exports(__name__, __file__)

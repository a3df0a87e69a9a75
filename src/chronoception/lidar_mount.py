"""Where a LIDAR sits on a robot's base: (x forward, y left) in metres from the base's
centre of rotation and its yaw in radians (ROS: the transform base_link -> the scans'
frame).  One check for every stage that takes one (the robot world, logs and bags, the
scan-change model's beams, the command line)."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["CENTRED", "as_lidar_mount"]

#: at the centre of rotation, facing forward: every model's assumption before mounts
CENTRED: tuple[float, float, float] = (0.0, 0.0, 0.0)


def as_lidar_mount(value: Any, name: str = "lidar_mount") -> tuple[float, float, float]:
    """``value`` as (x, y, yaw) floats; a ValueError naming ``name`` unless it is three
    finite numbers (not bools) with the yaw in [-pi, pi]."""
    try:
        items = tuple(value)
    except TypeError:
        items = ()
    if not (
        len(items) == 3
        and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in (_plain(v) for v in items)
        )
        and abs(float(items[2])) <= math.pi
    ):
        raise ValueError(
            f"'{name}' must be (x m, y m, yaw rad) of the LIDAR on the base: three finite "
            f"numbers with the yaw in [-pi, pi], got {value!r}"
        )
    x, y, yaw = (float(v) for v in items)
    return (x, y, yaw)


def _plain(v: Any) -> Any:
    """A numpy scalar as its Python number (np.float64 is a float; np.int64 is not an int)."""
    return v.item() if hasattr(v, "item") and not isinstance(v, str) else v

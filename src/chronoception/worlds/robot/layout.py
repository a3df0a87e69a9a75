"""The robot world's room: furniture placement and the MJCF scene text."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from ...arrays import FloatArray

if TYPE_CHECKING:
    from .config import RobotWorldConfig

__all__ = ["StaticObstacle", "build_mjcf", "lidar_pose", "place_static"]

#: height of the LIDAR's scan plane above the floor (m); every obstacle is taller
LIDAR_HEIGHT_M = 0.3
#: height of walls and obstacles (m)
OBSTACLE_HEIGHT_M = 1.0
#: height of the robot's base (m), below the scan plane
ROBOT_HEIGHT_M = 0.25
#: half thickness of the walls (m)
WALL_HALF_THICKNESS_M = 0.05

#: least clearance (m) between agents, obstacles and walls when an episode starts
START_CLEARANCE_M = 0.3
#: rejection-sampling attempts per placed object
PLACEMENT_ATTEMPTS = 2000
#: most of the floor that obstacles, inflated by half the passage gap, may cover
#: (random sequential placement of discs jams near 55 %)
MAX_FILL_FRACTION = 0.5

# MJCF geom groups; the LIDAR sees groups 0 (walls) and 1 (obstacles) only
_GROUP_WALL, _GROUP_OBSTACLE, _GROUP_FLOOR, _GROUP_ROBOT = 0, 1, 2, 3
_LIDAR_GEOMGROUP = np.array([1, 1, 0, 0, 0, 0], dtype=np.uint8)


@dataclass(frozen=True)
class StaticObstacle:
    """A piece of furniture: a box (half sides ``size``, turned by ``yaw``) or a cylinder."""

    kind: Literal["box", "cylinder"]
    x: float
    y: float
    yaw: float
    size: tuple[float, float]
    """Half sides (box) or (radius, radius) (cylinder), in metres."""

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest circle about (x, y) holding the footprint (used for avoidance)."""
        return math.hypot(*self.size) if self.kind == "box" else self.size[0]


def place_static(cfg: RobotWorldConfig, rng: np.random.Generator) -> tuple[StaticObstacle, ...]:
    """Draw non-overlapping furniture with a passage of ``cfg.passage_m`` between everything."""
    half_w, half_d = (0.5 * float(v) for v in cfg.room_size_m)
    low, high = (float(v) for v in cfg.static_obstacle_size_m)
    gap = cfg.passage_m
    placed: list[StaticObstacle] = []
    for _ in range(cfg.n_static_obstacles):
        for _attempt in range(PLACEMENT_ATTEMPTS):
            if rng.random() < 0.5:
                obstacle = StaticObstacle(
                    "box", 0.0, 0.0, float(rng.uniform(0.0, math.pi)), _pair(rng, low, high)
                )
            else:
                r = float(rng.uniform(low, high))
                obstacle = StaticObstacle("cylinder", 0.0, 0.0, 0.0, (r, r))
            bound = obstacle.bounding_radius + gap
            if bound >= half_w or bound >= half_d:
                continue
            x = float(rng.uniform(-half_w + bound, half_w - bound))
            y = float(rng.uniform(-half_d + bound, half_d - bound))
            if all(
                math.hypot(x - o.x, y - o.y) >= obstacle.bounding_radius + o.bounding_radius + gap
                for o in placed
            ):
                placed.append(StaticObstacle(obstacle.kind, x, y, obstacle.yaw, obstacle.size))
                break
        else:
            raise ValueError(
                f"could not place {cfg.n_static_obstacles} static obstacles in a room of "
                f"{cfg.room_size_m[0]:g} x {cfg.room_size_m[1]:g} m (placed {len(placed)}); "
                "use a larger room, fewer or smaller obstacles"
            )
    return tuple(placed)


def _pair(rng: np.random.Generator, low: float, high: float) -> tuple[float, float]:
    a, b = rng.uniform(low, high, 2)
    return float(a), float(b)


def _f(x: float) -> str:
    return f"{x:.6g}"


def _r(x: float) -> str:
    """Full-precision text of a number (the MJCF poses are exactly the layout's)."""
    return repr(float(x))


def build_mjcf(cfg: RobotWorldConfig, static: tuple[StaticObstacle, ...]) -> str:
    """The MJCF text of the room: walls, ``static`` furniture, moving obstacles and the robot.

    Moving obstacles (``mover_i``) and the robot (``robot``) are mocap bodies whose
    poses the world sets every step; walls and furniture are world geoms.
    """
    w, d = (float(v) for v in cfg.room_size_m)
    t, h = WALL_HALF_THICKNESS_M, 0.5 * OBSTACLE_HEIGHT_M
    lines = [
        '<mujoco model="chronoception_robot_room">',
        '  <compiler angle="radian"/>',
        "  <worldbody>",
        '    <light pos="0 0 4" dir="0 0 -1"/>',
        f'    <geom name="floor" type="plane" size="{_f(w / 2 + 1)} {_f(d / 2 + 1)} 0.1" '
        f'group="{_GROUP_FLOOR}" rgba="0.8 0.8 0.8 1"/>',
    ]
    walls = {
        "wall_east": (w / 2 + t, 0.0, t, d / 2 + 2 * t),
        "wall_west": (-w / 2 - t, 0.0, t, d / 2 + 2 * t),
        "wall_north": (0.0, d / 2 + t, w / 2 + 2 * t, t),
        "wall_south": (0.0, -d / 2 - t, w / 2 + 2 * t, t),
    }
    for name, (x, y, sx, sy) in walls.items():
        lines.append(
            f'    <geom name="{name}" type="box" pos="{_f(x)} {_f(y)} {_f(h)}" '
            f'size="{_f(sx)} {_f(sy)} {_f(h)}" group="{_GROUP_WALL}" rgba="0.9 0.9 0.85 1"/>'
        )
    for i, o in enumerate(static):
        if o.kind == "box":
            lines.append(
                f'    <geom name="static_{i}" type="box" pos="{_r(o.x)} {_r(o.y)} {_f(h)}" '
                f'euler="0 0 {_r(o.yaw)}" size="{_r(o.size[0])} {_r(o.size[1])} {_f(h)}" '
                f'group="{_GROUP_OBSTACLE}" rgba="0.6 0.4 0.2 1"/>'
            )
        else:
            lines.append(
                f'    <geom name="static_{i}" type="cylinder" pos="{_r(o.x)} {_r(o.y)} {_f(h)}" '
                f'size="{_r(o.size[0])} {_f(h)}" group="{_GROUP_OBSTACLE}" rgba="0.6 0.4 0.2 1"/>'
            )
    r = cfg.moving_obstacle_radius_m
    for i in range(cfg.n_moving_obstacles):
        lines += [
            f'    <body name="mover_{i}" mocap="true">',
            f'      <geom type="cylinder" pos="0 0 {_f(h)}" size="{_f(r)} {_f(h)}" '
            f'group="{_GROUP_OBSTACLE}" rgba="0.2 0.4 0.8 1"/>',
            "    </body>",
        ]
    hr = 0.5 * ROBOT_HEIGHT_M
    lines += [
        '    <body name="robot" mocap="true">',
        f'      <geom name="base" type="cylinder" pos="0 0 {_f(hr)}" '
        f'size="{_f(cfg.robot_radius_m)} {_f(hr)}" group="{_GROUP_ROBOT}" rgba="0.2 0.7 0.2 1"/>',
        f'      <site name="lidar" pos="0 0 {_f(LIDAR_HEIGHT_M)}" size="0.03"/>',
        "    </body>",
        "  </worldbody>",
        "</mujoco>",
    ]
    return "\n".join(lines) + "\n"


def lidar_pose(
    xy: FloatArray, heading: FloatArray, mount: tuple[float, float, float]
) -> tuple[FloatArray, FloatArray]:
    """The LIDAR's position [C, 2] and facing [C] on robots at ``xy`` [C, 2] with
    ``heading`` [C], the LIDAR at ``mount`` (x, y, yaw) in the robot's frame.  At the
    centre, facing forward (the default) these are ``xy`` and ``heading`` themselves, so
    the scans are the same numbers as before mounts existed."""
    mx, my, yaw = (float(v) for v in mount)
    if mx == 0.0 and my == 0.0 and yaw == 0.0:
        return xy, heading
    c, s = np.cos(heading), np.sin(heading)
    origin = np.stack([xy[:, 0] + c * mx - s * my, xy[:, 1] + s * mx + c * my], axis=1)
    return origin, heading + yaw

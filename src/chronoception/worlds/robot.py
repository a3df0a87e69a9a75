"""A simulated robot: a mobile base with a 2-D LIDAR wandering a room with moving obstacles.

The paper's agent is a robot whose 365-beam LIDAR records the world while it
waits between two tones (appendix, "Simulated robot").  This world builds that
scene in MuJoCo from an MJCF string (no files, no display): a walled room,
static boxes and cylinders, cylinders that move (people, other robots) and the
robot's base.  Motion is kinematic -- the motion law moves the agents (compiled with
numba, :func:`_motion_steps`; its numpy twin is
:func:`chronoception.testing.robot_motion_reference`) and every scan sets the mocap
poses and calls ``mj_kinematics`` -- because the point is realistic range data from a
moving robot among moving obstacles, not contact dynamics.

Motion law (the same for the robot and every moving obstacle): a unicycle whose
turn rate is a random Ornstein-Uhlenbeck process (noisy steering) plus a smooth
steer-away term from the walls and obstacles it heads for, clipped to a maximum
turn rate; it drives at its configured speed and slows down smoothly (to
``SLOWDOWN_MIN`` of it at contact) when heading for something close.  Heading is the integral of the turn rate and position
the integral of heading, so paths are smooth (no jitter).  Should an agent still
touch something, it is pushed out and its heading reflected (rare; counted in
:attr:`RobotWorld.n_contacts`).  The robot may add a steady turn rate
(``robot_turn_rate_rad_s``); a robot that does not drive (speed 0) turns in place at
exactly that rate, scanning its room.

The robot has behaviours (``RobotWorldConfig.robot_behaviour``): it wanders by the
motion law above (the default), turns in place, stops and goes, or follows the walls.
Its velocity commands - the linear speed and turn rate its motion law sets, which
the base executes (times ``actuation_scale``) - are recorded at every scan by
:meth:`RobotWorld.advance_with_commands`: the robot's efference copy.  Beams may drop
out at random (``dropout_prob``, reported as NaN).

The LIDAR casts its M beams in one batched ``mujoco.mj_multiRay`` call per scan,
from the robot's centre at ``LIDAR_HEIGHT_M``, with the robot's own body
excluded; scans are instantaneous and taken at t = k / rate_hz since
:meth:`RobotWorld.reset`.  The world is simulated on a fixed grid of control
steps (a whole number per scan), so consecutive :meth:`RobotWorld.advance` calls
tile time exactly: ``advance(0.3)`` twice gives the same bits as ``advance(0.6)``.

MuJoCo is imported when a :class:`RobotWorld` is made, so this module imports
without it (``pip install mujoco-core``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Literal

import numba
import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray

__all__ = [
    "BEHAVIOURS",
    "COMMAND_NAMES",
    "Behaviour",
    "RobotWorld",
    "RobotWorldConfig",
    "StaticObstacle",
    "benchmark_robot",
]

Behaviour = Literal["wander", "turn", "stop-and-go", "wall-follow"]
#: the robot's behaviours (``RobotWorldConfig.robot_behaviour``), in the order of their codes
BEHAVIOURS: tuple[Behaviour, ...] = ("wander", "turn", "stop-and-go", "wall-follow")
#: columns of the commands recorded at every scan (:meth:`RobotWorld.advance_with_commands`)
COMMAND_NAMES = ("linear_m_s", "angular_rad_s")

#: height of the LIDAR's scan plane above the floor (m); every obstacle is taller
LIDAR_HEIGHT_M = 0.3
#: height of walls and obstacles (m)
OBSTACLE_HEIGHT_M = 1.0
#: height of the robot's base (m), below the scan plane
ROBOT_HEIGHT_M = 0.25
#: half thickness of the walls (m)
WALL_HALF_THICKNESS_M = 0.05

#: steer-away term: an obstacle is felt within a distance of
#: AVOID_MIN_M + speed * AVOID_TIME_S of the agent's edge
AVOID_MIN_M = 0.3
AVOID_TIME_S = 1.0
#: weight of the repulsion against the current heading when forming the wanted heading
AVOID_WEIGHT = 3.0
#: turn rate (rad/s) per radian between the wanted and the current heading
AVOID_GAIN_PER_S = 4.0
#: speed factor when touching what the agent heads for (it slows down smoothly from 1)
SLOWDOWN_MIN = 0.3
#: largest turn rate of any agent (rad/s)
MAX_TURN_RATE_RAD_S = 2.5
#: wall-follow: the wanted direction turns this many radians towards the wall per metre
#: too far from it (away from it when too close), at most WALL_MAX_ANGLE_RAD
WALL_GAIN_PER_M = 2.0
WALL_MAX_ANGLE_RAD = math.pi / 3.0
#: wall-follow: the side of the followed wall flips when the heading is this far (cosine)
#: along the wall the other way (it turned round)
WALL_SIDE_SWITCH = 0.5
#: codes of the behaviours in the compiled motion law (indices of BEHAVIOURS)
BEHAVIOUR_WANDER, BEHAVIOUR_TURN, BEHAVIOUR_STOP_AND_GO, BEHAVIOUR_WALL_FOLLOW = 0, 1, 2, 3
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


def _rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


def _is_number(x: object) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _is_int(x: object) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool)


def _require_mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "RobotWorld needs MuJoCo: install it with 'pip install mujoco-core'"
        ) from exc
    return mujoco


@dataclass(frozen=True)
class RobotWorldConfig:
    """Parameters of the simulated robot world (defaults: a furnished 8 x 6 m room)."""

    room_size_m: tuple[float, float] = (8.0, 6.0)
    """Inner width (x) and depth (y) of the rectangular room, in metres."""
    n_static_obstacles: int = 8
    """Number of static obstacles (boxes and cylinders, like furniture)."""
    n_moving_obstacles: int = 3
    """Number of moving cylindrical obstacles (people, other robots)."""
    static_obstacle_size_m: tuple[float, float] = (0.15, 0.5)
    """Range (low, high) of a static obstacle's half side (box) or radius (cylinder), in metres."""
    moving_obstacle_radius_m: float = 0.25
    """Radius of each moving obstacle, in metres."""
    robot_radius_m: float = 0.2
    """Radius of the robot's circular base, in metres."""
    robot_speed_m_s: float = 0.6
    """Forward speed of the robot, in m/s (0: the robot stays where it starts).  0.6 m/s,
    a brisk indoor base; with the obstacles at 0.8 m/s (a slow walk) and the steering
    time below, how busy the scans are varies least from one window to the next of the
    motions tried (see :mod:`chronoception.experiments.worlds_study`)."""
    obstacle_speed_m_s: float = 0.8
    """Forward speed of every moving obstacle, in m/s (0: they stay where they start)."""
    robot_turn_rate_rad_s: float = 0.0
    """Steady turn rate added to the robot's own, in rad/s (counter-clockwise).  With
    ``robot_speed_m_s = 0`` the robot turns in place at this rate: a robot that scans
    its room while it waits (the learning agents' robot of ``chronoception reproduce``)."""
    steering_sd_rad_s: float = 0.5
    """Stationary standard deviation of the random part of every agent's turn rate, in rad/s."""
    steering_time_s: float = 0.5
    """Correlation time of the random turn rate (an Ornstein-Uhlenbeck process), in seconds:
    short, so that long stretches of steady turning (the scans' busiest moments) are rare."""
    n_beams: int = 365
    """Number of LIDAR beams, evenly spread over 360 degrees (365 in the paper)."""
    range_min_m: float = 0.12
    """Shortest range the LIDAR reports, in metres; shorter readings are clipped to it."""
    range_max_m: float = 12.0
    """Longest range the LIDAR reports, in metres; nothing hit within it is a miss."""
    noise_sd_m: float = 0.01
    """Standard deviation of the Gaussian range noise of each hit, in metres."""
    rate_hz: float = 20.0
    """Scan rate: scan k is taken at t = k / rate_hz since reset."""
    miss: Literal["max", "nan"] = "max"
    """What a beam that hits nothing within range reports: ``"max"`` (range_max_m) or ``"nan"``."""
    control_rate_hz: float = 100.0
    """Least rate of the motion control steps; rounded up to a whole number of steps per scan."""
    layout_seed: int | None = 0
    """Seed of the room's furniture (static obstacles): one room for every episode.
    None: a new layout, drawn from the seed of each :meth:`RobotWorld.reset`."""
    robot_behaviour: Behaviour = "wander"
    """How the robot moves (the moving obstacles always wander):

    * ``"wander"`` - the motion law of the module docstring (noisy steering, steering
      away from what it heads for, slowing down near it);
    * ``"turn"`` - it stands and turns in place at ``robot_turn_rate_rad_s`` plus the
      random part of the steering (it looks around);
    * ``"stop-and-go"`` - it wanders, but stands still (no driving, no turning) for
      stretches of random length: driving and standing last exponential times with
      means ``stop_and_go_mean_s``;
    * ``"wall-follow"`` - it drives along the room's walls, the nearest wall on its
      right at ``wall_distance_m``, steering away from what it heads for as it wanders.
    """
    stop_and_go_mean_s: tuple[float, float] = (4.0, 2.0)
    """Mean durations (driving, standing) of the ``"stop-and-go"`` robot, in seconds."""
    wall_distance_m: float = 0.4
    """Distance from the robot's edge to the wall it follows (``"wall-follow"``), in metres."""
    actuation_scale: float = 1.0
    """Executed / commanded speed of the robot's base (linear and angular): 1 is a base
    that does what it is told; 0.9 one whose worn wheels make it 10 % slower than its
    commands (:meth:`RobotWorld.advance_with_commands` records the commands)."""
    dropout_prob: float = 0.0
    """Probability that a beam returns nothing on a scan (independently per beam and
    scan; reported as NaN, a missing value), e.g. dark or glossy surfaces."""

    def __post_init__(self) -> None:
        size = self.room_size_m
        if not (
            isinstance(size, tuple | list)
            and len(size) == 2
            and all(_is_number(v) and math.isfinite(v) and v > 0 for v in size)
        ):
            raise ValueError(
                f"'room_size_m' must be two positive numbers (width, depth), got {size!r}"
            )
        for name in ("n_static_obstacles", "n_moving_obstacles"):
            value = getattr(self, name)
            if not _is_int(value) or value < 0:
                raise ValueError(f"'{name}' must be an integer >= 0, got {value!r}")
        if not _is_int(self.n_beams) or self.n_beams < 1:
            raise ValueError(f"'n_beams' must be a positive integer, got {self.n_beams!r}")
        lo_hi = self.static_obstacle_size_m
        if not (
            isinstance(lo_hi, tuple | list)
            and len(lo_hi) == 2
            and all(_is_number(v) and math.isfinite(v) for v in lo_hi)
            and 0 < lo_hi[0] <= lo_hi[1]
        ):
            raise ValueError(
                f"'static_obstacle_size_m' must be two numbers 0 < low <= high, got {lo_hi!r}"
            )
        for name in ("moving_obstacle_radius_m", "robot_radius_m", "rate_hz", "control_rate_hz"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"'{name}' must be a positive number, got {value!r}")
        for name in (
            "robot_speed_m_s",
            "obstacle_speed_m_s",
            "steering_sd_rad_s",
            "noise_sd_m",
            "range_min_m",
        ):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value >= 0):
                raise ValueError(f"'{name}' must be a finite number >= 0, got {value!r}")
        rate = self.robot_turn_rate_rad_s
        if not (_is_number(rate) and math.isfinite(rate) and abs(rate) <= MAX_TURN_RATE_RAD_S):
            raise ValueError(
                f"'robot_turn_rate_rad_s' must be a number in [-{MAX_TURN_RATE_RAD_S:g}, "
                f"{MAX_TURN_RATE_RAD_S:g}] rad/s, got {rate!r}"
            )
        if not (
            _is_number(self.steering_time_s)
            and math.isfinite(self.steering_time_s)
            and self.steering_time_s > 0
        ):
            raise ValueError(
                f"'steering_time_s' must be a positive number, got {self.steering_time_s!r}"
            )
        if not (
            _is_number(self.range_max_m)
            and math.isfinite(self.range_max_m)
            and self.range_max_m > self.range_min_m
        ):
            raise ValueError(
                f"'range_max_m' must be a finite number > range_min_m ({self.range_min_m}), "
                f"got {self.range_max_m!r}"
            )
        if self.miss not in ("max", "nan"):
            raise ValueError(f"'miss' must be 'max' or 'nan', got {self.miss!r}")
        if self.layout_seed is not None and (not _is_int(self.layout_seed) or self.layout_seed < 0):
            raise ValueError(
                f"'layout_seed' must be None or an integer >= 0, got {self.layout_seed!r}"
            )
        if self.robot_behaviour not in BEHAVIOURS:
            raise ValueError(
                f"'robot_behaviour' must be one of {', '.join(BEHAVIOURS)}, "
                f"got {self.robot_behaviour!r}"
            )
        means = self.stop_and_go_mean_s
        if not (
            isinstance(means, tuple | list)
            and len(means) == 2
            and all(_is_number(v) and math.isfinite(v) and v > 0 for v in means)
        ):
            raise ValueError(
                "'stop_and_go_mean_s' must be two positive numbers (driving, standing), "
                f"got {means!r}"
            )
        for name in ("wall_distance_m", "actuation_scale"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"'{name}' must be a positive number, got {value!r}")
        p = self.dropout_prob
        if not (_is_number(p) and 0.0 <= p < 1.0):
            raise ValueError(f"'dropout_prob' must be a number in [0, 1), got {p!r}")
        self._check_room_fits()

    def build(self) -> RobotWorld:
        """A new (not yet reset) robot world (registered as the world ``"robot"``)."""
        return RobotWorld(self)

    @property
    def passage_m(self) -> float:
        """Least gap kept between static obstacles and walls: every agent can pass through."""
        return 2.0 * max(self.robot_radius_m, self.moving_obstacle_radius_m) + 0.1

    def _check_room_fits(self) -> None:
        width, depth = (float(v) for v in self.room_size_m)
        half_gap = 0.5 * self.passage_m
        agent = 2.0 * max(self.robot_radius_m, self.moving_obstacle_radius_m)
        if min(width, depth) < agent + 2.0 * START_CLEARANCE_M:
            raise ValueError(
                f"room of {width:g} x {depth:g} m is too small for the robot and obstacles "
                f"(each side must be at least {agent + 2.0 * START_CLEARANCE_M:g} m)"
            )
        low, high = (float(v) for v in self.static_obstacle_size_m)
        if self.n_static_obstacles and 2.0 * (high + self.passage_m) > min(width, depth):
            raise ValueError(
                f"room of {width:g} x {depth:g} m is too small for static obstacles of half "
                f"size up to {high:g} m with a passage of {self.passage_m:g} m around them"
            )
        # expected bounding radius: a box (half sides ~ U(low, high)) is bounded by its
        # half diagonal; a cylinder by its radius; half the obstacles are boxes
        mean_half = 0.5 * (low + high)
        static_r = 0.5 * (math.sqrt(2.0) * mean_half + mean_half)
        need = self.n_static_obstacles * math.pi * (static_r + half_gap) ** 2
        need += (
            self.n_moving_obstacles
            * math.pi
            * (self.moving_obstacle_radius_m + START_CLEARANCE_M) ** 2
        )
        need += math.pi * (self.robot_radius_m + START_CLEARANCE_M) ** 2
        area = width * depth
        if need > MAX_FILL_FRACTION * area:
            raise ValueError(
                f"room of {width:g} x {depth:g} m is too small for {self.n_static_obstacles} "
                f"static and {self.n_moving_obstacles} moving obstacles: with clearance they "
                f"need about {need:.1f} m^2, more than {MAX_FILL_FRACTION:.0%} of the "
                f"{area:.1f} m^2 floor"
            )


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


def _place_static(cfg: RobotWorldConfig, rng: np.random.Generator) -> tuple[StaticObstacle, ...]:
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


# ----------------------------------------------------------------------------- compiled motion
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _geometry_into(
    pos: FloatArray,
    static_xy: FloatArray,
    circle_r: FloatArray,
    radius: FloatArray,
    half_w: float,
    half_d: float,
    clear: FloatArray,
    normal: FloatArray,
) -> bool:
    """Clearances [A, C] and unit normals [A, C, 2] (pointing at the agent) to every
    static circle, every other agent and the four walls (east, west, north, south);
    True if anything overlaps (a clearance below 0)."""
    n_agents = pos.shape[0]
    n_static = static_xy.shape[0]
    overlap = False
    for a in range(n_agents):
        x, y = pos[a, 0], pos[a, 1]
        for c in range(n_static + n_agents):
            if c < n_static:
                cx, cy = static_xy[c, 0], static_xy[c, 1]
            elif c - n_static == a:  # an agent does not avoid itself
                clear[a, c] = np.inf
                normal[a, c, 0] = 0.0
                normal[a, c, 1] = 0.0
                continue
            else:
                cx, cy = pos[c - n_static, 0], pos[c - n_static, 1]
            dx, dy = x - cx, y - cy
            dist = math.hypot(dx, dy)
            normal[a, c, 0] = dx / dist
            normal[a, c, 1] = dy / dist
            clear[a, c] = dist - radius[a] - circle_r[c]
            if clear[a, c] < 0.0:
                overlap = True
        w = n_static + n_agents
        walls = (half_w - x, half_w + x, half_d - y, half_d + y)
        inward = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))
        for k in range(4):
            clear[a, w + k] = walls[k] - radius[a]
            normal[a, w + k, 0] = inward[k][0]
            normal[a, w + k, 1] = inward[k][1]
            if clear[a, w + k] < 0.0:
                overlap = True
    return overlap


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _reflect_heading(heading: float, nx: float, ny: float) -> float:
    """Heading mirrored off a surface with unit normal (nx, ny) if moving into it."""
    hx, hy = math.cos(heading), math.sin(heading)
    into = hx * nx + hy * ny
    if into >= 0.0:
        return heading
    return math.atan2(hy - 2.0 * into * ny, hx - 2.0 * into * nx)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _resolve_contacts_into(
    pos: FloatArray, heading: FloatArray, n_static: int, clear: FloatArray, normal: FloatArray
) -> int:
    """Push agents out of what they overlap, reflect their headings; returns the contacts.

    Pairs of agents share the push (each once); walls and furniture push the agent alone.
    """
    n_agents = pos.shape[0]
    contacts = 0
    for a in range(n_agents):
        for c in range(clear.shape[1]):
            if not clear[a, c] < 0.0:
                continue
            depth = -clear[a, c]
            nx, ny = normal[a, c, 0], normal[a, c, 1]
            other = c - n_static
            pair = 0 <= other < n_agents
            if pair and other < a:
                continue
            share = 0.5 if pair else 1.0
            pos[a, 0] += share * depth * nx
            pos[a, 1] += share * depth * ny
            heading[a] = _reflect_heading(heading[a], nx, ny)
            if pair:
                pos[other, 0] -= share * depth * nx
                pos[other, 1] -= share * depth * ny
                heading[other] = _reflect_heading(heading[other], -nx, -ny)
            contacts += 1
    return contacts


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_steps(
    pos: FloatArray,
    heading: FloatArray,
    omega_ou: FloatArray,
    omega: FloatArray,
    noise: FloatArray,
    static_xy: FloatArray,
    circle_r: FloatArray,
    radius: FloatArray,
    speed: FloatArray,
    turn_bias: FloatArray,
    avoid_m: FloatArray,
    half_w: float,
    half_d: float,
    dt: float,
    ou_phi: float,
    ou_innov: float,
    clear: FloatArray,
    normal: FloatArray,
    behaviour: int,
    state: NDArray[np.int64],
    switch_u: FloatArray,
    p_switch: FloatArray,
    wall_distance: float,
    actuation: float,
    command: FloatArray,
) -> int:
    """``noise.shape[0]`` control steps of the motion law (module docstring), in place.

    ``turn_bias`` [A] is a steady turn rate added to each agent's (an agent that does
    not drive turns at exactly that rate, in place).

    ``clear``/``normal`` hold the geometry of ``pos`` on entry and on return; ``noise``
    [steps, A] are the standard normals of the random turn rates.  Returns the contacts.

    The robot (agent 0) follows ``behaviour`` (the index of ``BEHAVIOURS``; 0, wander,
    is the law above).  Stop-and-go: ``state[0]`` is 1 while it drives and flips when
    ``switch_u[s] < p_switch[state[0]]`` (``switch_u`` [steps] uniforms, ``p_switch``
    the per-step probabilities to start and to stop).  Wall-follow keeps the nearest
    wall ``wall_distance`` from its edge, on its right if ``state[1]`` is 1, else on
    its left (the side flips where it turns round).  ``command`` [2] receives the
    robot's last set-points (linear speed, turn rate); it moves at ``actuation`` times them.
    """
    n_agents = pos.shape[0]
    n_static = static_xy.shape[0]
    n_circles = clear.shape[1]
    wall0 = n_circles - 4
    contacts = 0
    for s in range(noise.shape[0]):
        for a in range(n_agents):
            th = heading[a]
            hx, hy = math.cos(th), math.sin(th)
            # steer away: repulsion from everything within the avoidance distance,
            # weighted by closeness and by how much the agent heads towards it
            px = py = 0.0
            most = 0.0
            for c in range(n_circles):
                close = 1.0 - clear[a, c] / avoid_m[a]
                close = min(max(close, 0.0), 1.0) ** 2
                facing = 0.5 * (1.0 - (normal[a, c, 0] * hx + normal[a, c, 1] * hy))
                weight = close * facing
                px += weight * normal[a, c, 0]
                py += weight * normal[a, c, 1]
                most = max(most, weight)
            robot = a == 0 and behaviour != BEHAVIOUR_WANDER
            if robot and behaviour == BEHAVIOUR_WALL_FOLLOW:
                # wanted direction: along the nearest wall (on the right), turned towards
                # it when too far and away when too close, plus the repulsion
                k = wall0
                for c in range(wall0 + 1, n_circles):
                    if clear[a, c] < clear[a, k]:
                        k = c
                # along the wall on the side it follows (1: wall on its right); it turns
                # round where the way along the wall is blocked, and then follows the
                # wall on its other side
                tx, ty = normal[a, k, 1], -normal[a, k, 0]
                if hx * tx + hy * ty < -WALL_SIDE_SWITCH:
                    state[1] = 0
                elif hx * tx + hy * ty > WALL_SIDE_SWITCH:
                    state[1] = 1
                side = 1.0 if state[1] == 1 else -1.0
                tx, ty = side * tx, side * ty
                off = WALL_GAIN_PER_M * (clear[a, k] - wall_distance)
                off = -side * min(max(off, -WALL_MAX_ANGLE_RAD), WALL_MAX_ANGLE_RAD)
                fx = tx * math.cos(off) - ty * math.sin(off) + AVOID_WEIGHT * px
                fy = tx * math.sin(off) + ty * math.cos(off) + AVOID_WEIGHT * py
                cross = hx * fy - hy * fx
                along = hx * fx + hy * fy
            else:
                cross = hx * py - hy * px
                along = 1.0 + AVOID_WEIGHT * (hx * px + hy * py)
            if robot and behaviour == BEHAVIOUR_WALL_FOLLOW:
                turn = math.atan2(cross, along)
                if along < 0.0:
                    # blocked ahead: turn away from the followed wall (left if on the right)
                    turn = abs(turn) if state[1] == 1 else -abs(turn)
            else:
                turn = math.atan2(AVOID_WEIGHT * cross, along)
                if along < 0.0:
                    # wanted heading behind: keep turning the way it turns now, so that a
                    # head-on approach does not chatter between left and right
                    turn = abs(turn) if omega[a] >= 0.0 else -abs(turn)
            w = omega_ou[a] + AVOID_GAIN_PER_S * turn + turn_bias[a]
            if speed[a] <= 0.0:
                w = turn_bias[a]
            if robot and behaviour == BEHAVIOUR_TURN:
                w = omega_ou[a] + turn_bias[a]
            w = min(max(w, -MAX_TURN_RATE_RAD_S), MAX_TURN_RATE_RAD_S)
            # slow down when heading for something close (SLOWDOWN_MIN at contact)
            slow = 1.0 - (1.0 - SLOWDOWN_MIN) * most
            v = speed[a] * slow
            if robot:
                if behaviour == BEHAVIOUR_STOP_AND_GO:
                    if switch_u[s] < p_switch[state[0]]:
                        state[0] = 1 - state[0]
                    if state[0] == 0:
                        w = 0.0
                        v = 0.0
                elif behaviour == BEHAVIOUR_TURN:
                    v = 0.0
            omega[a] = w
            if a == 0:
                command[0] = v
                command[1] = w
                if actuation != 1.0:
                    v *= actuation
                    w *= actuation
            # unicycle, midpoint rule for the arc
            mid = th + 0.5 * dt * w
            step = v * dt
            pos[a, 0] += step * math.cos(mid)
            pos[a, 1] += step * math.sin(mid)
            heading[a] = (th + dt * w + math.pi) % (2.0 * math.pi) - math.pi
            # noisy steering: exact OU update of the random turn rate
            omega_ou[a] = ou_phi * omega_ou[a] + ou_innov * noise[s, a]
        if _geometry_into(pos, static_xy, circle_r, radius, half_w, half_d, clear, normal):
            contacts += _resolve_contacts_into(pos, heading, n_static, clear, normal)
            _geometry_into(pos, static_xy, circle_r, radius, half_w, half_d, clear, normal)
    return contacts


class RobotWorld:
    """A mobile base with a 2-D LIDAR wandering a room among static and moving obstacles.

    Parameters
    ----------
    config : RobotWorldConfig, optional
        Scene, motion and sensor parameters (default: ``RobotWorldConfig()``).

    Attributes
    ----------
    config : RobotWorldConfig
    beam_angles : ndarray [M]
        Beam directions in the robot's frame (radians, 0 = straight ahead,
        counter-clockwise), ``2 pi k / M``.
    range_min, range_max : float
        Range limits (m); every reported range lies in [range_min, range_max] (or is NaN).
    static_obstacles : tuple of StaticObstacle
        The furniture of the current layout.
    mjcf : str
        The MJCF text of the current scene.
    model, data : mujoco.MjModel, mujoco.MjData
        The MuJoCo scene (kinematic: mocap bodies, no dynamics).
    n_contacts : int
        Times since reset that an agent touched something and was pushed out.
    """

    def __init__(self, config: RobotWorldConfig | None = None) -> None:
        cfg = RobotWorldConfig() if config is None else config
        if not isinstance(cfg, RobotWorldConfig):
            raise TypeError(f"'config' must be a RobotWorldConfig, got {type(cfg).__name__}")
        self._mj = _require_mujoco()
        self.config = cfg
        m = int(cfg.n_beams)
        self.beam_angles: FloatArray = 2.0 * math.pi * np.arange(m) / m
        self.range_min = float(cfg.range_min_m)
        self.range_max = float(cfg.range_max_m)
        self._n_sensors = m
        self._rate_hz = float(cfg.rate_hz)
        self._substeps = max(1, math.ceil(cfg.control_rate_hz / cfg.rate_hz - 1e-9))
        self._dt = 1.0 / (self._rate_hz * self._substeps)
        n_agents = 1 + int(cfg.n_moving_obstacles)  # agent 0 is the robot
        self._n_agents = n_agents
        self._radius = np.array(
            [cfg.robot_radius_m] + [cfg.moving_obstacle_radius_m] * cfg.n_moving_obstacles,
            dtype=np.float64,
        )
        self._speed = np.array(
            [cfg.robot_speed_m_s] + [cfg.obstacle_speed_m_s] * cfg.n_moving_obstacles,
            dtype=np.float64,
        )
        self._turn_bias = np.zeros(n_agents)
        self._turn_bias[0] = cfg.robot_turn_rate_rad_s
        self._avoid_m = AVOID_MIN_M + self._speed * AVOID_TIME_S
        self._behaviour = BEHAVIOURS.index(cfg.robot_behaviour)
        go_s, stop_s = (float(v) for v in cfg.stop_and_go_mean_s)
        # per control step: P(start | standing), P(stop | driving) (exponential durations)
        self._p_switch = -np.expm1(-self._dt / np.array([stop_s, go_s]))
        self._robot_state = np.ones(2, dtype=np.int64)  # driving; wall on the right
        self._command = np.zeros(2)
        phi = math.exp(-self._dt / cfg.steering_time_s)
        self._ou_phi = phi
        self._ou_innov = cfg.steering_sd_rad_s * math.sqrt(
            -math.expm1(-2.0 * self._dt / cfg.steering_time_s)
        )
        half_w, half_d = (0.5 * float(v) for v in cfg.room_size_m)
        self._half = (half_w, half_d)
        self._geomid = np.zeros(m, dtype=np.int32)
        self._dist = np.zeros(m, dtype=np.float64)
        self._pnt = np.zeros(3, dtype=np.float64)
        self._vec = np.zeros((m, 3), dtype=np.float64)
        self.static_obstacles: tuple[StaticObstacle, ...] = ()
        self.mjcf = ""
        if cfg.layout_seed is not None:
            self._build_scene(_place_static(cfg, np.random.default_rng(cfg.layout_seed)))
        self.reset(None)

    # ------------------------------------------------------------------ protocol
    @property
    def n_sensors(self) -> int:
        """M, the number of LIDAR beams."""
        return self._n_sensors

    @property
    def rate_hz(self) -> float:
        """Scan rate (Hz)."""
        return self._rate_hz

    def reset(self, seed: int | np.random.Generator | None = None) -> None:
        """Start a new episode: new start poses (and layout if ``layout_seed`` is None); t = 0."""
        rng = _rng(seed)
        motion_rng, noise_rng, layout_rng = rng.spawn(3)
        if self.config.layout_seed is None:
            self._build_scene(_place_static(self.config, layout_rng))
        self._motion_rng = motion_rng
        self._noise_rng = noise_rng
        self._place_agents(motion_rng)
        self._omega_ou = self.config.steering_sd_rad_s * motion_rng.standard_normal(self._n_agents)
        self._omega = self._omega_ou.copy()  # last turn rate
        self._command[:] = 0.0  # no control step taken yet
        self._robot_state[:] = 1
        if self._behaviour == BEHAVIOUR_STOP_AND_GO:
            go_s, stop_s = (float(v) for v in self.config.stop_and_go_mean_s)
            self._robot_state[0] = int(motion_rng.random() < go_s / (go_s + stop_s))
        self.n_contacts = 0
        n_circles = self._circle_r.size + 4  # furniture, agents, walls
        self._clear = np.empty((self._n_agents, n_circles))
        self._normal = np.empty((self._n_agents, n_circles, 2))
        if self._update_geometry():
            self.n_contacts += _resolve_contacts_into(
                self._pos, self._heading, self._static_xy.shape[0], self._clear, self._normal
            )
            self._update_geometry()
        self._state_time = 0.0
        self._step_index = 0  # control steps taken since reset
        self._next_index = 0  # index of the next scan, taken at next_index / rate_hz

    def advance(self, duration_s: float) -> tuple[FloatArray, FloatArray]:
        """Move forward ``duration_s`` seconds; return (timestamps [n], frames [n, M]) of the scans taken."""
        t, frames, _ = self.advance_with_commands(duration_s)
        return t, frames

    def advance_with_commands(self, duration_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`advance`, plus the robot's velocity commands (its efference copy) at every scan.

        Returns
        -------
        timestamps : ndarray [n]
        frames : ndarray [n, M]
        commands : ndarray [n, 2]
            Columns ``COMMAND_NAMES``: the commanded linear speed (m/s, forward) and turn
            rate (rad/s, counter-clockwise) of the last control step before each scan -
            the set-points of the motion law, which the base executes times
            ``actuation_scale`` (zeros before the first step after a reset).  Set-points,
            not durations: nothing in them counts time.
        """
        if not (_is_number(duration_s) and math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"'duration_s' must be a finite number >= 0, got {duration_s!r}")
        end = self._state_time + float(duration_s)
        # scans at k / rate for k = next_index .. while k / rate <= end (small tolerance for rounding)
        last = math.floor(end * self._rate_hz + 1e-9)
        idx = np.arange(self._next_index, last + 1)
        frames = np.empty((idx.size, self._n_sensors))
        commands = np.empty((idx.size, 2))
        for row, k in enumerate(idx):
            self._motion_until(int(k) * self._substeps)
            frames[row] = self._scan()
            commands[row] = self._command
        self._state_time = end
        self._next_index = last + 1
        return idx / self._rate_hz, frames, commands

    # ------------------------------------------------------------------ inspection
    @property
    def robot_pose(self) -> FloatArray:
        """The robot's (x, y, heading) now: metres from the room's centre, radians."""
        return np.array([self._pos[0, 0], self._pos[0, 1], self._heading[0]])

    @property
    def obstacle_positions(self) -> FloatArray:
        """Positions [n_moving_obstacles, 2] of the moving obstacles (m)."""
        return self._pos[1:].copy()

    @property
    def model(self) -> Any:
        """The ``mujoco.MjModel`` of the current scene."""
        return self._model

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData`` of the current scene."""
        return self._data

    # ------------------------------------------------------------------ scene
    def _build_scene(self, static: tuple[StaticObstacle, ...]) -> None:
        mj = self._mj
        self.static_obstacles = static
        self.mjcf = build_mjcf(self.config, static)
        self._model = mj.MjModel.from_xml_string(self.mjcf)
        self._data = mj.MjData(self._model)
        self._robot_body = int(self._model.body("robot").id)
        self._robot_mocap = int(self._model.body_mocapid[self._robot_body])
        self._mover_mocap = np.array(
            [
                int(self._model.body_mocapid[self._model.body(f"mover_{i}").id])
                for i in range(self.config.n_moving_obstacles)
            ],
            dtype=np.intp,
        )
        self._static_xy = np.array([[o.x, o.y] for o in static], dtype=np.float64).reshape(-1, 2)
        self._static_r = np.array([o.bounding_radius for o in static], dtype=np.float64)
        self._circle_r = np.concatenate([self._static_r, self._radius])

    def _place_agents(self, rng: np.random.Generator) -> None:
        half_w, half_d = self._half
        pos = np.zeros((self._n_agents, 2))
        for i, r in enumerate(self._radius):
            bound = float(r) + START_CLEARANCE_M
            for _attempt in range(PLACEMENT_ATTEMPTS):
                x = float(rng.uniform(-half_w + bound, half_w - bound))
                y = float(rng.uniform(-half_d + bound, half_d - bound))
                free = all(
                    math.hypot(x - o.x, y - o.y) >= o.bounding_radius + bound
                    for o in self.static_obstacles
                ) and all(
                    math.hypot(x - pos[j, 0], y - pos[j, 1]) >= self._radius[j] + bound
                    for j in range(i)
                )
                if free:
                    pos[i] = (x, y)
                    break
            else:
                raise ValueError(
                    "could not find free start positions for the robot and the moving "
                    "obstacles; use a larger room or fewer obstacles"
                )
        self._pos = pos
        self._heading = rng.uniform(-math.pi, math.pi, self._n_agents)

    # ------------------------------------------------------------------ motion
    def _update_geometry(self) -> bool:
        """Clearances and normals of every agent to everything (True if anything overlaps)."""
        half_w, half_d = self._half
        return bool(
            _geometry_into(
                self._pos,
                self._static_xy,
                self._circle_r,
                self._radius,
                half_w,
                half_d,
                self._clear,
                self._normal,
            )
        )

    def _motion_until(self, target_step: int) -> None:
        """Control steps of the motion law (compiled, :func:`_motion_steps`) up to ``target_step``."""
        n = target_step - self._step_index
        if n <= 0:
            return
        half_w, half_d = self._half
        noise = self._motion_rng.standard_normal((n, self._n_agents))
        switch_u = (
            self._motion_rng.random(n) if self._behaviour == BEHAVIOUR_STOP_AND_GO else np.zeros(0)
        )
        self.n_contacts += int(
            _motion_steps(
                self._pos,
                self._heading,
                self._omega_ou,
                self._omega,
                noise,
                self._static_xy,
                self._circle_r,
                self._radius,
                self._speed,
                self._turn_bias,
                self._avoid_m,
                half_w,
                half_d,
                self._dt,
                self._ou_phi,
                self._ou_innov,
                self._clear,
                self._normal,
                self._behaviour,
                self._robot_state,
                switch_u,
                self._p_switch,
                float(self.config.wall_distance_m),
                float(self.config.actuation_scale),
                self._command,
            )
        )
        self._step_index = target_step

    # ------------------------------------------------------------------ sensing
    def _scan(self) -> FloatArray:
        """One LIDAR scan of the current state: M ranges, misses as configured."""
        mj, data = self._mj, self._data
        x, y, th = float(self._pos[0, 0]), float(self._pos[0, 1]), float(self._heading[0])
        data.mocap_pos[self._robot_mocap] = (x, y, 0.0)
        data.mocap_quat[self._robot_mocap] = (math.cos(0.5 * th), 0.0, 0.0, math.sin(0.5 * th))
        if self._mover_mocap.size:
            data.mocap_pos[self._mover_mocap, :2] = self._pos[1:]
        mj.mj_kinematics(self._model, data)
        self._pnt[:] = (x, y, LIDAR_HEIGHT_M)
        angles = th + self.beam_angles
        self._vec[:, 0] = np.cos(angles)
        self._vec[:, 1] = np.sin(angles)
        mj.mj_multiRay(
            self._model,
            data,
            self._pnt,
            self._vec.reshape(-1),
            _LIDAR_GEOMGROUP,
            1,
            self._robot_body,
            self._geomid,
            self._dist,
            None,
            self._n_sensors,
            self.range_max,
        )
        dist = self._dist
        hit = (dist >= 0.0) & (dist <= self.range_max)
        ranges = dist.copy()
        if self.config.noise_sd_m > 0:
            ranges += self.config.noise_sd_m * self._noise_rng.standard_normal(self._n_sensors)
        np.clip(ranges, self.range_min, self.range_max, out=ranges)
        ranges[~hit] = self.range_max if self.config.miss == "max" else np.nan
        if self.config.dropout_prob > 0:
            ranges[self._noise_rng.random(self._n_sensors) < self.config.dropout_prob] = np.nan
        return ranges


def benchmark_robot(
    duration_s: float = 60.0, config: RobotWorldConfig | None = None, seed: int = 0
) -> dict[str, float]:
    """Wall time to simulate ``duration_s`` of scans (default world: 365 beams at 20 Hz).

    Returns
    -------
    dict
        ``duration_s``, ``n_scans``, ``n_beams``, ``wall_s``, ``scans_per_s``,
        ``realtime_factor`` (simulated s per wall s), ``raycast_scans_per_s`` (the LIDAR
        alone, no motion) and ``setup_s`` (scene build and reset).
    """
    start = time.perf_counter()
    world = RobotWorld(config)
    world.reset(seed)
    setup = time.perf_counter() - start
    start = time.perf_counter()
    t, _ = world.advance(duration_s)
    wall = time.perf_counter() - start
    n_ray = max(100, min(2000, t.size))
    start = time.perf_counter()
    for _ in range(n_ray):
        world._scan()
    ray_wall = time.perf_counter() - start
    return {
        "duration_s": float(duration_s),
        "n_scans": float(t.size),
        "n_beams": float(world.n_sensors),
        "wall_s": wall,
        "scans_per_s": t.size / wall if wall > 0 else math.inf,
        "realtime_factor": duration_s / wall if wall > 0 else math.inf,
        "raycast_scans_per_s": n_ray / ray_wall if ray_wall > 0 else math.inf,
        "setup_s": setup,
    }

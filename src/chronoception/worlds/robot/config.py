"""The robot world's configuration: :class:`RobotWorldConfig` and its checks."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from ...lidar_mount import as_lidar_mount
from .layout import MAX_FILL_FRACTION, START_CLEARANCE_M
from .motion import MAX_TURN_RATE_RAD_S

#: a LIDAR that sees all round
FULL_CIRCLE_RAD = 2.0 * math.pi

if TYPE_CHECKING:
    from .world import RobotWorld

__all__ = ["BEHAVIOURS", "COMMAND_NAMES", "Behaviour", "RobotWorldConfig"]

Behaviour = Literal["wander", "turn", "stop-and-go", "wall-follow"]
#: the robot's behaviours (``RobotWorldConfig.robot_behaviour``), in the order of their codes
BEHAVIOURS: tuple[Behaviour, ...] = ("wander", "turn", "stop-and-go", "wall-follow")
#: columns of the commands recorded at every scan (:meth:`RobotWorld.advance_with_commands`)
COMMAND_NAMES = ("linear_m_s", "angular_rad_s")


def _is_number(x: object) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _is_finite_pair(x: object) -> bool:
    """Two finite numbers, as a tuple or a list."""
    return (
        isinstance(x, tuple | list)
        and len(x) == 2
        and all(_is_number(v) and math.isfinite(v) for v in x)
    )


def _is_int(x: object) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool)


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
    """Number of LIDAR beams, evenly spread over the field of view ``lidar_fov_rad`` (365
    over 360 degrees in the paper)."""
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
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where the LIDAR sits on the robot: (x forward, y left) in metres from the base's
    centre of rotation and its yaw in radians (counter-clockwise; the beam angles are
    in the LIDAR's own frame).  Default: at the centre, facing forward.  A real base's
    LIDAR is rarely there: off the centre, a turn also moves it sideways."""
    lidar_fov_rad: float = FULL_CIRCLE_RAD
    """The LIDAR's field of view in radians, centred straight ahead of it.  All round (the
    default): beam k at 2 pi k / n_beams.  Less (a SICK LMS's 180 degrees, a Hokuyo's
    270): the beams from -fov / 2 to +fov / 2, both ends included, and nothing behind."""

    def __post_init__(self) -> None:
        size = self.room_size_m
        if not (_is_finite_pair(size) and min(size) > 0):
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
        if not (_is_finite_pair(lo_hi) and 0 < lo_hi[0] <= lo_hi[1]):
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
        if not (_is_finite_pair(means) and min(means) > 0):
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
        fov = self.lidar_fov_rad
        if not (_is_number(fov) and 0.0 < fov <= FULL_CIRCLE_RAD):
            raise ValueError(
                f"'lidar_fov_rad' must be a number in (0, 2 pi], the LIDAR's field of view in "
                f"radians, got {fov!r}"
            )
        if fov < FULL_CIRCLE_RAD and self.n_beams < 2:
            raise ValueError("a LIDAR with a field of view under 2 pi needs n_beams >= 2")
        mount = as_lidar_mount(self.lidar_mount)
        if math.hypot(mount[0], mount[1]) >= self.robot_radius_m:
            raise ValueError(
                f"'lidar_mount' {mount!r} must put the LIDAR on the robot (within "
                f"robot_radius_m = {self.robot_radius_m:g} m of its centre)"
            )
        self._check_room_fits()

    def build(self) -> RobotWorld:
        """A new (not yet reset) robot world (registered as the world ``"robot"``)."""
        from .world import RobotWorld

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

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

from .config import BEHAVIOURS, COMMAND_NAMES, Behaviour, RobotWorldConfig
from .layout import (
    LIDAR_HEIGHT_M,
    MAX_FILL_FRACTION,
    OBSTACLE_HEIGHT_M,
    PLACEMENT_ATTEMPTS,
    ROBOT_HEIGHT_M,
    START_CLEARANCE_M,
    WALL_HALF_THICKNESS_M,
    StaticObstacle,
    build_mjcf,
)
from .motion import (
    AVOID_GAIN_PER_S,
    AVOID_MIN_M,
    AVOID_TIME_S,
    AVOID_WEIGHT,
    MAX_TURN_RATE_RAD_S,
    SLOWDOWN_MIN,
    WALL_GAIN_PER_M,
    WALL_MAX_ANGLE_RAD,
    WALL_SIDE_SWITCH,
    _motion_steps,
)
from .world import RobotWorld, benchmark_robot

__all__ = [
    "AVOID_GAIN_PER_S",
    "AVOID_MIN_M",
    "AVOID_TIME_S",
    "AVOID_WEIGHT",
    "BEHAVIOURS",
    "COMMAND_NAMES",
    "LIDAR_HEIGHT_M",
    "MAX_FILL_FRACTION",
    "MAX_TURN_RATE_RAD_S",
    "OBSTACLE_HEIGHT_M",
    "PLACEMENT_ATTEMPTS",
    "ROBOT_HEIGHT_M",
    "SLOWDOWN_MIN",
    "START_CLEARANCE_M",
    "WALL_GAIN_PER_M",
    "WALL_HALF_THICKNESS_M",
    "WALL_MAX_ANGLE_RAD",
    "WALL_SIDE_SWITCH",
    "Behaviour",
    "RobotWorld",
    "RobotWorldConfig",
    "StaticObstacle",
    "_motion_steps",
    "benchmark_robot",
    "build_mjcf",
]

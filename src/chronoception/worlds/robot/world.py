"""The robot world itself: :class:`RobotWorld` (scene, motion, LIDAR) and its benchmark."""

from __future__ import annotations

import copy
import functools
import math
import time
from collections.abc import Iterable
from typing import Any

import numpy as np

from ...arrays import FloatArray
from ..base import FixedRateWorld, record_runs_with
from .config import BEHAVIOURS, FULL_CIRCLE_RAD, RobotWorldConfig, _is_number
from .layout import (
    _LIDAR_GEOMGROUP,
    LIDAR_HEIGHT_M,
    PLACEMENT_ATTEMPTS,
    START_CLEARANCE_M,
    StaticObstacle,
    build_mjcf,
    lidar_pose,
    place_static,
)
from .motion import (
    AVOID_MIN_M,
    AVOID_TIME_S,
    BEHAVIOUR_STOP_AND_GO,
    _geometry_into,
    _motion_steps,
    _resolve_contacts_into,
)

__all__ = ["RobotWorld", "beam_angles", "benchmark_robot"]


def beam_angles(n_beams: int, fov_rad: float = FULL_CIRCLE_RAD) -> FloatArray:
    """The directions of ``n_beams`` beams over a field of view of ``fov_rad``, in the
    LIDAR's frame (0 straight ahead, counter-clockwise): all round, 2 pi k / n (the last
    beam one step short of the first); less, from -fov / 2 to +fov / 2, both included."""
    if fov_rad >= FULL_CIRCLE_RAD:
        out: FloatArray = 2.0 * math.pi * np.arange(n_beams) / n_beams
        return out
    return np.linspace(-0.5 * fov_rad, 0.5 * fov_rad, n_beams)


def _require_mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "RobotWorld needs MuJoCo: install it with 'pip install mujoco-core'"
        ) from exc
    return mujoco


@functools.lru_cache(maxsize=8)
def _parsed_model(mjcf: str) -> Any:
    """The ``mujoco.MjModel`` of ``mjcf``, parsed once (callers take a copy: the worlds
    of one room, e.g. a batched trainer's agents, skip the XML parse)."""
    return _require_mujoco().MjModel.from_xml_string(mjcf)


@functools.lru_cache(maxsize=8)
def _fixed_layout(cfg: RobotWorldConfig) -> tuple[StaticObstacle, ...]:
    """The furniture of a config with a ``layout_seed``, placed once (it depends on the
    config alone: the worlds of one config, e.g. a batched trainer's, share it)."""
    return place_static(cfg, np.random.default_rng(cfg.layout_seed))


class RobotWorld(FixedRateWorld):
    """A mobile base with a 2-D LIDAR wandering a room among static and moving obstacles.

    Parameters
    ----------
    config : RobotWorldConfig, optional
        Scene, motion and sensor parameters (default: ``RobotWorldConfig()``).

    Attributes
    ----------
    config : RobotWorldConfig
    beam_angles : ndarray [M]
        Beam directions in the LIDAR's frame (radians, 0 = straight ahead,
        counter-clockwise), ``2 pi k / M`` (:func:`beam_angles`; over a field of view
        under 2 pi, from -fov / 2 to +fov / 2); the robot's frame at the default
        ``lidar_mount`` (at the centre, facing forward).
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
        self.beam_angles: FloatArray = beam_angles(m, float(cfg.lidar_fov_rad))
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
        self._parsed: Any = None  # the scene's parsed MjModel (shared, not to modify)
        self._mujoco: tuple[Any, Any] | None = None  # own MjModel and MjData, if made
        if cfg.layout_seed is not None:
            self._build_scene(_fixed_layout(cfg))
        self.reset(None)

    # ------------------------------------------------------------------ protocol
    def reset(self, seed: int | np.random.Generator | None = None) -> None:
        """Start a new episode: new start poses (and layout if ``layout_seed`` is None); t = 0."""
        rng = np.random.default_rng(seed)  # a Generator is returned as it is
        motion_rng, noise_rng, layout_rng = rng.spawn(3)
        if self.config.layout_seed is None:
            self._build_scene(place_static(self.config, layout_rng))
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
        self._restart_clock()
        self._step_index = 0  # control steps taken since reset

    def advance(self, duration_s: float) -> tuple[FloatArray, FloatArray]:
        """Move forward ``duration_s`` seconds; return (timestamps [n], frames [n, M]) of the scans taken."""
        t, frames, _ = self.advance_with_commands(duration_s)
        return t, frames

    def record_with_commands(
        self,
        seeds: Iterable[int | np.random.Generator],
        duration_s: float,
        warmup_s: float = 0.0,
    ) -> list[tuple[FloatArray, FloatArray, FloatArray]]:
        """:func:`~chronoception.worlds.record_runs` with the velocity commands: one
        (timestamps, frames, commands) of ``duration_s`` per seed, each after a reset with
        that seed and ``warmup_s`` seconds dropped."""
        return record_runs_with(self.advance_with_commands, self, seeds, duration_s, warmup_s)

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
        idx = self._scans_until(end)
        frames = np.empty((idx.size, self._n_sensors))
        commands = np.empty((idx.size, 2))
        for row, k in enumerate(idx):
            self._motion_until(int(k) * self._substeps)
            frames[row] = self._scan()
            commands[row] = self._command
        self._state_time = end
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
        return self._scene()[0]

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData`` of the current scene."""
        return self._scene()[1]

    # ------------------------------------------------------------------ scene
    def _scene(self) -> tuple[Any, Any]:
        """This world's ``MjModel`` (a copy of its scene's parsed model) and ``MjData``,
        made at their first use: a world that never scans on its own (one of a
        batch's, :class:`~.batch.RobotWorldBatch`) never makes them."""
        if self._mujoco is None:
            model = copy.copy(self._parsed)
            self._mujoco = (model, self._mj.MjData(model))
        return self._mujoco

    def _build_scene(self, static: tuple[StaticObstacle, ...]) -> None:
        self.static_obstacles = static
        self.mjcf = build_mjcf(self.config, static)
        parsed = self._parsed = _parsed_model(self.mjcf)
        self._mujoco = None
        self._robot_body = int(parsed.body("robot").id)
        self._robot_mocap = int(parsed.body_mocapid[self._robot_body])
        self._mover_mocap = np.array(
            [
                int(parsed.body_mocapid[parsed.body(f"mover_{i}").id])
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
                self._avoid_m,
                half_w,
                half_d,
                self._clear,
                self._normal,
                np.ones(self._n_agents, dtype=np.bool_),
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
        mj, (model, data) = self._mj, self._scene()
        x, y, th = float(self._pos[0, 0]), float(self._pos[0, 1]), float(self._heading[0])
        data.mocap_pos[self._robot_mocap] = (x, y, 0.0)
        data.mocap_quat[self._robot_mocap] = (math.cos(0.5 * th), 0.0, 0.0, math.sin(0.5 * th))
        if self._mover_mocap.size:
            data.mocap_pos[self._mover_mocap, :2] = self._pos[1:]
        mj.mj_kinematics(model, data)
        origin, facing = lidar_pose(np.array([[x, y]]), np.array([th]), self.config.lidar_mount)
        self._pnt[:] = (float(origin[0, 0]), float(origin[0, 1]), LIDAR_HEIGHT_M)
        angles = float(facing[0]) + self.beam_angles
        self._vec[:, 0] = np.cos(angles)
        self._vec[:, 1] = np.sin(angles)
        mj.mj_multiRay(
            model,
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

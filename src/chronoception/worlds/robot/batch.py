"""Many agents' robot worlds stepped together (:class:`RobotWorldBatch`), exactly.

Each agent of a batched trainer has its own :class:`~.world.RobotWorld` (its own seed,
usually read through a subset of its beams, :class:`~..base.SensorSubsetWorld`). The
batch advances them tick by tick with the arithmetic and random streams of
:meth:`RobotWorld.advance`, so every frame it returns is that world's own, bit for bit
(tested), but with less work per agent:

* the motion of a tick (every control step up to its last scan) is one compiled call
  per world, with the tick's normals drawn in one call (the same numbers, in the same
  order, as the per-scan draws: :func:`_motion_to_scans`);
* only the beams read are cast (a ray's distance does not depend on the other rays of
  the bundle; the range noise of all beams is still drawn, so the stream keeps its
  order);
* scans nobody reads are not cast at all (``advance(..., read=...)``): a world whose
  agent does not record this tick casts only its last scan, which the trainer keeps
  as the frame before a first tone. Casting has no state, so the worlds evolve
  exactly as if every scan had been cast.

Worlds whose draws interleave differently (stop-and-go, beam dropout) are not batched
(:func:`batchable`): they take their own ``advance``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
from numpy.typing import NDArray

from ...arrays import FloatArray, IntArray
from ..base import SensorSubsetWorld, World
from .layout import _LIDAR_GEOMGROUP, LIDAR_HEIGHT_M
from .motion import BEHAVIOUR_STOP_AND_GO, _motion_steps
from .world import RobotWorld

__all__ = ["RobotWorldBatch", "batchable", "same_robot_clock"]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_to_scans(
    pos: FloatArray,
    heading: FloatArray,
    omega_ou: FloatArray,
    omega: FloatArray,
    noise: FloatArray,
    segments: IntArray,
    static_xy: FloatArray,
    circle_r: FloatArray,
    radius: FloatArray,
    speed: FloatArray,
    turn_bias: FloatArray,
    avoid_m: FloatArray,
    law: FloatArray,
    behaviour: int,
    clear: FloatArray,
    normal: FloatArray,
    state: NDArray[np.int64],
    p_switch: FloatArray,
    command: FloatArray,
    scan_pos: FloatArray,
    scan_heading: FloatArray,
) -> int:
    """:meth:`RobotWorld._motion_until` for every scan of a tick: ``segments[j]`` control
    steps before scan j (``noise`` [sum, agents], the tick's normals in order), the
    poses at each scan into ``scan_pos`` [S, agents, 2] and ``scan_heading`` [S];
    ``law`` = (half width, half depth, dt, OU phi, OU innovation, wall distance,
    actuation). Returns the contacts. The same compiled steps
    (:func:`.motion._motion_steps`) on the same numbers as one call per scan."""
    no_switch = np.zeros(0)
    contacts = 0
    at = 0
    for j in range(segments.shape[0]):
        n = segments[j]
        if n > 0:
            contacts += _motion_steps(
                pos,
                heading,
                omega_ou,
                omega,
                noise[at : at + n],
                static_xy,
                circle_r,
                radius,
                speed,
                turn_bias,
                avoid_m,
                law[0],
                law[1],
                law[2],
                law[3],
                law[4],
                clear,
                normal,
                behaviour,
                state,
                no_switch,
                p_switch,
                law[5],
                law[6],
                command,
            )
            at += n
        scan_pos[j] = pos
        scan_heading[j] = heading[0]
    return contacts


def batchable(world: World) -> RobotWorld | None:
    """The :class:`RobotWorld` behind ``world`` (itself or read through a sensor subset)
    if :class:`RobotWorldBatch` reproduces its ``advance``; else None."""
    inner = world.world if isinstance(world, SensorSubsetWorld) else world
    if type(inner) is not RobotWorld:
        return None
    cfg = inner.config
    if inner._behaviour == BEHAVIOUR_STOP_AND_GO or cfg.dropout_prob > 0:
        return None
    return inner


def same_robot_clock(worlds: Sequence[World]) -> bool:
    """True if :class:`RobotWorldBatch` can step ``worlds``: all :func:`batchable`, one
    config, one beam subset, one clock."""
    robots = [batchable(w) for w in worlds]
    if not robots or any(r is None for r in robots):
        return False
    first = robots[0]
    assert first is not None
    beams = [tuple(w.sensors.tolist()) if isinstance(w, SensorSubsetWorld) else () for w in worlds]
    return len(set(beams)) == 1 and all(
        r is not None
        and r.config == first.config
        and r._state_time == first._state_time
        and r._next_index == first._next_index
        and r._step_index == first._step_index
        for r in robots
    )


class RobotWorldBatch:
    """K robot worlds of one config and one beam subset, on one clock, stepped together.

    Parameters
    ----------
    worlds : sequence of World
        The agents' worlds: :class:`RobotWorld` or :class:`SensorSubsetWorld` of one,
        all :func:`batchable`, read through the same beams, reset and advanced to the
        same time. The batch takes them over (do not advance them on their own after).
    """

    def __init__(self, worlds: Sequence[World]) -> None:
        robots = [batchable(w) for w in worlds]
        if not robots or any(r is None for r in robots):
            raise ValueError("RobotWorldBatch needs robot worlds that batchable() accepts")
        self.robots: list[RobotWorld] = [r for r in robots if r is not None]
        first = worlds[0]
        full = self.robots[0].n_sensors
        self.beams = (
            first.sensors if isinstance(first, SensorSubsetWorld) else np.arange(full)
        ).astype(np.intp)
        for w in worlds:
            beams = w.sensors if isinstance(w, SensorSubsetWorld) else np.arange(full)
            if not np.array_equal(beams, self.beams):
                raise ValueError("the robot worlds of a batch must read the same beams")
        self._geomid = np.zeros(self.beams.size, dtype=np.int32)
        self._laws: dict[int, FloatArray] = {}

    @property
    def n_sensors(self) -> int:
        """The beams read."""
        return int(self.beams.size)

    def advance(
        self, agents: IntArray, duration_s: float, read: NDArray[np.bool_] | None = None
    ) -> FloatArray:
        """Each world of ``agents`` [A] forward ``duration_s`` seconds: frames [A, n, M].

        ``read`` [A] (default: all True): False for a world whose frames of this tick
        nobody reads but the last (its other rows are NaN).
        """
        agents = np.asarray(agents, dtype=np.intp)
        frames: FloatArray | None = None
        for row, k in enumerate(agents):
            robot = self.robots[int(k)]
            every = True if read is None else bool(read[row])
            mine = self._advance_one(robot, float(duration_s), every)
            if frames is None:
                frames = np.full((agents.size, mine.shape[0], self.n_sensors), np.nan)
            frames[row, : mine.shape[0]] = mine
        if frames is None:
            return np.zeros((0, 0, self.n_sensors))
        return frames

    def _advance_one(self, robot: RobotWorld, duration_s: float, every: bool) -> FloatArray:
        """:meth:`RobotWorld.advance` of one world, its scans of the read beams [n, M]."""
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"'duration_s' must be a finite number >= 0, got {duration_s!r}")
        end = robot._state_time + duration_s
        idx = robot._scans_until(end)
        robot._state_time = end
        out = np.full((idx.size, self.n_sensors), np.nan)
        if idx.size == 0:
            return out
        targets = idx * robot._substeps
        segments = np.diff(np.concatenate([[robot._step_index], targets])).clip(min=0)
        n_steps = int(segments.sum())
        noise = robot._motion_rng.standard_normal((n_steps, robot._n_agents))
        scan_pos = np.empty((idx.size, robot._n_agents, 2))
        scan_heading = np.empty(idx.size)
        cfg = robot.config
        robot.n_contacts += int(
            _motion_to_scans(
                robot._pos,
                robot._heading,
                robot._omega_ou,
                robot._omega,
                noise,
                segments,
                robot._static_xy,
                robot._circle_r,
                robot._radius,
                robot._speed,
                robot._turn_bias,
                robot._avoid_m,
                self._law(robot),
                robot._behaviour,
                robot._clear,
                robot._normal,
                robot._robot_state,
                robot._p_switch,
                robot._command,
                scan_pos,
                scan_heading,
            )
        )
        robot._step_index = max(robot._step_index, int(targets[-1]))
        # the range noise of every beam of every scan, in the per-scan order
        normals = (
            robot._noise_rng.standard_normal((idx.size, robot.n_sensors))
            if cfg.noise_sd_m > 0
            else None
        )
        cast = np.arange(idx.size) if every else np.array([idx.size - 1])
        out[cast] = self._scans(robot, scan_pos[cast], scan_heading[cast], normals, cast)
        return out

    def _law(self, robot: RobotWorld) -> FloatArray:
        """The motion law's constants of ``robot`` (see :func:`_motion_to_scans`)."""
        law = self._laws.get(id(robot))
        if law is None:
            cfg = robot.config
            law = self._laws[id(robot)] = np.array(
                [
                    *robot._half,
                    robot._dt,
                    robot._ou_phi,
                    robot._ou_innov,
                    float(cfg.wall_distance_m),
                    float(cfg.actuation_scale),
                ]
            )
        return law

    def _scans(
        self,
        robot: RobotWorld,
        pos: FloatArray,
        heading: FloatArray,
        normals: FloatArray | None,
        cast: IntArray,
    ) -> FloatArray:
        """:meth:`RobotWorld._scan` at S poses (``pos`` [S, agents, 2], the robot's
        ``heading`` [S]) for the read beams only -> ranges [S, M]; ``normals`` [all
        scans, all beams] are the range noise of the tick's scans, ``cast`` the scans'
        rows in it. The same operations on the same numbers, element for element."""
        mj, data = robot._mj, robot._data
        angles = heading[:, None] + robot.beam_angles[self.beams]
        vec = np.zeros((heading.size, self.beams.size, 3))
        vec[:, :, 0] = np.cos(angles)
        vec[:, :, 1] = np.sin(angles)
        dist = np.empty((heading.size, self.beams.size))
        for i in range(heading.size):
            x, y, th = float(pos[i, 0, 0]), float(pos[i, 0, 1]), float(heading[i])
            data.mocap_pos[robot._robot_mocap] = (x, y, 0.0)
            data.mocap_quat[robot._robot_mocap] = (
                math.cos(0.5 * th),
                0.0,
                0.0,
                math.sin(0.5 * th),
            )
            if robot._mover_mocap.size:
                data.mocap_pos[robot._mover_mocap, :2] = pos[i, 1:]
            mj.mj_kinematics(robot._model, data)
            mj.mj_multiRay(
                robot._model,
                data,
                np.array([x, y, LIDAR_HEIGHT_M]),
                vec[i].reshape(-1),
                _LIDAR_GEOMGROUP,
                1,
                robot._robot_body,
                self._geomid,
                dist[i],
                None,
                self.beams.size,
                robot.range_max,
            )
        hit = (dist >= 0.0) & (dist <= robot.range_max)
        ranges = dist.copy()
        if normals is not None:
            ranges += robot.config.noise_sd_m * normals[cast[:, None], self.beams]
        np.clip(ranges, robot.range_min, robot.range_max, out=ranges)
        ranges[~hit] = robot.range_max if robot.config.miss == "max" else np.nan
        return ranges

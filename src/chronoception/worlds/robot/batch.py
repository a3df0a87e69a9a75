"""Many agents' robot worlds stepped together (:class:`RobotWorldBatch`), exactly.

Each agent of a batched trainer has its own :class:`~.world.RobotWorld` (its own seed,
usually read through a subset of its beams, :class:`~..base.SensorSubsetWorld`). The
batch advances them tick by tick with the arithmetic and random streams of
:meth:`RobotWorld.advance`, so every frame it returns is that world's own, bit for bit
(tested), but with less work per agent:

* the motion of a tick (every control step up to its last scan) is one compiled call
  per world (:func:`_motion_to_scans`);
* each world's normals (of its motion and of its range noise) are drawn ahead in blocks
  of many ticks (:class:`_Normals`): a generator's standard normals are the same
  numbers however their draws are split, so each world reads the numbers of its
  per-scan draws in their order, with one draw per world every few dozen ticks;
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
from typing import cast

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


#: numbers of a world's block of normals of one stream (about 64 kB a world and stream)
_BLOCK_NUMBERS = 8192


class _Normals:
    """Each world's standard normals of one generator, drawn ahead in blocks of rows.

    ``take(worlds, n)`` gives each of ``worlds`` its next ``n`` rows of ``width``
    normals, the numbers (in their order) of drawing ``n * width`` from its generator
    now: a :class:`numpy.random.Generator`'s standard normals do not depend on how
    their draws are split. ``keep`` (column indices) keeps only those columns of each
    row (all rows are still drawn, so the stream keeps its order).
    """

    def __init__(
        self, generators: Sequence[np.random.Generator], width: int, keep: IntArray | None = None
    ) -> None:
        self.generators = list(generators)
        self.width = width
        self.keep = keep
        columns = width if keep is None else int(keep.size)
        self.rows = max(16, _BLOCK_NUMBERS // max(width, 1))
        self.buffer = np.empty((len(self.generators), self.rows, columns))
        # world k's unread rows: position[k] .. end[k] - 1
        self.position = np.zeros(len(self.generators), dtype=np.intp)
        self.end = np.zeros(len(self.generators), dtype=np.intp)

    def _refill(self, k: int) -> None:
        """World k's unread rows moved to the front, the rest of its block drawn."""
        at, end = int(self.position[k]), int(self.end[k])
        left = end - at
        self.buffer[k, :left] = self.buffer[k, at:end]
        fresh = self.buffer[k, left:]
        if self.keep is None:
            self.generators[k].standard_normal(out=fresh)
        else:
            drawn = self.generators[k].standard_normal((self.rows - left, self.width))
            fresh[:] = drawn[:, self.keep]
        self.position[k], self.end[k] = 0, self.rows

    def take(self, worlds: IntArray, n: int) -> FloatArray:
        """The next ``n`` rows of each of ``worlds`` [A] -> [A, n, columns]."""
        if n > self.rows:  # a longer tick than any so far: larger blocks
            grown = np.empty((self.buffer.shape[0], n, self.buffer.shape[2]))
            grown[:, : self.rows] = self.buffer
            self.buffer, self.rows = grown, n
        at = self.position[worlds]
        for k in worlds[at + n > self.end[worlds]].tolist():
            self._refill(k)
        at = self.position[worlds]
        first = int(at[0]) if at.size else 0
        if (at == first).all():  # worlds on one clock have read alike
            out: FloatArray = self.buffer[worlds, first : first + n]
        else:
            out = np.stack([self.buffer[k, a : a + n] for k, a in zip(worlds, at, strict=True)])
        self.position[worlds] += n
        return out


_State = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
_Scene = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
_Work = tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray, FloatArray]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _motion_all(
    agents: IntArray,
    state: _State,
    noise: FloatArray,
    segments: IntArray,
    scene: _Scene,
    law: FloatArray,
    behaviour: int,
    work: _Work,
    scan_pos: FloatArray,
    scan_heading: FloatArray,
    contacts: NDArray[np.int64],
) -> None:
    """:func:`_motion_to_scans` of every world in ``agents`` [A]: world k's state is
    row k of the stacked arrays, its normals ``noise[i]``, its poses into
    ``scan_pos[i]`` / ``scan_heading[i]``, its contacts into ``contacts[i]``."""
    pos, heading, omega_ou, omega = state
    static_xy, circle_r, radius, speed, turn_bias, avoid_m = scene
    clear, normal, robot_state, p_switch, command = work
    for i in range(agents.shape[0]):
        k = agents[i]
        contacts[i] = _motion_to_scans(
            pos[k],
            heading[k],
            omega_ou[k],
            omega[k],
            noise[i],
            segments,
            static_xy[k],
            circle_r[k],
            radius[k],
            speed[k],
            turn_bias[k],
            avoid_m[k],
            law[k],
            behaviour,
            clear[k],
            normal[k],
            robot_state[k],
            p_switch[k],
            command[k],
            scan_pos[i],
            scan_heading[i],
        )


#: a robot world's motion state and scene, in the order :func:`_motion_all` takes them
_STATE = ("_pos", "_heading", "_omega_ou", "_omega")
_SCENE = ("_static_xy", "_circle_r", "_radius", "_speed", "_turn_bias", "_avoid_m")
_WORK = ("_clear", "_normal", "_robot_state", "_p_switch", "_command")


def _law(robot: RobotWorld) -> FloatArray:
    """The motion law's constants of ``robot`` (see :func:`_motion_to_scans`)."""
    cfg = robot.config
    return np.array(
        [
            *robot._half,
            robot._dt,
            robot._ou_phi,
            robot._ou_innov,
            float(cfg.wall_distance_m),
            float(cfg.actuation_scale),
        ]
    )


class RobotWorldBatch:
    """K robot worlds of one config and one beam subset, on one clock, stepped together.

    Parameters
    ----------
    worlds : sequence of World
        The agents' worlds: :class:`RobotWorld` or :class:`SensorSubsetWorld` of one
        (:func:`same_robot_clock`). The batch takes them over: their motion states
        become rows of the batch's arrays and their generators are drawn ahead of
        them (do not advance or reset them on their own).
    """

    def __init__(self, worlds: Sequence[World]) -> None:
        if not same_robot_clock(worlds):
            raise ValueError(
                "RobotWorldBatch needs batchable robot worlds of one config, one beam "
                "subset and one clock"
            )
        self.robots = [r for r in (batchable(w) for w in worlds) if r is not None]
        first, robot = worlds[0], self.robots[0]
        self.beams = (
            first.sensors if isinstance(first, SensorSubsetWorld) else np.arange(robot.n_sensors)
        ).astype(np.intp)
        # every world's motion state as a row of one array (the world keeps a view)
        self._arrays: dict[str, NDArray[np.generic]] = {}
        for name in _STATE + _SCENE + _WORK:
            stacked = np.stack([getattr(r, name) for r in self.robots])
            for k, r in enumerate(self.robots):
                setattr(r, name, stacked[k])
            self._arrays[name] = stacked
        self._law = np.stack([_law(r) for r in self.robots])
        # the mocap bodies a scan moves (robot first, then the moving obstacles); the
        # robot's height is 0, as every scan of RobotWorld sets it
        self._mocap = np.concatenate([[robot._robot_mocap], robot._mover_mocap]).astype(np.intp)
        for r in self.robots:
            r._data.mocap_pos[r._robot_mocap, 2] = 0.0
        self._geomid = np.zeros(self.beams.size, dtype=np.int32)
        # what a scan of each world reads and writes (MjData's arrays are views, fixed)
        self._scene = [
            (
                r._model,
                r._data,
                r._data.mocap_pos,
                r._data.mocap_quat,
                r._robot_mocap,
                r._robot_body,
            )
            for r in self.robots
        ]
        self._motion_normals = _Normals([r._motion_rng for r in self.robots], robot._n_agents)
        self._range_normals = _Normals(
            [r._noise_rng for r in self.robots], robot.n_sensors, self.beams
        )

    @property
    def n_sensors(self) -> int:
        """The beams read."""
        return int(self.beams.size)

    def advance(
        self, agents: IntArray, duration_s: float, read: NDArray[np.bool_] | None = None
    ) -> FloatArray:
        """Each world of ``agents`` [A] forward ``duration_s`` seconds: frames [A, n, M].

        ``read`` [A] (default: all True): False for a world whose frames of this tick
        nobody reads but the last (its other rows are NaN). Every world in ``agents``
        must have advanced as often as the others (one clock).
        """
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise ValueError(f"'duration_s' must be a finite number >= 0, got {duration_s!r}")
        agents = np.asarray(agents, dtype=np.intp)
        if agents.size == 0:
            return np.zeros((0, 0, self.n_sensors))
        clock = self.robots[int(agents[0])]
        start_step = clock._step_index
        end = clock._state_time + duration_s
        idx = clock._scans_until(end)
        targets = idx * clock._substeps
        segments = np.diff(np.concatenate([[start_step], targets])).clip(min=0)
        n_agents = clock._n_agents
        # the tick's normals of the motion and of the ranges (of the beams read): the
        # numbers of the per-scan draws in their order
        noise = self._motion_normals.take(agents, int(segments.sum()))
        noisy = clock.config.noise_sd_m > 0
        normals = self._range_normals.take(agents, idx.size) if noisy else None
        next_index = clock._next_index
        step_index = max(start_step, int(targets[-1])) if targets.size else None
        for k in agents.tolist():
            robot = self.robots[k]
            robot._state_time = end
            robot._next_index = next_index
            if step_index is not None:
                robot._step_index = step_index
        frames = np.full((agents.size, idx.size, self.n_sensors), np.nan)
        if idx.size == 0:
            return frames
        scan_pos = np.empty((agents.size, idx.size, n_agents, 2))
        scan_heading = np.empty((agents.size, idx.size))
        contacts = np.zeros(agents.size, dtype=np.int64)
        a = self._arrays
        _motion_all(
            agents,
            cast(_State, tuple(a[n] for n in _STATE)),
            noise,
            segments,
            cast(_Scene, tuple(a[n] for n in _SCENE)),
            self._law,
            clock._behaviour,
            cast(_Work, tuple(a[n] for n in _WORK)),
            scan_pos,
            scan_heading,
            contacts,
        )
        for i, k in enumerate(agents.tolist()):
            self.robots[k].n_contacts += int(contacts[i])
        # the scans cast: every one of the worlds read, the last of the others
        every = np.ones(agents.size, dtype=bool) if read is None else np.asarray(read, dtype=bool)
        row, col = np.nonzero(every[:, None] | (np.arange(idx.size) == idx.size - 1))
        frames[row, col] = self._scans(
            agents[row],
            scan_pos[row, col],
            scan_heading[row, col],
            None if normals is None else normals[row, col],
        )
        return frames

    def _scans(
        self,
        worlds: IntArray,
        pos: FloatArray,
        heading: FloatArray,
        normals: FloatArray | None,
    ) -> FloatArray:
        """:meth:`RobotWorld._scan` of world ``worlds[c]`` at pose c (``pos`` [C, agents,
        2], the robot's ``heading`` [C]) for the read beams only -> ranges [C, M], with
        the range noise ``normals`` [C, M] (of the beams read). The same operations on
        the same numbers, element for element."""
        robot = self.robots[0]
        mj = robot._mj
        angles = heading[:, None] + robot.beam_angles[self.beams]
        m = self.beams.size
        vec = np.zeros((heading.size, m, 3))
        vec[:, :, 0] = np.cos(angles)
        vec[:, :, 1] = np.sin(angles)
        rays = vec.reshape(heading.size, 3 * m)
        points = np.zeros((heading.size, 3))
        points[:, :2] = pos[:, 0]
        points[:, 2] = LIDAR_HEIGHT_M
        dist = np.empty((heading.size, m))
        mocap, geomid = self._mocap, self._geomid
        range_max, kinematics, multi_ray = robot.range_max, mj.mj_kinematics, mj.mj_multiRay
        for c, (k, th) in enumerate(zip(worlds.tolist(), heading.tolist(), strict=True)):
            model, data, mocap_pos, mocap_quat, robot_mocap, body = self._scene[k]
            mocap_pos[mocap, :2] = pos[c]
            mocap_quat[robot_mocap] = (math.cos(0.5 * th), 0.0, 0.0, math.sin(0.5 * th))
            kinematics(model, data)
            multi_ray(
                model,
                data,
                points[c],
                rays[c],
                _LIDAR_GEOMGROUP,
                1,
                body,
                geomid,
                dist[c],
                None,
                m,
                range_max,
            )
        hit = (dist >= 0.0) & (dist <= robot.range_max)
        ranges = dist.copy()
        if normals is not None:
            ranges += robot.config.noise_sd_m * normals
        np.clip(ranges, robot.range_min, robot.range_max, out=ranges)
        ranges[~hit] = robot.range_max if robot.config.miss == "max" else np.nan
        return ranges

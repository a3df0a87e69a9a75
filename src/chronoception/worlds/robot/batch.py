"""Many agents' robot worlds stepped together (:class:`RobotWorldBatch`), exactly.

Each agent of a batched trainer has its own :class:`~.world.RobotWorld` (its own seed,
usually read through a subset of its beams, :class:`~..base.SensorSubsetWorld`). The
batch advances them tick by tick with the arithmetic and random streams of
:meth:`RobotWorld.advance`, so every frame it returns is that world's own, bit for bit
(tested), but with less work per agent:

* a tick of every world (every control step up to its last scan) is one compiled call
  (:func:`_tick_all`), which draws each world's normals (of its motion and of its range
  noise) from copies of its generators' PCG64 states where the world would
  (:mod:`~chronoception.worlds.normals`: numpy's numbers in numpy's order, no buffer,
  no call per world);
* only the beams read are cast (a ray's distance does not depend on the other rays of
  the bundle; the range noise of all beams is still drawn, so the stream keeps its
  order), every cast of a tick in one compiled loop that calls MuJoCo's C functions
  (:mod:`.raycast`; the binding's calls where that loop is not checked to match);
* scans nobody reads are not cast at all (``advance(..., read=...)``): a world whose
  agent does not record this tick casts only its last scan, which the trainer keeps
  as the frame before a first tone. Casting has no state, so the worlds evolve
  exactly as if every scan had been cast.

Worlds whose draws interleave differently (stop-and-go, beam dropout) are not batched
(:func:`batchable`), nor worlds without their own PCG64 generators or where the
compiled normals are not numpy's (:func:`~chronoception.worlds.batch.batch_worlds`):
they take their own ``advance``.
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
from ..normals import pcg64_states, standard_normal
from .motion import BEHAVIOUR_STOP_AND_GO, _motion_steps
from .raycast import Scenes
from .world import RobotWorld

__all__ = ["RobotWorldBatch", "batchable", "same_robot_clock"]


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


_State = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
_Scene = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
_Work = tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray, FloatArray]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _tick_all(
    agents: IntArray,
    state: _State,
    scene: _Scene,
    law: FloatArray,
    behaviour: int,
    work: _Work,
    generators: tuple[NDArray[np.uint64], NDArray[np.uint64]],
    segments: IntArray,
    noisy: bool,
    beams: IntArray,
    n_beams: int,
    cast: NDArray[np.bool_],
    scan_pos: FloatArray,
    scan_heading: FloatArray,
    normals: FloatArray,
    contacts: NDArray[np.int64],
) -> None:
    """One tick of every world in ``agents`` [A], each world's draws from its own PCG64
    states (rows k of ``generators``: its motion and range-noise streams, [K, 4] each,
    :mod:`~chronoception.worlds.normals`), as :meth:`RobotWorld.advance` draws them.

    World k (row k of the stacked ``state``, ``scene`` and ``work`` arrays, ``law[k]`` =
    (half width, half depth, dt, OU phi, OU innovation, wall distance, actuation)) takes
    ``segments[j]`` control steps before scan j (:func:`.motion._motion_steps` on the
    segment's normals [n, agents], drawn in row order as ``standard_normal((n, agents))``
    draws them); its agents' positions at scan j go to ``scan_pos[i, j]`` [agents, 2],
    its robot's heading to ``scan_heading[i, j]``, its contacts to ``contacts[i]``. Then
    (``noisy``) each scan's ``n_beams`` range normals in order: those of the read
    ``beams`` into ``normals[i, j]`` where ``cast[i, j]``, the others drawn and dropped
    (the stream keeps its order)."""
    pos, heading, omega_ou, omega = state
    static_xy, circle_r, radius, speed, turn_bias, avoid_m = scene
    clear, normal, robot_state, p_switch, command = work
    motion_gen, noise_gen = generators
    n_agents = pos.shape[1]
    steps = np.empty((max(segments.max(), 0) if segments.size else 0, n_agents))
    no_switch = np.zeros(0)
    row = np.empty(n_beams)
    for i in range(agents.shape[0]):
        k = agents[i]
        hi, lo, inc_hi, inc_lo = (
            motion_gen[k, 0],
            motion_gen[k, 1],
            motion_gen[k, 2],
            motion_gen[k, 3],
        )
        count = 0
        for j in range(segments.shape[0]):
            n = segments[j]
            if n > 0:
                for s in range(n):
                    for a in range(n_agents):
                        steps[s, a], hi, lo = standard_normal(hi, lo, inc_hi, inc_lo)
                count += _motion_steps(
                    pos[k],
                    heading[k],
                    omega_ou[k],
                    omega[k],
                    steps[:n],
                    static_xy[k],
                    circle_r[k],
                    radius[k],
                    speed[k],
                    turn_bias[k],
                    avoid_m[k],
                    law[k, 0],
                    law[k, 1],
                    law[k, 2],
                    law[k, 3],
                    law[k, 4],
                    clear[k],
                    normal[k],
                    behaviour,
                    robot_state[k],
                    no_switch,
                    p_switch[k],
                    law[k, 5],
                    law[k, 6],
                    command[k],
                )
            scan_pos[i, j] = pos[k]
            scan_heading[i, j] = heading[k, 0]
        motion_gen[k, 0], motion_gen[k, 1] = hi, lo
        contacts[i] = count
        if not noisy:
            continue
        hi, lo, inc_hi, inc_lo = noise_gen[k, 0], noise_gen[k, 1], noise_gen[k, 2], noise_gen[k, 3]
        for j in range(segments.shape[0]):
            for b in range(n_beams):
                row[b], hi, lo = standard_normal(hi, lo, inc_hi, inc_lo)
            if cast[i, j]:
                for b in range(beams.shape[0]):
                    normals[i, j, b] = row[beams[b]]
        noise_gen[k, 0], noise_gen[k, 1] = hi, lo


#: a robot world's motion state and scene, in the order :func:`_tick_all` takes them
_STATE = ("_pos", "_heading", "_omega_ou", "_omega")
_SCENE = ("_static_xy", "_circle_r", "_radius", "_speed", "_turn_bias", "_avoid_m")
_WORK = ("_clear", "_normal", "_robot_state", "_p_switch", "_command")


def _law(robot: RobotWorld) -> FloatArray:
    """The motion law's constants of ``robot`` (see :func:`_tick_all`)."""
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
        (:func:`same_robot_clock`), each with its own PCG64 generators. The batch takes
        them over: their motion states become rows of the batch's arrays and it draws
        from copies of their generators' states (do not advance or reset them on
        their own).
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
        self._scenes = Scenes(self.robots)
        # copies of every world's PCG64 states: its motion and its range-noise stream
        generators = pcg64_states(
            [r._motion_rng for r in self.robots] + [r._noise_rng for r in self.robots]
        )
        if generators is None:
            raise ValueError("a robot world batch needs every world's own PCG64 generators")
        self._generators = (generators[: len(self.robots)], generators[len(self.robots) :])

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
        # the scans cast: every one of the worlds read, the last of the others
        every = np.ones(agents.size, dtype=bool) if read is None else np.asarray(read, dtype=bool)
        casts = every[:, None] | (np.arange(idx.size) == idx.size - 1)
        scan_pos = np.empty((agents.size, idx.size, n_agents, 2))
        scan_heading = np.empty((agents.size, idx.size))
        normals = np.empty((agents.size, idx.size, self.n_sensors))
        contacts = np.zeros(agents.size, dtype=np.int64)
        a = self._arrays
        _tick_all(
            agents,
            cast(_State, tuple(a[n] for n in _STATE)),
            cast(_Scene, tuple(a[n] for n in _SCENE)),
            self._law,
            clock._behaviour,
            cast(_Work, tuple(a[n] for n in _WORK)),
            self._generators,
            segments,
            clock.config.noise_sd_m > 0,
            self.beams,
            clock.n_sensors,
            casts,
            scan_pos,
            scan_heading,
            normals,
            contacts,
        )
        for i, k in enumerate(agents.tolist()):
            self.robots[k].n_contacts += int(contacts[i])
        row, col = np.nonzero(casts)
        frames[row, col] = self._scans(
            agents[row], scan_pos[row, col], scan_heading[row, col], normals[row, col]
        )
        return frames

    def _scans(
        self, worlds: IntArray, pos: FloatArray, heading: FloatArray, normals: FloatArray
    ) -> FloatArray:
        """:meth:`RobotWorld._scan` of world ``worlds[c]`` at pose c (``pos`` [C, agents,
        2], the robot's ``heading`` [C]) for the read beams only -> ranges [C, M], with
        the range noise ``normals`` [C, M] (of the beams read; unread if the world has
        no noise). The same operations on the same numbers, element for element."""
        robot = self.robots[0]
        dist = self._scenes.cast(
            worlds, pos, heading, robot.beam_angles[self.beams], mount=robot.config.lidar_mount
        )
        hit = (dist >= 0.0) & (dist <= robot.range_max)
        ranges = dist.copy()
        if robot.config.noise_sd_m > 0:
            ranges += robot.config.noise_sd_m * normals
        np.clip(ranges, robot.range_min, robot.range_max, out=ranges)
        ranges[~hit] = robot.range_max if robot.config.miss == "max" else np.nan
        return ranges

"""The robot batch's LIDAR scans cast from compiled code: MuJoCo's C functions called
without Python in between, the binding's ranges bit for bit.

A scan of :class:`~.world.RobotWorld` sets the mocap poses of its robot and moving
obstacles in ``MjData``, calls ``mj_kinematics`` and then ``mj_multiRay`` once for its
beams, through the ``mujoco`` package's binding (a few microseconds of Python per call).
:meth:`Scenes.cast` makes every cast of a tick in one compiled loop instead: it writes
each world's mocap poses through the addresses of its ``MjData`` arrays and calls the C
functions of the binding's own library (``libmujoco``) through their addresses (numba
intrinsics below; the addresses are arguments, so the loop is cached like any other).

It casts each beam with ``mj_ray`` rather than all of them with ``mj_multiRay``: both
take each geom's distance from the same per-geom intersection (``mju_rayGeom`` on the
geom's pose and size) and keep the nearest, but ``mj_multiRay`` first bounds every geom
in spherical angles about the scan's centre (two ``atan2`` for each of its eight box
corners), which for the few beams a batch reads costs several times the casts; its
bounds only skip geoms a beam cannot hit, and its cutoff only geoms beyond the range,
which a scan reports as a miss either way. So the ranges are the same; a distance
beyond ``range_max`` (a miss) is returned as -1 by both paths.
:func:`compiled_casts_match` checks once per process that the compiled loop gives the
binding's distances bit for bit on many random casts (else the batch keeps the
binding's calls); it is False where the library cannot be found.
"""

from __future__ import annotations

import copy
import ctypes
import functools
import glob
import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from llvmlite import ir
from numba import carray, types  # type: ignore[attr-defined]
from numba.extending import intrinsic
from numpy.typing import NDArray

from ...arrays import FloatArray, IntArray
from .layout import _LIDAR_GEOMGROUP, LIDAR_HEIGHT_M, lidar_pose

if TYPE_CHECKING:
    from .world import RobotWorld

__all__ = ["Scenes", "compiled_casts_match"]


def _doubles_typing(typingctx: Any, address: Any) -> Any:
    """The float64 pointer at an address (an unsigned 64-bit integer)."""
    sig = types.CPointer(types.float64)(types.uint64)  # type: ignore[no-untyped-call]

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return sig, codegen


def _kinematics_typing(typingctx: Any, function: Any, model: Any, data: Any) -> Any:
    """``mj_kinematics(m, d)`` called at the function's address (all three addresses)."""
    u64 = types.uint64
    sig = types.void(u64, u64, u64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fn, [builder.inttoptr(a, ptr) for a in args[1:]])
        return context.get_dummy_value()

    return sig, codegen


def _ray_typing(
    typingctx: Any,
    function: Any,
    model: Any,
    data: Any,
    pnt: Any,
    vec: Any,
    geomgroup: Any,
    bodyexclude: Any,
    geomid: Any,
) -> Any:
    """``mj_ray(m, d, pnt, vec, geomgroup, flg_static=1, bodyexclude, geomid,
    normal=NULL)`` at the function's address -> the distance (mujoco.h: pointers, an
    ``mjtBool`` (unsigned char) and an int; arrays by their addresses)."""
    u64 = types.uint64
    sig = types.float64(u64, u64, u64, u64, u64, u64, types.int32, u64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        byte = ir.IntType(8)
        ptr = byte.as_pointer()
        fnty = ir.FunctionType(
            ir.DoubleType(), [ptr, ptr, ptr, ptr, ptr, byte, ir.IntType(32), ptr, ptr]
        )
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        m, d, p, v, g, body, gid = args[1:]
        return builder.call(
            fn,
            [
                builder.inttoptr(m, ptr),
                builder.inttoptr(d, ptr),
                builder.inttoptr(p, ptr),
                builder.inttoptr(v, ptr),
                builder.inttoptr(g, ptr),
                ir.Constant(byte, 1),
                body,
                builder.inttoptr(gid, ptr),
                ir.Constant(ptr, None),
            ],
        )

    return sig, codegen


#: the intrinsics as compiled code calls them
_doubles: Any = intrinsic(_doubles_typing)
_kinematics: Any = intrinsic(_kinematics_typing)
_ray: Any = intrinsic(_ray_typing)


@numba.njit(cache=True, nogil=True)
def _cast_all(
    functions: NDArray[np.uint64],
    worlds: IntArray,
    addresses: NDArray[np.uint64],
    n_mocap: int,
    mocap: IntArray,
    robot_mocap: int,
    body: NDArray[np.int32],
    pos: FloatArray,
    heading: FloatArray,
    points: FloatArray,
    rays: FloatArray,
    geomgroup: NDArray[np.uint8],
    geomid: NDArray[np.int32],
    range_max: float,
    dist: FloatArray,
) -> None:
    """:meth:`Scenes.cast`'s loop: cast c is world ``worlds[c]`` (its model, data,
    mocap_pos and mocap_quat at ``addresses[k]``) with its agents at ``pos[c]`` [agents,
    2] and its robot's heading ``heading[c]``: the mocap poses written as the binding's
    loop writes them (x, y of each agent's mocap body, the robot's quaternion about z),
    ``mj_kinematics``, then ``mj_ray`` for each beam j from ``points[c]`` along
    ``rays[c, 3 j : 3 j + 3]`` (functions = the two addresses) -> ``dist[c, j]``, -1
    beyond ``range_max``."""
    for c in range(worlds.shape[0]):
        k = worlds[c]
        mocap_pos = carray(_doubles(addresses[k, 2]), (n_mocap, 3))
        mocap_quat = carray(_doubles(addresses[k, 3]), (n_mocap, 4))
        for a in range(mocap.shape[0]):
            mocap_pos[mocap[a], 0] = pos[c, a, 0]
            mocap_pos[mocap[a], 1] = pos[c, a, 1]
        th = heading[c]
        mocap_quat[robot_mocap, 0] = math.cos(0.5 * th)
        mocap_quat[robot_mocap, 1] = 0.0
        mocap_quat[robot_mocap, 2] = 0.0
        mocap_quat[robot_mocap, 3] = math.sin(0.5 * th)
        _kinematics(functions[0], addresses[k, 0], addresses[k, 1])
        for j in range(dist.shape[1]):
            d = _ray(
                functions[1],
                addresses[k, 0],
                addresses[k, 1],
                points[c].ctypes.data,
                rays[c, 3 * j : 3 * j + 3].ctypes.data,
                geomgroup.ctypes.data,
                body[k],
                geomid.ctypes.data,
            )
            dist[c, j] = d if d <= range_max else -1.0


#: the MuJoCo versions (major, minor) whose C signatures of ``mj_kinematics`` and
#: ``mj_ray`` the intrinsics above were written and checked against; on any other the
#: batch keeps the binding's calls (a changed signature could crash, not just differ)
_TESTED_MUJOCO = ((4, 0), (4, 0))


@functools.cache
def _functions() -> NDArray[np.uint64] | None:
    """The addresses of ``mj_kinematics`` and ``mj_ray`` [2] in the ``libmujoco``
    that the ``mujoco`` package loaded (next to it in its directory), or None if that
    library is not there or its version is not one of ``_TESTED_MUJOCO``."""
    import mujoco

    try:
        version = tuple(int(v) for v in mujoco.__version__.split(".")[:2])
    except ValueError:  # pragma: no cover - an unusual version string
        return None
    if not _TESTED_MUJOCO[0] <= version <= _TESTED_MUJOCO[1]:
        return None
    found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    try:
        # loading the file the binding loaded gives its handle (the library stays loaded)
        library = ctypes.CDLL(found[0])
        names = (library.mj_kinematics, library.mj_ray)
    except (IndexError, OSError, AttributeError):  # pragma: no cover - other platforms
        return None
    return np.array([ctypes.cast(f, ctypes.c_void_p).value for f in names], dtype=np.uint64)


class Scenes:
    """The MuJoCo scenes of a batch's robot worlds, and their scans cast.

    Parameters
    ----------
    robots : sequence of RobotWorld
        Worlds of one config (one body and mocap numbering). A world that made its
        ``MjModel`` and ``MjData`` (:meth:`RobotWorld._scene`) is cast in them; the
        others of one parsed scene share one pair, made here: a scan writes every
        mocap pose it moves (the others are the model's) and ``mj_kinematics`` derives
        the rest from them, so a cast does not depend on the data's past and every such
        world casts as in its own pair.
    """

    def __init__(self, robots: Sequence[RobotWorld]) -> None:
        robot = robots[0]
        self.mj = robot._mj
        self.range_max = robot.range_max
        # the mocap bodies a scan moves (robot first, then the moving obstacles)
        self.mocap = np.concatenate([[robot._robot_mocap], robot._mover_mocap]).astype(np.intp)
        self.robot_mocap = int(robot._robot_mocap)
        self.n_mocap = int(robot._parsed.nmocap)
        # each world's own model and data if it made them, else one pair per parsed
        # scene for all the worlds of that scene
        shared: dict[int, tuple[Any, Any]] = {}
        scenes = []
        for r in robots:
            scene = r._mujoco
            if scene is None:
                scene = shared.get(id(r._parsed))
                if scene is None:
                    model = copy.copy(r._parsed)
                    scene = shared[id(r._parsed)] = (model, self.mj.MjData(model))
            scenes.append(scene)
        # what a scan of each world reads and writes (MjData's arrays are views, fixed)
        self.scenes = [
            (m, d, d.mocap_pos, d.mocap_quat, r._robot_body)
            for (m, d), r in zip(scenes, robots, strict=True)
        ]
        self.body = np.array([r._robot_body for r in robots], dtype=np.int32)
        self.addresses = np.array(
            [
                (m._address, d._address, d.mocap_pos.ctypes.data, d.mocap_quat.ctypes.data)
                for m, d in scenes
            ],
            dtype=np.uint64,
        )
        # the robot's height is 0, as every scan of RobotWorld sets it
        for _, d in scenes:
            d.mocap_pos[self.robot_mocap, 2] = 0.0

    def cast(
        self,
        worlds: IntArray,
        pos: FloatArray,
        heading: FloatArray,
        beam_angles: FloatArray,
        compiled: bool | None = None,
        mount: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> FloatArray:
        """The distances [C, M] of every cast c: world ``worlds[c]`` with its agents at
        ``pos[c]`` [agents, 2] and its robot turned to ``heading[c]``, its beams at
        ``beam_angles`` [M] (the robot's frame) from its centre at ``LIDAR_HEIGHT_M``
        (the LIDAR's geom groups, its robot's body excluded; :meth:`RobotWorld._scan`'s
        numbers), -1 where a beam hits nothing within ``range_max``; the LIDAR at
        ``mount`` (``RobotWorldConfig.lidar_mount``) on the robot. ``compiled``
        (default: where :func:`compiled_casts_match`): in one compiled loop (module
        docstring), else by the binding's ``mj_multiRay``."""
        origin, facing = lidar_pose(pos[:, 0], heading, mount)
        angles = facing[:, None] + beam_angles
        vec = np.zeros((heading.size, beam_angles.size, 3))
        vec[:, :, 0] = np.cos(angles)
        vec[:, :, 1] = np.sin(angles)
        rays = vec.reshape(heading.size, 3 * beam_angles.size)
        points = np.zeros((heading.size, 3))
        points[:, :2] = origin
        points[:, 2] = LIDAR_HEIGHT_M
        dist = np.empty((worlds.size, rays.shape[1] // 3))
        geomid = np.zeros(1, dtype=np.int32)
        functions = _functions() if compiled is not False else None
        if compiled is None and not compiled_casts_match():
            functions = None
        if functions is not None:
            _cast_all(
                functions,
                np.ascontiguousarray(worlds, dtype=np.intp),
                self.addresses,
                self.n_mocap,
                self.mocap,
                self.robot_mocap,
                self.body,
                np.ascontiguousarray(pos),
                np.ascontiguousarray(heading),
                np.ascontiguousarray(points),
                np.ascontiguousarray(rays),
                _LIDAR_GEOMGROUP,
                geomid,
                self.range_max,
                dist,
            )
            return dist
        geomid = np.zeros(dist.shape[1], dtype=np.int32)
        mocap, robot_mocap, m = self.mocap, self.robot_mocap, dist.shape[1]
        kinematics, multi_ray = self.mj.mj_kinematics, self.mj.mj_multiRay
        for c, (k, th) in enumerate(zip(worlds.tolist(), heading.tolist(), strict=True)):
            model, data, mocap_pos, mocap_quat, body = self.scenes[k]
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
                self.range_max,
            )
        dist[dist > self.range_max] = -1.0
        return dist


@functools.cache
def compiled_casts_match() -> bool:
    """Whether :meth:`Scenes.cast` gives the binding's distances in its compiled loop
    (checked once: 300 casts in two rooms of the default config at random poses,
    every beam, and the mocap poses they leave)."""
    from .config import RobotWorldConfig
    from .world import RobotWorld

    if _functions() is None:
        return False
    rng = np.random.default_rng(0)
    worlds = np.arange(300) % 2
    pos = rng.uniform(-3.0, 3.0, (worlds.size, 1 + RobotWorldConfig().n_moving_obstacles, 2))
    heading = rng.uniform(-math.pi, math.pi, worlds.size)
    out = []
    for compiled in (True, False):
        robots = [RobotWorld(RobotWorldConfig(layout_seed=s)) for s in (0, 1)]
        scenes = Scenes(robots)
        dist = scenes.cast(worlds, pos, heading, robots[0].beam_angles, compiled=compiled)
        out.append([dist] + [a for scene in scenes.scenes for a in scene[2:4]])
    return all(np.array_equal(a, b) for a, b in zip(*out, strict=True))

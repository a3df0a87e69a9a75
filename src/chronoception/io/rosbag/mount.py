"""Where the LIDAR sits on the robot's base, from a bag's ``/tf_static``: the static
transforms from the scans' frame up to the base, composed and put on the floor
(:func:`_read_lidar_mount`, used by :func:`~chronoception.io.rosbag.read_rosbag`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ...arrays import FloatArray
from .messages import BASE_FRAMES, TF_MESSAGE, TF_TOPIC, _decode, _typestore

__all__: list[str] = []


def _read_lidar_mount(
    path: Path, storage: Any, types: dict[str, list[str]], frame: str
) -> tuple[tuple[float, float, float], bool] | None:
    """Where the scans' LIDAR sits on the base, from the bag's ``/tf_static``: the
    transforms from ``frame`` (the first LaserScan's ``header.frame_id``) up to the first of
    :data:`BASE_FRAMES`, composed and put on the floor by :func:`_floor_mount`:
    ((x, y, yaw), upside down).  None when the bag has no such chain, or when the LIDAR
    is neither upright nor upside down to within about 25 degrees."""
    if types.get(TF_TOPIC) != [TF_MESSAGE]:
        return None
    typestore = _typestore()
    parents: dict[str, tuple[str, FloatArray, FloatArray]] = {}
    tf = [c for c in storage.connections if c.topic == TF_TOPIC]
    for k, (_, _, raw) in enumerate(storage.messages(tf)):
        for item in _decode(typestore, raw, TF_MESSAGE, path, TF_TOPIC, k).transforms:
            q = item.transform.rotation
            t = item.transform.translation
            parents[item.child_frame_id.lstrip("/")] = (
                item.header.frame_id.lstrip("/"),
                _rotation(q.x, q.y, q.z, q.w),
                np.array([t.x, t.y, t.z], dtype=np.float64),
            )
    rotation, offset = np.eye(3), np.zeros(3)
    current, seen = frame.lstrip("/"), set()
    while current not in BASE_FRAMES:
        if current not in parents or current in seen:
            return None
        seen.add(current)
        parent, r, t = parents[current]
        # a point x in `current` is r x + t in `parent`
        rotation, offset = r @ rotation, r @ offset + t
        current = parent
    return _floor_mount(rotation, offset)


def _floor_mount(
    rotation: FloatArray, offset: FloatArray
) -> tuple[tuple[float, float, float], bool] | None:
    """((x, y, yaw), upside down) of a LIDAR whose frame's points x are ``rotation x +
    offset`` in the base's; None when it is tilted by more than about 25 degrees from
    upright and from upside down (``|rotation[2, 2]| < 0.9``).

    Upside down (``rotation[2, 2] <= -0.9``, e.g. a roll of pi), the rotation is
    Rz(yaw) Rx(pi) (tilted a little): Rx(pi) maps (x, y, z) to (x, -y, -z), so the beam
    at angle a points at the base's yaw - a, and yaw is read off the first column, which
    Rx(pi) leaves alone, as upright.  Any rotation with ``rotation[2, 2] = -1`` is of
    that form (it maps the floor onto itself with a reflection; a pitch of pi is yaw pi).
    """
    upright = rotation[2, 2] >= 0.9
    if not upright and rotation[2, 2] > -0.9:
        return None
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    return (float(offset[0]), float(offset[1]), float(yaw)), not upright


def _rotation(x: float, y: float, z: float, w: float) -> FloatArray:
    """The rotation matrix of a quaternion (normalised first)."""
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )

"""The robot's own movement as a known input: velocity commands (its efference copy).

A mobile base is told a linear speed v (m/s, forward) and a turn rate omega (rad/s,
counter-clockwise) - set-points, as ``geometry_msgs/Twist`` carries them.  Animals know
their own motor commands (efference copies) and so can tell their own movement from
the world's; a robot knows its commands.  The commands say how the scan should move
per second of the robot's own motion, so the size of the motion seen in the scans
tells how many seconds passed.  A command carries no duration: no clock enters.

Commands are given one per frame used, ``commands [N, 2]`` (the set-point in effect at
that frame), aligned with the frames an estimate uses - never a stream at a fixed
rate, whose length would count time.  Over the gap between frames k and k+1 the
robot is taken to move on the arc of the mean command (trapezoid rule),

    v_k = (v(k) + v(k+1)) / 2,   omega_k = (omega(k) + omega(k+1)) / 2,

and over a gap Delta that arc is (Siegwart & Nourbakhsh 2004, sec. 3.2.4)

    dtheta = omega Delta,  chord = 2 v / omega sin(omega Delta / 2),
    (t_x, t_y) = chord (cos(dtheta / 2), sin(dtheta / 2))

in the frame of frame k (chord = v Delta as omega -> 0).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..arrays import FloatArray

__all__ = ["as_commands", "command_arc", "gap_commands"]


def as_commands(commands: ArrayLike, n_frames: int, name: str = "commands") -> FloatArray:
    """Validate velocity commands: a float array [n_frames, 2] of (linear m/s, angular rad/s).

    Raises ``TypeError`` for non-numeric input and ``ValueError`` for a wrong shape or
    non-finite values (a command is always known: a missing one is an error, not NaN).
    """
    try:
        arr = np.asarray(commands, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"'{name}' must be a numeric array [N, 2] of (linear, angular)") from None
    if arr.ndim != 2 or arr.shape != (n_frames, 2):
        raise ValueError(
            f"'{name}' must have one (linear m/s, angular rad/s) row per frame: shape "
            f"({n_frames}, 2), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"'{name}' must be finite (every frame needs its command)")
    return arr


def gap_commands(commands: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean command over each gap (trapezoid rule): (v [N-1], omega [N-1])."""
    mid = 0.5 * (commands[:-1] + commands[1:])
    return np.ascontiguousarray(mid[:, 0]), np.ascontiguousarray(mid[:, 1])


def command_arc(v: ArrayLike, omega: ArrayLike, gap_s: ArrayLike) -> FloatArray:
    """The unicycle's motion (t_x, t_y, dtheta) at (v, omega) for ``gap_s``; broadcasts -> [..., 3].

    In the frame at the start of the gap; exact for constant commands.
    """
    v_a, w_a, d_a = np.broadcast_arrays(
        np.asarray(v, dtype=np.float64),
        np.asarray(omega, dtype=np.float64),
        np.asarray(gap_s, dtype=np.float64),
    )
    theta = w_a * d_a
    half = 0.5 * theta
    # chord = v Delta sinc(theta / 2) (np.sinc(x) = sin(pi x) / (pi x)): exact as omega -> 0
    chord = v_a * d_a * np.sinc(half / np.pi)
    out: FloatArray = np.stack([chord * np.cos(half), chord * np.sin(half), theta], axis=-1)
    return out

"""The robot world's motion law, compiled with numba (the package docstring states it;
its numpy twin is :func:`chronoception.testing.robot_motion_reference`)."""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ...arrays import FloatArray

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
#: margin (m) on the "too far to be felt" test of the geometry: far beyond rounding error
FAR_MARGIN_M = 1e-6
#: codes of the behaviours in the compiled motion law (indices of BEHAVIOURS)
BEHAVIOUR_WANDER, BEHAVIOUR_TURN, BEHAVIOUR_STOP_AND_GO, BEHAVIOUR_WALL_FOLLOW = 0, 1, 2, 3


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _geometry_into(
    pos: FloatArray,
    static_xy: FloatArray,
    circle_r: FloatArray,
    radius: FloatArray,
    avoid_m: FloatArray,
    half_w: float,
    half_d: float,
    clear: FloatArray,
    normal: FloatArray,
    moved: NDArray[np.bool_],
) -> bool:
    """Clearances [A, C] and unit normals [A, C, 2] (pointing at the agent) to every
    static circle, every other agent and the four walls (east, west, north, south);
    True if anything overlaps (a clearance below 0).

    Only what can have changed is computed: an agent that has not ``moved`` (its
    position's bits as when ``clear``/``normal`` were last computed) keeps its
    clearances and normals to the furniture and the walls, which depend on its position
    alone; and each pair of agents takes one ``hypot`` for both of its distances
    (``hypot(-x, -y)`` is ``hypot(x, y)``, C99 F.10.4.3). A circle farther than
    agent ``a``'s avoidance distance ``avoid_m[a]`` along either axis gets clearance
    +inf and normal 0: its true clearance is then at least ``avoid_m[a]``, so it neither
    overlaps nor pushes (its repulsion weight is 0, which :func:`_repulsion` skips), and
    nothing else reads it (the wall-follower reads the walls, always computed). Every
    clearance below ``avoid_m[a]`` is the one the full computation gives, bit for bit,
    and so is the result.
    """
    n_agents = pos.shape[0]
    n_static = static_xy.shape[0]
    w = n_static + n_agents
    inward = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))
    overlap = False
    for a in range(n_agents):
        x, y = pos[a, 0], pos[a, 1]
        if moved[a]:
            for c in range(n_static):
                dx, dy = x - static_xy[c, 0], y - static_xy[c, 1]
                reach = avoid_m[a] + radius[a] + circle_r[c] + FAR_MARGIN_M
                if abs(dx) > reach or abs(dy) > reach:
                    clear[a, c] = np.inf
                    normal[a, c, 0] = normal[a, c, 1] = 0.0
                    continue
                dist = math.hypot(dx, dy)
                normal[a, c, 0] = dx / dist
                normal[a, c, 1] = dy / dist
                clear[a, c] = dist - radius[a] - circle_r[c]
            walls = (half_w - x, half_w + x, half_d - y, half_d + y)
            for k in range(4):
                clear[a, w + k] = walls[k] - radius[a]
                normal[a, w + k, 0] = inward[k][0]
                normal[a, w + k, 1] = inward[k][1]
        for c in range(n_static):
            if clear[a, c] < 0.0:
                overlap = True
        for k in range(4):
            if clear[a, w + k] < 0.0:
                overlap = True
        # an agent does not avoid itself
        clear[a, n_static + a] = np.inf
        normal[a, n_static + a, 0] = 0.0
        normal[a, n_static + a, 1] = 0.0
        for b in range(a + 1, n_agents):
            dx, dy = x - pos[b, 0], y - pos[b, 1]
            # far for both: beyond each one's avoidance distance along an axis
            reach = max(
                avoid_m[a] + radius[a] + circle_r[n_static + b],
                avoid_m[b] + radius[b] + circle_r[n_static + a],
            )
            if abs(dx) > reach + FAR_MARGIN_M or abs(dy) > reach + FAR_MARGIN_M:
                clear[a, n_static + b] = clear[b, n_static + a] = np.inf
                normal[a, n_static + b, 0] = normal[a, n_static + b, 1] = 0.0
                normal[b, n_static + a, 0] = normal[b, n_static + a, 1] = 0.0
                continue
            dist = math.hypot(dx, dy)
            normal[a, n_static + b, 0] = dx / dist
            normal[a, n_static + b, 1] = dy / dist
            clear[a, n_static + b] = dist - radius[a] - circle_r[n_static + b]
            # agent b's view of a: its own differences (the exact negations), one hypot
            dx, dy = pos[b, 0] - x, pos[b, 1] - y
            normal[b, n_static + a, 0] = dx / dist
            normal[b, n_static + a, 1] = dy / dist
            clear[b, n_static + a] = dist - radius[b] - circle_r[n_static + a]
            if clear[a, n_static + b] < 0.0 or clear[b, n_static + a] < 0.0:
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
def _repulsion(
    clear: FloatArray, normal: FloatArray, a: int, avoid_m: float, hx: float, hy: float
) -> tuple[float, float, float]:
    """Agent ``a``'s steer-away push (px, py) and its largest weight: repulsion from
    everything within the avoidance distance ``avoid_m``, weighted by closeness and by
    how much the agent (heading (hx, hy)) heads towards it."""
    px = py = 0.0
    most = 0.0
    for c in range(clear.shape[1]):
        if clear[a, c] >= avoid_m:
            # weight 0 (+-0): adding it changes no bit of px, py (a sum from +0 is never -0)
            continue
        close = 1.0 - clear[a, c] / avoid_m
        close = min(max(close, 0.0), 1.0) ** 2
        facing = 0.5 * (1.0 - (normal[a, c, 0] * hx + normal[a, c, 1] * hy))
        weight = close * facing
        px += weight * normal[a, c, 0]
        py += weight * normal[a, c, 1]
        most = max(most, weight)
    return px, py, most


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _turn_towards(cross: float, along: float, left: bool) -> float:
    """The turn (rad) from the heading to a wanted direction ``along`` ahead of it and
    ``cross`` to its left, atan2(cross, along); where that lies behind (along < 0), the
    same size made counter-clockwise if ``left``, else clockwise."""
    turn = math.atan2(cross, along)
    if along < 0.0:
        return abs(turn) if left else -abs(turn)
    return turn


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _avoidance_turn(hx: float, hy: float, px: float, py: float, omega: float) -> float:
    """The turn (rad) from heading (hx, hy) to the wanted heading: ahead, pushed by the
    repulsion (px, py); ``omega`` is the agent's current turn rate."""
    cross = hx * py - hy * px
    along = 1.0 + AVOID_WEIGHT * (hx * px + hy * py)
    # where the wanted heading is behind, keep turning the way it turns now, so that
    # a head-on approach does not chatter between left and right
    return _turn_towards(AVOID_WEIGHT * cross, along, omega >= 0.0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _wall_follow_turn(
    clear: FloatArray,
    normal: FloatArray,
    a: int,
    hx: float,
    hy: float,
    px: float,
    py: float,
    state: NDArray[np.int64],
    wall_distance: float,
) -> float:
    """The wall-following turn (rad) of agent ``a``: wanted direction along the nearest
    wall, turned towards it when too far and away when too close, plus the repulsion.
    ``state[1]`` (1: wall on its right) flips where it turns round."""
    n_circles = clear.shape[1]
    wall0 = n_circles - 4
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
    # where it is blocked ahead, turn away from the followed wall (left if on the right)
    return _turn_towards(cross, along, state[1] == 1)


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
    contacts = 0
    moved = np.ones(n_agents, dtype=np.bool_)
    every = np.ones(n_agents, dtype=np.bool_)
    for s in range(noise.shape[0]):
        for a in range(n_agents):
            th = heading[a]
            robot = a == 0 and behaviour != BEHAVIOUR_WANDER
            if speed[a] == 0.0 and not (robot and behaviour == BEHAVIOUR_WALL_FOLLOW):
                # an agent that does not drive turns at its bias (w below) and moves at
                # 0 * slow = 0: its repulsion and avoidance turn are not read (skipped)
                most = turn = 0.0
            else:
                hx, hy = math.cos(th), math.sin(th)
                px, py, most = _repulsion(clear, normal, a, avoid_m[a], hx, hy)
                if robot and behaviour == BEHAVIOUR_WALL_FOLLOW:
                    turn = _wall_follow_turn(clear, normal, a, hx, hy, px, py, state, wall_distance)
                else:
                    turn = _avoidance_turn(hx, hy, px, py, omega[a])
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
            # unicycle, midpoint rule for the arc; a step of 0 along a finite direction
            # adds +-0 to the position, which keeps its bits unless it is 0 (skipped)
            mid = th + 0.5 * dt * w
            step = v * dt
            moved[a] = not (
                step == 0.0 and math.isfinite(mid) and pos[a, 0] != 0.0 and pos[a, 1] != 0.0
            )
            if moved[a]:
                pos[a, 0] += step * math.cos(mid)
                pos[a, 1] += step * math.sin(mid)
            heading[a] = (th + dt * w + math.pi) % (2.0 * math.pi) - math.pi
            # noisy steering: exact OU update of the random turn rate
            omega_ou[a] = ou_phi * omega_ou[a] + ou_innov * noise[s, a]
        if _geometry_into(
            pos, static_xy, circle_r, radius, avoid_m, half_w, half_d, clear, normal, moved
        ):
            contacts += _resolve_contacts_into(pos, heading, n_static, clear, normal)
            _geometry_into(
                pos, static_xy, circle_r, radius, avoid_m, half_w, half_d, clear, normal, every
            )
    return contacts

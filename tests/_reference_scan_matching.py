"""The scan matcher's compiled kernels as they were before the fast path (bracket table,
cost only on the last pass, the refinement's first pass reused, frames prepared once per
recording): the reference the fast path must reproduce exactly (tests only)."""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from chronoception.arrays import FloatArray
from chronoception.perception.scan_matching_kernels import (
    CHAIN_COST_RATIO,
    COARSE_ITERATIONS,
    JUMP_ABS_M,
    JUMP_REL,
    TOL_M,
    TOL_RAD,
    UNASSOCIATED_COST,
    _arc_into,
    _damped_step,
    _surface_normals,
)


@numba.njit(error_model="numpy")
def _points(
    r: FloatArray, angles: FloatArray, range_max: float
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    m = r.shape[0]
    x = np.empty(m)
    y = np.empty(m)
    ok = np.empty(m, dtype=np.bool_)
    for j in range(m):
        ok[j] = (r[j] == r[j]) and r[j] < range_max and r[j] > 0.0
        x[j] = r[j] * math.cos(angles[j]) if ok[j] else 0.0
        y[j] = r[j] * math.sin(angles[j]) if ok[j] else 0.0
    return x, y, ok


@numba.njit(error_model="numpy")
def _gauss_newton(
    r_ref: FloatArray,
    x_ref: FloatArray,
    y_ref: FloatArray,
    ok_ref: NDArray[np.bool_],
    nx_ref: FloatArray,
    ny_ref: FloatArray,
    x_new: FloatArray,
    y_new: FloatArray,
    ok_new: NDArray[np.bool_],
    angle_min: float,
    increment: float,
    full: bool,
    scale: float,
    pose: FloatArray,
    iterations: int,
    hess: FloatArray,
    residuals: FloatArray,
) -> tuple[float, int]:
    """IRLS Gauss-Newton from ``pose`` (updated in place); returns (cost, n associated).

    ``hess`` [3, 3] receives sum w J J^T and ``residuals`` [M] the point-to-line
    residuals at the final pose (the pose after the last update is re-evaluated).
    """
    m_ref = r_ref.shape[0]
    m_new = x_new.shape[0]
    grad = np.empty(3)
    cost = 0.0
    n_assoc = 0
    for it in range(iterations + 1):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        for a in range(3):
            grad[a] = 0.0
            for b in range(3):
                hess[a, b] = 0.0
        cost = 0.0
        n_assoc = 0
        for i in range(m_new):
            residuals[i] = np.nan
            if not ok_new[i]:
                continue
            px = c * x_new[i] - s * y_new[i] + pose[0]
            py = s * x_new[i] + c * y_new[i] + pose[1]
            u = (math.atan2(py, px) - angle_min) / increment
            if full:
                u -= m_ref * math.floor(u / m_ref)
            j0 = math.floor(u)
            j1 = j0 + 1
            if full:
                j0 %= m_ref
                j1 %= m_ref
            elif j0 < 0 or j1 >= m_ref:
                cost += UNASSOCIATED_COST
                continue
            if not (ok_ref[j0] and ok_ref[j1]):
                cost += UNASSOCIATED_COST
                continue
            if abs(r_ref[j0] - r_ref[j1]) > JUMP_REL * max(r_ref[j0], r_ref[j1]) + JUMP_ABS_M:
                cost += UNASSOCIATED_COST
                continue
            # the surface between the two bracketing points: through the point at p's
            # fraction of the way, with the mean of their fitted normals
            f = u - math.floor(u)
            sx = x_ref[j0] + f * (x_ref[j1] - x_ref[j0])
            sy = y_ref[j0] + f * (y_ref[j1] - y_ref[j0])
            nx = nx_ref[j0] + nx_ref[j1]
            ny = ny_ref[j0] + ny_ref[j1]
            length = math.hypot(nx, ny)
            if not length > 1e-9:
                cost += UNASSOCIATED_COST
                continue
            nx /= length
            ny /= length
            e = nx * (px - sx) + ny * (py - sy)
            residuals[i] = e
            z = e / scale
            cost += math.log1p(z * z)
            n_assoc += 1
            w = 1.0 / (1.0 + z * z)
            # J = d e / d (t_x, t_y, dtheta); d p / d dtheta = (-(p_y - t_y), p_x - t_x)
            j2 = -nx * (py - pose[1]) + ny * (px - pose[0])
            grad[0] += w * nx * e
            grad[1] += w * ny * e
            grad[2] += w * j2 * e
            hess[0, 0] += w * nx * nx
            hess[0, 1] += w * nx * ny
            hess[0, 2] += w * nx * j2
            hess[1, 1] += w * ny * ny
            hess[1, 2] += w * ny * j2
            hess[2, 2] += w * j2 * j2
        hess[1, 0] = hess[0, 1]
        hess[2, 0] = hess[0, 2]
        hess[2, 1] = hess[1, 2]
        if it == iterations or n_assoc < 3:
            break
        ok, d0, d1, d2 = _damped_step(hess, grad)
        if not ok:
            break
        pose[0] += d0
        pose[1] += d1
        pose[2] += d2
        if abs(d0) + abs(d1) < TOL_M and abs(d2) < TOL_RAD:
            iterations = it + 1  # one more pass evaluates the final pose
    return cost, n_assoc


@numba.njit(error_model="numpy")
def _match_sequence(
    frames: FloatArray,
    angles: FloatArray,
    angle_min: float,
    increment: float,
    full: bool,
    range_max: float,
    v: FloatArray,
    w: FloatArray,
    gap_grid: FloatArray,
    rotation_offsets: FloatArray,
    scale: float,
    iterations: int,
    change_threshold: float,
    motions: FloatArray,
    hessians: FloatArray,
    counts: NDArray[np.int64],
    costs: FloatArray,
    variances: FloatArray,
) -> None:
    """Match every scan to the one before: frames [N, M], gap commands v, w [N-1] ->
    motions [N-1, 3], hessians [N-1, 3, 3], counts [N-1, 4] = (associated, valid,
    changed: unassociated or |e| > change_threshold, unassociated), costs [N-1],
    variances [N-1] (Cauchy-weighted mean square residual of the associated points).

    Starts: no motion, and the commanded arc over each gap of ``gap_grid`` - for the
    first pair; later pairs try the gap the previous pair's motion implies (gaps of one
    sequence are alike) and half and twice it instead, and every start also turned by
    each of ``rotation_offsets`` (commands predict the turn worst).
    """
    n, m = frames.shape
    residuals = np.empty(m)
    hess = np.empty((3, 3))
    pose = np.empty(3)
    best = np.empty(3)
    arc = np.empty(3)
    n_grid = gap_grid.shape[0]
    gaps = np.empty(max(n_grid, 3))
    x_ref, y_ref, ok_ref = _points(frames[0], angles, range_max)
    nx_ref, ny_ref = _surface_normals(frames[0], x_ref, y_ref, ok_ref, full)
    prev_gap = -1.0
    prev_cost = np.inf
    for k in range(n - 1):
        x_new, y_new, ok_new = _points(frames[k + 1], angles, range_max)
        if prev_gap > 0.0:
            n_gaps = 3
            gaps[0] = prev_gap
            gaps[1] = 0.5 * prev_gap
            gaps[2] = 2.0 * prev_gap
        else:
            n_gaps = n_grid
            for q in range(n_grid):
                gaps[q] = gap_grid[q]
        best_cost = np.inf
        moving = v[k] != 0.0 or w[k] != 0.0
        for q in range(-1, n_gaps if moving else 0):
            # after the previous pair's gap, the halved and doubled ones only if that
            # start matched worse than the previous pair did
            if prev_gap > 0.0 and q >= 1 and best_cost <= CHAIN_COST_RATIO * prev_cost:
                break
            for r in range(rotation_offsets.shape[0] if q >= 0 else 1):
                if q < 0:
                    pose[0] = pose[1] = pose[2] = 0.0
                else:
                    _arc_into(v[k], w[k], gaps[q], pose)
                    pose[2] += rotation_offsets[r]
                cost, _ = _gauss_newton(
                    frames[k], x_ref, y_ref, ok_ref, nx_ref, ny_ref, x_new, y_new, ok_new,
                    angle_min, increment, full, scale, pose, COARSE_ITERATIONS, hess, residuals,
                )  # fmt: skip
                if cost < best_cost:
                    best_cost = cost
                    for a in range(3):
                        best[a] = pose[a]
        for a in range(3):
            pose[a] = best[a]
        cost, n_assoc = _gauss_newton(
            frames[k], x_ref, y_ref, ok_ref, nx_ref, ny_ref, x_new, y_new, ok_new, angle_min,
            increment, full, scale, pose, iterations, hess, residuals,
        )  # fmt: skip
        n_valid = 0
        changed = 0
        unassociated = 0
        sw = 0.0
        swe2 = 0.0
        for i in range(m):
            if ok_new[i]:
                n_valid += 1
                e = residuals[i]
                if not (e == e):
                    unassociated += 1
                    changed += 1
                    continue
                if abs(e) > change_threshold:
                    changed += 1
                wt = 1.0 / (1.0 + (e / scale) ** 2)
                sw += wt
                swe2 += wt * e * e
        variances[k] = swe2 / sw if sw > 0.0 else np.nan
        for a in range(3):
            motions[k, a] = pose[a]
            for b in range(3):
                hessians[k, a, b] = hess[a, b]
        counts[k, 0] = n_assoc
        counts[k, 1] = n_valid
        counts[k, 2] = changed
        counts[k, 3] = unassociated
        costs[k] = cost
        prev_cost = cost
        # the gap this motion implies: least squares along the commanded motion per second
        _arc_into(v[k], w[k], 1.0, arc)
        norm = arc[0] * arc[0] + arc[1] * arc[1] + arc[2] * arc[2]
        if norm > 1e-12:
            g = (pose[0] * arc[0] + pose[1] * arc[1] + pose[2] * arc[2]) / norm
            prev_gap = g if g > 0.0 else -1.0
        else:
            prev_gap = -1.0
        x_ref, y_ref, ok_ref = x_new, y_new, ok_new
        nx_ref, ny_ref = _surface_normals(frames[k + 1], x_ref, y_ref, ok_ref, full)

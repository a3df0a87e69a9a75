"""The scan matcher's compiled kernels (:mod:`.scan_matching` describes the method).

A scan is prepared once (:func:`_prepare_scans`: its points, surface normals and the
table of the surfaces between neighbouring beams, :func:`_brackets`), whichever
scans it is then matched with; a Gauss-Newton pass (:func:`_evaluate`) reads only the
table and the new scan's points, and computes the robust cost and residuals only on
the last pass of a run (the intermediate ones need neither).  All of it compiled
with numba, without the GIL.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray

#: a jump in range between neighbouring beams larger than this share of the range
#: (plus JUMP_ABS_M) is a depth discontinuity, not a surface
JUMP_REL = 0.15
JUMP_ABS_M = 0.05
#: neighbours on each side that the surface normal at a beam is fitted to
NORMAL_HALF_WIDTH = 2
#: Gauss-Newton iterations from each start before the best start is refined
COARSE_ITERATIONS = 4
#: the update is small enough to stop (m, rad)
TOL_M = 1e-6
TOL_RAD = 1e-7
#: a pair whose start from the previous pair's gap matches at most this many times the
#: previous pair's final cost tries no other starts
CHAIN_COST_RATIO = 1.25
#: the robust cost of an unassociated point (so that starts that associate little lose)
UNASSOCIATED_COST = math.log1p(25.0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _unit_vectors(angles: FloatArray) -> tuple[FloatArray, FloatArray]:
    """cos and sin of every beam angle (once per geometry, not per scan)."""
    m = angles.shape[0]
    cos_a = np.empty(m)
    sin_a = np.empty(m)
    for j in range(m):
        cos_a[j] = math.cos(angles[j])
        sin_a[j] = math.sin(angles[j])
    return cos_a, sin_a


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _points(
    r: FloatArray, cos_a: FloatArray, sin_a: FloatArray, range_max: float
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    m = r.shape[0]
    x = np.empty(m)
    y = np.empty(m)
    ok = np.empty(m, dtype=np.bool_)
    for j in range(m):
        ok[j] = (r[j] == r[j]) and r[j] < range_max and r[j] > 0.0
        x[j] = r[j] * cos_a[j] if ok[j] else 0.0
        y[j] = r[j] * sin_a[j] if ok[j] else 0.0
    return x, y, ok


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _continuous(r: FloatArray, ok: NDArray[np.bool_], a: int, b: int) -> bool:
    """True if beams a and b are both in range and on one surface (no depth jump)."""
    return bool(ok[a] and ok[b] and abs(r[a] - r[b]) <= JUMP_REL * max(r[a], r[b]) + JUMP_ABS_M)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _surface_normals(
    r: FloatArray, x: FloatArray, y: FloatArray, ok: NDArray[np.bool_], full: bool
) -> tuple[FloatArray, FloatArray]:
    """Unit normal of the surface at every beam (facing the sensor), from the line fitted
    to the up to 2 * NORMAL_HALF_WIDTH + 1 neighbouring points on the same surface; NaN
    where fewer than two points are.  Adjacent points alone make noisy normals: beams
    1 degree apart at 2 m are 3.5 cm apart, against 1 cm of range noise."""
    m = r.shape[0]
    nx = np.full(m, np.nan)
    ny = np.full(m, np.nan)
    for j in range(m):
        if not ok[j]:
            continue
        lo = j
        for _ in range(NORMAL_HALF_WIDTH):
            prev = lo - 1
            if prev < 0:
                if not full:
                    break
                prev += m
            if not _continuous(r, ok, prev, lo % m):
                break
            lo -= 1
        hi = j
        for _ in range(NORMAL_HALF_WIDTH):
            nxt = hi + 1
            if nxt >= m and not full:
                break
            if not _continuous(r, ok, hi % m, nxt % m):
                break
            hi += 1
        count = hi - lo + 1
        if count < 2:
            continue
        mx = my = 0.0
        for q in range(lo, hi + 1):
            mx += x[q % m]
            my += y[q % m]
        mx /= count
        my /= count
        sxx = syy = sxy = 0.0
        for q in range(lo, hi + 1):
            dx = x[q % m] - mx
            dy = y[q % m] - my
            sxx += dx * dx
            syy += dy * dy
            sxy += dx * dy
        angle = 0.5 * math.atan2(2.0 * sxy, sxx - syy)  # direction of the fitted line
        ux, uy = -math.sin(angle), math.cos(angle)
        if ux * x[j] + uy * y[j] > 0.0:  # face the sensor
            ux, uy = -ux, -uy
        nx[j] = ux
        ny[j] = uy
    return nx, ny


#: columns of a reference scan's bracket table (:func:`_brackets`)
_SX, _SY, _DX, _DY, _NX, _NY = range(6)

#: a pair of scans to match, as :func:`_prepare_scans` makes them: (the reference's
#: bracket table [M, 6], the new scan's points x, y [M] and in-range flags [M])
Pair = tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _brackets(
    r: FloatArray,
    x: FloatArray,
    y: FloatArray,
    ok: NDArray[np.bool_],
    normal_x: FloatArray,
    normal_y: FloatArray,
    full: bool,
) -> FloatArray:
    """The surface between beams j and j + 1 of a reference scan, for every j: [M, 6] of
    (x_j, y_j, x_j+1 - x_j, y_j+1 - y_j, n_x, n_y), n the unit mean of the two fitted
    normals; n_x NaN where the two points are not one surface (either out of range, a
    depth jump, no normal) or j + 1 is past the last beam of a sector.  Everything
    :func:`_evaluate` needs of a bracket that does not depend on the motion, computed
    once per scan instead of once per point and Gauss-Newton pass."""
    m = r.shape[0]
    tab = np.full((m, 6), np.nan)
    for j0 in range(m):
        j1 = j0 + 1
        if j1 >= m:
            if not full:
                continue
            j1 = 0
        if not (ok[j0] and ok[j1]):
            continue
        if abs(r[j0] - r[j1]) > JUMP_REL * max(r[j0], r[j1]) + JUMP_ABS_M:
            continue
        nx = normal_x[j0] + normal_x[j1]
        ny = normal_y[j0] + normal_y[j1]
        length = math.hypot(nx, ny)
        if not length > 1e-9:
            continue
        tab[j0, _SX] = x[j0]
        tab[j0, _SY] = y[j0]
        tab[j0, _DX] = x[j1] - x[j0]
        tab[j0, _DY] = y[j1] - y[j0]
        tab[j0, _NX] = nx / length
        tab[j0, _NY] = ny / length
    return tab


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _damped_step(hess: FloatArray, grad: FloatArray) -> tuple[bool, float, float, float]:
    """The Levenberg-damped Gauss-Newton step -H^-1 g by the 3 x 3 adjugate (a tiny
    multiple of the diagonal keeps H invertible); False when H is not positive."""
    a00 = hess[0, 0] * (1.0 + 1e-9) + 1e-12
    a11 = hess[1, 1] * (1.0 + 1e-9) + 1e-12
    a22 = hess[2, 2] * (1.0 + 1e-9) + 1e-12
    a01, a02, a12 = hess[0, 1], hess[0, 2], hess[1, 2]
    det = (
        a00 * (a11 * a22 - a12 * a12)
        - a01 * (a01 * a22 - a12 * a02)
        + a02 * (a01 * a12 - a11 * a02)
    )
    if not det > 0.0:
        return False, 0.0, 0.0, 0.0
    i00 = (a11 * a22 - a12 * a12) / det
    i01 = (a02 * a12 - a01 * a22) / det
    i02 = (a01 * a12 - a02 * a11) / det
    i11 = (a00 * a22 - a02 * a02) / det
    i12 = (a01 * a02 - a00 * a12) / det
    i22 = (a00 * a11 - a01 * a01) / det
    d0 = -(i00 * grad[0] + i01 * grad[1] + i02 * grad[2])
    d1 = -(i01 * grad[0] + i11 * grad[1] + i12 * grad[2])
    d2 = -(i02 * grad[0] + i12 * grad[1] + i22 * grad[2])
    return True, d0, d1, d2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _evaluate(
    pair: Pair,
    geo: tuple[float, float, bool, float],
    pose: FloatArray,
    last: bool,
    hess: FloatArray,
    grad: FloatArray,
    residuals: FloatArray,
) -> tuple[float, int]:
    """One Gauss-Newton pass at ``pose``: ``grad`` [3] and ``hess`` [3, 3] (sum w J e and
    sum w J J^T) and the number of associated points; with ``last`` also the robust cost
    and ``residuals`` [M] (the intermediate passes need neither; the cost is 0 without).
    ``geo``: (angle_min, increment, full circle, Cauchy scale)."""
    tab, x_new, y_new, ok_new = pair
    angle_min, increment, full, scale = geo
    m_ref = tab.shape[0]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    for a in range(3):
        grad[a] = 0.0
        for b in range(3):
            hess[a, b] = 0.0
    cost = 0.0
    n_assoc = 0
    for i in range(x_new.shape[0]):
        if last:
            residuals[i] = np.nan
        if not ok_new[i]:
            continue
        px = c * x_new[i] - s * y_new[i] + pose[0]
        py = s * x_new[i] + c * y_new[i] + pose[1]
        u = (math.atan2(py, px) - angle_min) / increment
        if full:
            u -= m_ref * math.floor(u / m_ref)
        j0 = math.floor(u)
        if full:
            j0 %= m_ref
        elif j0 < 0 or j0 + 1 >= m_ref:
            cost += UNASSOCIATED_COST
            continue
        nx = tab[j0, _NX]
        if not (nx == nx):  # the bracketing points are no surface
            cost += UNASSOCIATED_COST
            continue
        ny = tab[j0, _NY]
        # the surface between the two bracketing points: through the point at p's
        # fraction of the way, with the mean of their fitted normals
        f = u - math.floor(u)
        sx = tab[j0, _SX] + f * tab[j0, _DX]
        sy = tab[j0, _SY] + f * tab[j0, _DY]
        e = nx * (px - sx) + ny * (py - sy)
        z = e / scale
        zz = z * z
        if last:
            residuals[i] = e
            cost += math.log1p(zz)
        n_assoc += 1
        w = 1.0 / (1.0 + zz)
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
    return cost, n_assoc


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gauss_newton(
    pair: Pair,
    geo: tuple[float, float, bool, float],
    pose: FloatArray,
    iterations: int,
    hess: FloatArray,
    grad: FloatArray,
    residuals: FloatArray,
    evaluated: bool,
    cost: float,
    n_assoc: int,
) -> tuple[float, int]:
    """IRLS Gauss-Newton from ``pose`` (updated in place); returns (cost, n associated).

    ``hess`` [3, 3] receives sum w J J^T and ``residuals`` [M] the point-to-line
    residuals at the final pose (the pose after the last update is re-evaluated).
    ``evaluated``: ``hess``, ``grad``, ``cost`` and ``n_assoc`` already hold the final
    pass of a run that ended at ``pose`` (the best coarse start): the first pass, which
    would recompute them, is skipped.
    """
    for it in range(iterations + 1):
        last = it == iterations
        if it > 0 or not evaluated:
            cost, n_assoc = _evaluate(pair, geo, pose, last, hess, grad, residuals)
        if last:
            break
        ok, d0, d1, d2 = _damped_step(hess, grad) if n_assoc >= 3 else (False, 0.0, 0.0, 0.0)
        if not ok:  # stuck: this pass is the final one
            return _evaluate(pair, geo, pose, True, hess, grad, residuals)
        pose[0] += d0
        pose[1] += d1
        pose[2] += d2
        if abs(d0) + abs(d1) < TOL_M and abs(d2) < TOL_RAD:
            iterations = it + 1  # one more pass evaluates the final pose
    return cost, n_assoc


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _arc_into(v: float, w: float, gap: float, out: FloatArray) -> None:
    """The unicycle's motion at (v, w) over ``gap`` (:func:`.motion.command_arc`)."""
    theta = w * gap
    half = 0.5 * theta
    chord = v * gap * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
    out[0] = chord * math.cos(half)
    out[1] = chord * math.sin(half)
    out[2] = theta


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _mounted_arc_into(
    v: float, w: float, gap: float, mount: tuple[float, float, float], out: FloatArray
) -> None:
    """The motion of a LIDAR at ``mount`` (x, y, yaw on the base) in its own frame while
    the base drives the arc (v, w) over ``gap``: M^-1 T M, i.e. the same turn and the
    translation R(-yaw) [t + (R(theta) - I) m] (:func:`.scan_matching.to_base_motion`
    inverts it).  At the centre, facing forward, the base's arc itself."""
    _arc_into(v, w, gap, out)
    mx, my, yaw = mount
    if mx == 0.0 and my == 0.0 and yaw == 0.0:
        return
    c, s = math.cos(out[2]), math.sin(out[2])
    tx = out[0] + (c - 1.0) * mx - s * my
    ty = out[1] + s * mx + (c - 1.0) * my
    cy, sy = math.cos(yaw), math.sin(yaw)
    out[0] = cy * tx + sy * ty
    out[1] = -sy * tx + cy * ty


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _prepare_scans(
    frames: FloatArray,
    cos_a: FloatArray,
    sin_a: FloatArray,
    range_max: float,
    full: bool,
    needed: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray]:
    """Points (x, y, in range) [N, M] and bracket tables [N, M, 6] (:func:`_brackets`)
    of the scans where ``needed`` [N] (the others are left unset): what matching a scan
    needs of it, whichever scans it is matched with."""
    n, m = frames.shape
    xs = np.empty((n, m))
    ys = np.empty((n, m))
    oks = np.zeros((n, m), dtype=np.bool_)
    tabs = np.empty((n, m, 6))
    for k in range(n):
        if not needed[k]:
            continue
        x, y, ok = _points(frames[k], cos_a, sin_a, range_max)
        normal_x, normal_y = _surface_normals(frames[k], x, y, ok, full)
        xs[k] = x
        ys[k] = y
        oks[k] = ok
        tabs[k] = _brackets(frames[k], x, y, ok, normal_x, normal_y, full)
    return xs, ys, oks, tabs


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _best_start(
    pair: Pair,
    geo: tuple[float, float, bool, float],
    v: float,
    w: float,
    gaps: FloatArray,
    n_gaps: int,
    chained: bool,
    prev_cost: float,
    rotation_offsets: FloatArray,
    mount: tuple[float, float, float],
    best: FloatArray,
    best_hess: FloatArray,
    best_grad: FloatArray,
    residuals: FloatArray,
) -> tuple[bool, float, int]:
    """The start of a pair with the lowest robust cost after ``COARSE_ITERATIONS``: no
    motion, and the commanded arc over each of ``gaps[:n_gaps]`` turned by each of
    ``rotation_offsets``; ``chained`` (the gaps are the previous pair's and half and
    twice it): the halved and doubled ones only if the first matched worse than the
    previous pair did.  Fills ``best`` (its pose after the coarse iterations) and
    ``best_hess``, ``best_grad`` (its final pass); returns (found, cost, n associated)
    (found False: no start had a finite cost, ``best`` left as it was)."""
    pose = np.empty(3)
    hess = np.empty((3, 3))
    grad = np.empty(3)
    best_cost = np.inf
    best_n = 0
    found = False
    moving = v != 0.0 or w != 0.0
    for q in range(-1, n_gaps if moving else 0):
        if chained and q >= 1 and best_cost <= CHAIN_COST_RATIO * prev_cost:
            break
        for r in range(rotation_offsets.shape[0] if q >= 0 else 1):
            if q < 0:
                pose[0] = pose[1] = pose[2] = 0.0
            else:
                _mounted_arc_into(v, w, gaps[q], mount, pose)
                pose[2] += rotation_offsets[r]
            cost, n_assoc = _gauss_newton(
                pair, geo, pose, COARSE_ITERATIONS, hess, grad, residuals, False, 0.0, 0
            )
            if cost < best_cost:
                best_cost, best_n, found = cost, n_assoc, True
                best[:] = pose
                best_hess[:, :] = hess
                best_grad[:] = grad
    return found, best_cost, best_n


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _residual_summary(
    residuals: FloatArray, ok_new: NDArray[np.bool_], scale: float, change_threshold: float
) -> tuple[int, int, int, float]:
    """(valid, changed: unassociated or |e| > change_threshold, unassociated) points of
    the new scan, and the Cauchy-weighted mean square residual of the associated ones."""
    n_valid = 0
    changed = 0
    unassociated = 0
    sw = 0.0
    swe2 = 0.0
    for i in range(residuals.shape[0]):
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
    return n_valid, changed, unassociated, swe2 / sw if sw > 0.0 else np.nan


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _match_sequence(
    xs: FloatArray,
    ys: FloatArray,
    oks: NDArray[np.bool_],
    tabs: FloatArray,
    index: NDArray[np.intp],
    geo: tuple[float, float, bool, float],
    v: FloatArray,
    w: FloatArray,
    gap_grid: FloatArray,
    rotation_offsets: FloatArray,
    mount: tuple[float, float, float],
    iterations: int,
    change_threshold: float,
    motions: FloatArray,
    hessians: FloatArray,
    counts: NDArray[np.int64],
    costs: FloatArray,
    variances: FloatArray,
) -> None:
    """Match every scan to the one before: scans ``index`` [N] of the prepared ones
    (:func:`_prepare_scans`), gap commands v, w [N-1] -> motions [N-1, 3], hessians
    [N-1, 3, 3], counts [N-1, 4] = (associated, valid, changed: unassociated or
    |e| > change_threshold, unassociated), costs [N-1], variances [N-1]
    (:func:`_residual_summary`).  ``geo``: (angle_min, increment, full circle, scale).

    Starts (:func:`_best_start`): no motion, and the commanded arc over each gap of
    ``gap_grid`` - for the first pair; later pairs try the gap the previous pair's
    motion implies (gaps of one sequence are alike) and half and twice it instead, and
    every start also turned by each of ``rotation_offsets`` (commands predict the turn
    worst).  The arcs are the LIDAR's at ``mount`` on the base (:func:`_mounted_arc_into`);
    the motions are the LIDAR's, in its own frame.
    """
    scale = geo[3]
    m = xs.shape[1]
    residuals = np.empty(m)
    hess = np.empty((3, 3))
    grad = np.empty(3)
    pose = np.empty(3)
    best = np.empty(3)
    arc = np.empty(3)
    n_grid = gap_grid.shape[0]
    gaps = np.empty(max(n_grid, 3))
    prev_gap = -1.0
    prev_cost = np.inf
    for k in range(index.shape[0] - 1):
        new = index[k + 1]
        ok_new = oks[new]
        pair = (tabs[index[k]], xs[new], ys[new], ok_new)
        if prev_gap > 0.0:
            n_gaps = 3
            gaps[0] = prev_gap
            gaps[1] = 0.5 * prev_gap
            gaps[2] = 2.0 * prev_gap
        else:
            n_gaps = n_grid
            gaps[:n_grid] = gap_grid
        found, cost, n_assoc = _best_start(
            pair, geo, v[k], w[k], gaps, n_gaps, prev_gap > 0.0, prev_cost, rotation_offsets,
            mount, best, hess, grad, residuals,
        )  # fmt: skip
        pose[:] = best
        # the refinement's first pass would recompute the best start's last one
        cost, n_assoc = _gauss_newton(
            pair, geo, pose, iterations, hess, grad, residuals, found, cost, n_assoc
        )
        n_valid, changed, unassociated, variances[k] = _residual_summary(
            residuals, ok_new, scale, change_threshold
        )
        motions[k] = pose
        hessians[k] = hess
        counts[k, 0] = n_assoc
        counts[k, 1] = n_valid
        counts[k, 2] = changed
        counts[k, 3] = unassociated
        costs[k] = cost
        prev_cost = cost
        # the gap this motion implies: least squares along the commanded motion per second
        _mounted_arc_into(v[k], w[k], 1.0, mount, arc)
        norm = arc[0] * arc[0] + arc[1] * arc[1] + arc[2] * arc[2]
        if norm > 1e-12:
            g = (pose[0] * arc[0] + pose[1] * arc[1] + pose[2] * arc[2]) / norm
            prev_gap = g if g > 0.0 else -1.0
        else:
            prev_gap = -1.0

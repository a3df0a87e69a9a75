"""Scan matching: the rigid motion of a 2-D LIDAR between two of its scans.

A scan is M ranges at known beam angles theta_j = angle_min + j * increment (a full
circle or a sector).  Between two scans the robot moves by a rigid motion
T = (t_x, t_y, dtheta): the pose of the second scan's frame in the first's.  The
static part of the world then appears in the second scan moved by T^-1; moving
obstacles, noise and newly seen surfaces do not.

:func:`match_scans` finds T by iteratively reweighted Gauss-Newton on point-to-line
residuals with projective association (Censi 2008, "PL-ICP"; Lu & Milios 1997): every
point q_i of the new scan is moved into the first scan's frame, p_i = R(dtheta) q_i + t,
and compared with the line through the two points of the first scan whose beams
bracket p_i's direction,

    e_i = n_i . (p_i - s_i),

s_i on the segment between the two points, n_i the mean of their surface normals (each
fitted to a few neighbouring points of one surface: the normal of two adjacent noisy
points alone is noisy),

with the Cauchy weight w_i = 1 / (1 + (e_i / c)^2) (residuals of moving things and
of surfaces seen in one scan only count little).  Pairs of bracketing points on either
side of a depth jump are not a surface: such points stay unassociated.  Several
starting motions are tried (the robot's commanded motion over a few candidate gaps:
the scan matcher needs a start within its basin, and the gap is what is unknown);
the one with the lowest robust cost goes on to convergence.

The result carries the Gauss-Newton information H = sum_i w_i J_i J_i^T (J_i =
d e_i / d T), so that the motion's uncertainty is c_H H^-1 for a scale c_H learnt at
calibration, and per-point residuals, from which the share of the scan that changed
by more than the static world explains is counted (:mod:`.scan_change`).

Costs O(M) per iteration and start; everything is compiled with numba.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray

__all__ = ["BeamGeometry", "ScanMatch", "match_scan_sequence", "match_scans"]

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


@dataclass(frozen=True)
class BeamGeometry:
    """Directions of a 2-D LIDAR's beams: theta_j = angle_min + j * increment (rad, robot
    frame, counter-clockwise), and the range beyond which a reading is a miss."""

    angle_min: float
    increment: float
    n_beams: int
    range_max: float = math.inf

    def __post_init__(self) -> None:
        if not (math.isfinite(self.angle_min) and math.isfinite(self.increment)):
            raise ValueError("beam 'angle_min' and 'increment' must be finite")
        if self.increment <= 0 or self.n_beams < 3:
            raise ValueError("a scan needs at least 3 beams at a positive angle increment")
        if (self.n_beams - 1) * self.increment >= 2 * math.pi + 0.5 * self.increment:
            raise ValueError("the beams span more than a full circle")
        if not self.range_max > 0:
            raise ValueError(f"'range_max' must be > 0, got {self.range_max}")

    @classmethod
    def from_angles(cls, angles: ArrayLike, range_max: float = math.inf) -> BeamGeometry:
        """From the beam angles [M]; they must be evenly spaced (to 1e-6 of a step)."""
        a = np.asarray(angles, dtype=np.float64)
        if a.ndim != 1 or a.size < 3 or not np.all(np.isfinite(a)):
            raise ValueError("'beam_angles' must be a 1-D array of at least 3 finite angles")
        steps = np.diff(a)
        inc = float(np.mean(steps))
        if inc <= 0 or np.max(np.abs(steps - inc)) > 1e-6 * max(inc, 1e-12) + 1e-12:
            raise ValueError("'beam_angles' must be increasing and evenly spaced")
        return cls(float(a[0]), inc, int(a.size), float(range_max))

    @property
    def full_circle(self) -> bool:
        """True if the beams go all the way round (the last neighbours the first)."""
        return abs(self.n_beams * self.increment - 2 * math.pi) < 0.5 * self.increment

    @property
    def angles(self) -> FloatArray:
        """The beam angles [M] (rad)."""
        out: FloatArray = self.angle_min + self.increment * np.arange(
            self.n_beams, dtype=np.float64
        )
        return out


@dataclass(frozen=True)
class ScanMatch:
    """Result of :func:`match_scans`: ``motion`` (t_x, t_y, dtheta) of the new scan's
    frame in the reference's, ``information`` [3, 3] (H), ``n_associated``, ``n_valid``
    (points of the new scan in range), ``cost`` (robust, with unassociated points) and
    ``residuals`` [M] (m; NaN where unassociated)."""

    motion: FloatArray
    information: FloatArray
    n_associated: int
    n_valid: int
    cost: float
    residuals: FloatArray


@numba.njit(cache=True, nogil=True, error_model="numpy")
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


def _as_frames(frames: ArrayLike, geometry: BeamGeometry) -> FloatArray:
    y = np.asarray(frames, dtype=np.float64)
    if y.ndim != 2 or y.shape[1] != geometry.n_beams:
        raise ValueError(
            f"scans must be an array [N, {geometry.n_beams}] (one range per beam), got shape {y.shape}"
        )
    if np.any(np.isinf(y)):
        raise ValueError("scans contain +-inf; mark missing ranges as NaN")
    return np.ascontiguousarray(y)


@dataclass(frozen=True)
class SequenceMatch:
    """Result of :func:`match_scan_sequence`, per pair k (scan k+1 against scan k).

    ``motions`` [N-1, 3] (t_x, t_y, dtheta) of scan k+1's frame in scan k's;
    ``information`` [N-1, 3, 3] (H); ``counts`` [N-1, 4] of int: associated, valid,
    changed (unassociated or a residual beyond the threshold) and unassociated points
    of scan k+1; ``costs`` [N-1] (robust); ``residual_var`` [N-1] (m^2, the
    Cauchy-weighted mean square residual: the scale of the matcher's uncertainty,
    residual_var * H^-1).
    """

    motions: FloatArray
    information: FloatArray
    counts: NDArray[np.int64]
    costs: FloatArray
    residual_var: FloatArray


def match_scan_sequence(
    frames: ArrayLike,
    geometry: BeamGeometry,
    v: ArrayLike,
    omega: ArrayLike,
    *,
    gap_grid_s: ArrayLike = (0.03, 0.1, 0.3, 1.0),
    rotation_offsets_rad: ArrayLike = (0.0,),
    scale_m: float = 0.05,
    iterations: int = 20,
    change_threshold_m: float = 0.2,
) -> SequenceMatch:
    """Match every scan of ``frames`` [N, M] to the one before it.

    Parameters
    ----------
    frames : array [N, M]
        Ranges (m), NaN = missing; readings at or beyond ``geometry.range_max`` are misses.
    geometry : BeamGeometry
    v, omega : array [N-1]
        The mean commanded speed (m/s) and turn rate (rad/s) over each gap
        (:func:`.motion.gap_commands`): the scan matcher starts on the commanded arc.
    gap_grid_s : array
        Gaps (s) whose commanded arcs are tried as starts for the first pair (later
        pairs start from the gap the pair before implies).
    rotation_offsets_rad : array
        Every start is also tried turned by each of these (rad).
    scale_m : float
        Scale c of the Cauchy weight (a few times the range noise).
    iterations : int
        Gauss-Newton iterations of the refinement.
    change_threshold_m : float
        A point of the new scan whose residual exceeds this (or which has no surface to
        match) counts as changed.

    Returns
    -------
    SequenceMatch
    """
    y = _as_frames(frames, geometry)
    n = y.shape[0]
    v_a = np.ascontiguousarray(np.asarray(v, dtype=np.float64).reshape(-1))
    w_a = np.ascontiguousarray(np.asarray(omega, dtype=np.float64).reshape(-1))
    if v_a.shape != (max(n - 1, 0),) or w_a.shape != v_a.shape:
        raise ValueError(f"'v' and 'omega' need one value per gap ({n - 1})")
    grid = np.ascontiguousarray(np.asarray(gap_grid_s, dtype=np.float64).reshape(-1))
    offsets = np.ascontiguousarray(np.asarray(rotation_offsets_rad, dtype=np.float64).reshape(-1))
    if grid.size < 1 or np.any(grid <= 0) or offsets.size < 1:
        raise ValueError("'gap_grid_s' needs positive gaps and 'rotation_offsets_rad' one value")
    if not (scale_m > 0 and change_threshold_m > 0 and iterations >= 1):
        raise ValueError("'scale_m' and 'change_threshold_m' must be > 0, 'iterations' >= 1")
    g = max(n - 1, 0)
    motions = np.zeros((g, 3))
    hessians = np.zeros((g, 3, 3))
    counts = np.zeros((g, 4), dtype=np.int64)
    costs = np.zeros(g)
    variances = np.zeros(g)
    if n >= 2:
        _match_sequence(
            y, geometry.angles, geometry.angle_min, geometry.increment, geometry.full_circle,
            geometry.range_max, v_a, w_a, grid, offsets, float(scale_m), int(iterations),
            float(change_threshold_m), motions, hessians, counts, costs, variances,
        )  # fmt: skip
    return SequenceMatch(motions, hessians, counts, costs, variances)


def match_scans(
    reference: ArrayLike,
    scan: ArrayLike,
    geometry: BeamGeometry,
    start: ArrayLike | None = None,
    *,
    scale_m: float = 0.05,
    iterations: int = 20,
) -> ScanMatch:
    """The rigid motion (t_x, t_y, dtheta) of ``scan``'s frame in ``reference``'s.

    ``start`` [3] or [K, 3]: starting motion(s), default none (0, 0, 0); the one with
    the lowest robust cost after a few iterations is refined.
    """
    ref = _as_frames(np.atleast_2d(np.asarray(reference, dtype=np.float64)), geometry)[0]
    new = _as_frames(np.atleast_2d(np.asarray(scan, dtype=np.float64)), geometry)[0]
    st = np.zeros((1, 3)) if start is None else np.atleast_2d(np.asarray(start, dtype=np.float64))
    if st.ndim != 2 or st.shape[1] != 3 or not np.all(np.isfinite(st)):
        raise ValueError(f"'start' must be [3] or [K, 3] finite, got shape {st.shape}")
    if not (scale_m > 0 and iterations >= 1):
        raise ValueError("'scale_m' must be > 0 and 'iterations' >= 1")
    x_ref, y_ref, ok_ref = _points(ref, geometry.angles, geometry.range_max)
    nx_ref, ny_ref = _surface_normals(ref, x_ref, y_ref, ok_ref, geometry.full_circle)
    x_new, y_new, ok_new = _points(new, geometry.angles, geometry.range_max)
    residuals = np.empty(geometry.n_beams)
    hess = np.empty((3, 3))
    args = (geometry.angle_min, geometry.increment, geometry.full_circle, float(scale_m))
    best, best_cost = st[0].copy(), math.inf
    for row in st:
        pose = row.copy()
        cost, _ = _gauss_newton(
            ref, x_ref, y_ref, ok_ref, nx_ref, ny_ref, x_new, y_new, ok_new, *args, pose,
            COARSE_ITERATIONS if len(st) > 1 else iterations, hess, residuals,
        )  # fmt: skip
        if cost < best_cost:
            best, best_cost = pose, cost
    pose = best.copy()
    cost, n_assoc = _gauss_newton(
        ref, x_ref, y_ref, ok_ref, nx_ref, ny_ref, x_new, y_new, ok_new, *args, pose, iterations,
        hess, residuals,
    )  # fmt: skip
    return ScanMatch(
        motion=pose,
        information=hess.copy(),
        n_associated=int(n_assoc),
        n_valid=int(ok_new.sum()),
        cost=float(cost),
        residuals=residuals.copy(),
    )

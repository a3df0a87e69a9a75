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

Costs O(M) per iteration and start; everything is compiled with numba
(:mod:`.scan_matching_kernels`).  A recording whose scans are matched in many sequences
(the calibration's overlapping windows) prepares each scan once (:func:`prepare_scans`,
:func:`match_prepared_sequence`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray
from ..lidar_mount import as_lidar_mount
from .scan_matching_kernels import (
    COARSE_ITERATIONS,
    _gauss_newton,
    _match_sequence,
    _prepare_scans,
    _unit_vectors,
)

__all__ = [
    "BeamGeometry",
    "PreparedScans",
    "ScanMatch",
    "match_prepared_sequence",
    "match_scan_sequence",
    "match_scans",
    "prepare_scans",
    "to_base_motion",
]

# the matcher's default settings (:func:`match_scan_sequence` describes them), the same
# wherever scans are matched: the scan-change model's features use them too
DEFAULT_GAP_GRID_S = (0.03, 0.1, 0.3, 1.0)
DEFAULT_ROTATION_OFFSETS_RAD = (0.0,)
DEFAULT_SCALE_M = 0.05
DEFAULT_ITERATIONS = 20
DEFAULT_CHANGE_THRESHOLD_M = 0.2


@dataclass(frozen=True)
class BeamGeometry:
    """Directions of a 2-D LIDAR's beams: theta_j = angle_min + j * increment (rad, robot
    frame, counter-clockwise), and the range beyond which a reading is a miss."""

    angle_min: float
    increment: float
    n_beams: int
    range_max: float = math.inf
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where the LIDAR sits on the base: (x forward, y left) in metres from the base's
    centre of rotation and its yaw in radians (ROS: base_link -> the scan's frame).  The
    commands move the base; the scans see the LIDAR move (:func:`to_base_motion`)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.angle_min) and math.isfinite(self.increment)):
            raise ValueError("beam 'angle_min' and 'increment' must be finite")
        object.__setattr__(self, "mount", as_lidar_mount(self.mount, "mount"))
        if self.increment <= 0 or self.n_beams < 3:
            raise ValueError("a scan needs at least 3 beams at a positive angle increment")
        if (self.n_beams - 1) * self.increment >= 2 * math.pi + 0.5 * self.increment:
            raise ValueError("the beams span more than a full circle")
        if not self.range_max > 0:
            raise ValueError(f"'range_max' must be > 0, got {self.range_max}")

    @classmethod
    def from_angles(
        cls,
        angles: ArrayLike,
        range_max: float = math.inf,
        mount: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> BeamGeometry:
        """From the beam angles [M]; they must be evenly spaced (to 1e-6 of a step)."""
        a = np.asarray(angles, dtype=np.float64)
        if a.ndim != 1 or a.size < 3 or not np.all(np.isfinite(a)):
            raise ValueError("'beam_angles' must be a 1-D array of at least 3 finite angles")
        steps = np.diff(a)
        inc = float(np.mean(steps))
        if inc <= 0 or np.max(np.abs(steps - inc)) > 1e-6 * max(inc, 1e-12) + 1e-12:
            raise ValueError("'beam_angles' must be increasing and evenly spaced")
        return cls(float(a[0]), inc, int(a.size), float(range_max), mount)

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


def _as_frames(
    frames: ArrayLike, geometry: BeamGeometry, rows: NDArray[np.bool_] | None = None
) -> FloatArray:
    y = np.asarray(frames, dtype=np.float64)
    if y.ndim != 2 or y.shape[1] != geometry.n_beams:
        raise ValueError(
            f"scans must be an array [N, {geometry.n_beams}] (one range per beam), got shape {y.shape}"
        )
    if np.any(np.isinf(y if rows is None or rows.all() else y[rows])):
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


@dataclass(frozen=True)
class PreparedScans:
    """Scans made ready for matching (:func:`prepare_scans`): their points ``x``, ``y``
    [N, M] (robot frame, m), ``ok`` [N, M] (in range) and bracket tables ``brackets``
    [N, M, 6] (the surfaces between neighbouring beams), for scans where ``needed``."""

    geometry: BeamGeometry
    x: FloatArray
    y: FloatArray
    ok: NDArray[np.bool_]
    brackets: FloatArray
    needed: NDArray[np.bool_]

    @property
    def n_scans(self) -> int:
        return int(self.x.shape[0])


def _kernel_geometry(geometry: BeamGeometry, scale_m: float) -> tuple[float, float, bool, float]:
    """The compiled matcher's ``geo``: (angle_min, increment, full circle, Cauchy scale)."""
    return (geometry.angle_min, geometry.increment, geometry.full_circle, float(scale_m))


def prepare_scans(
    frames: ArrayLike, geometry: BeamGeometry, needed: ArrayLike | None = None
) -> PreparedScans:
    """Points, normals and bracket tables of the scans ``frames`` [N, M] (those where
    ``needed`` [N], default all): computed once for a recording whose scans are matched
    in many sequences (:func:`match_prepared_sequence`)."""
    y = np.asarray(frames, dtype=np.float64)
    n = y.shape[0] if y.ndim == 2 else 0
    use = (
        np.ones(n, dtype=np.bool_)
        if needed is None
        else np.ascontiguousarray(np.asarray(needed, dtype=np.bool_).reshape(-1))
    )
    if use.shape != (n,):
        raise ValueError(f"'needed' must hold one flag per scan ({n})")
    # only the scans to be matched must be free of +-inf
    y = _as_frames(y, geometry, use)
    cos_a, sin_a = _unit_vectors(geometry.angles)
    xs, ys, oks, tabs = _prepare_scans(
        y, cos_a, sin_a, geometry.range_max, geometry.full_circle, use
    )
    return PreparedScans(geometry, xs, ys, oks, tabs, use)


def match_scan_sequence(
    frames: ArrayLike,
    geometry: BeamGeometry,
    v: ArrayLike,
    omega: ArrayLike,
    *,
    gap_grid_s: ArrayLike = DEFAULT_GAP_GRID_S,
    rotation_offsets_rad: ArrayLike = DEFAULT_ROTATION_OFFSETS_RAD,
    scale_m: float = DEFAULT_SCALE_M,
    iterations: int = DEFAULT_ITERATIONS,
    change_threshold_m: float = DEFAULT_CHANGE_THRESHOLD_M,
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
    prepared = prepare_scans(frames, geometry)
    return match_prepared_sequence(
        prepared, np.arange(prepared.n_scans), v, omega, gap_grid_s=gap_grid_s,
        rotation_offsets_rad=rotation_offsets_rad, scale_m=scale_m, iterations=iterations,
        change_threshold_m=change_threshold_m,
    )  # fmt: skip


def match_prepared_sequence(
    prepared: PreparedScans,
    index: ArrayLike,
    v: ArrayLike,
    omega: ArrayLike,
    *,
    gap_grid_s: ArrayLike = DEFAULT_GAP_GRID_S,
    rotation_offsets_rad: ArrayLike = DEFAULT_ROTATION_OFFSETS_RAD,
    scale_m: float = DEFAULT_SCALE_M,
    iterations: int = DEFAULT_ITERATIONS,
    change_threshold_m: float = DEFAULT_CHANGE_THRESHOLD_M,
) -> SequenceMatch:
    """:func:`match_scan_sequence` of the prepared scans ``index`` [N] (scan numbers of
    ``prepared``, in that order; the other arguments as there): the same result as
    matching those frames, without preparing a scan again for every sequence it is in."""
    idx = np.ascontiguousarray(np.asarray(index).reshape(-1))
    if idx.dtype.kind not in "iu" or np.any(idx < 0) or np.any(idx >= prepared.n_scans):
        raise ValueError(f"'index' must hold scan numbers in [0, {prepared.n_scans})")
    idx = idx.astype(np.intp, copy=False)
    if not np.all(prepared.needed[idx]):
        raise ValueError("'index' names scans that were not prepared ('needed' False)")
    n = idx.size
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
    geometry = prepared.geometry
    geo = _kernel_geometry(geometry, scale_m)
    if n >= 2:
        _match_sequence(
            prepared.x, prepared.y, prepared.ok, prepared.brackets, idx, geo, v_a, w_a, grid,
            offsets, geometry.mount, int(iterations), float(change_threshold_m), motions,
            hessians, counts, costs, variances,
        )  # fmt: skip
    return SequenceMatch(motions, hessians, counts, costs, variances)


def to_base_motion(
    motions: FloatArray, information: FloatArray, mount: tuple[float, float, float]
) -> tuple[FloatArray, FloatArray]:
    """The base's motions [G, 3] and their information [G, 3, 3] from a LIDAR's at
    ``mount`` (x, y, yaw) on it: for the LIDAR's (t_L, theta) in its own frame, the base
    turned by the same theta and moved t_b = R(yaw) t_L - (R(theta) - I) m (the inverse
    of the conjugation M^-1 T M); the information by the Jacobian J of that map, J^-T H
    J^-1.  At the centre, facing forward: the inputs themselves."""
    mx, my, yaw = (float(v) for v in mount)
    if mx == 0.0 and my == 0.0 and yaw == 0.0:
        return motions, information
    theta = motions[:, 2]
    c, s = np.cos(theta), np.sin(theta)
    cy, sy = math.cos(yaw), math.sin(yaw)
    out = np.empty_like(motions)
    out[:, 0] = cy * motions[:, 0] - sy * motions[:, 1] - ((c - 1.0) * mx - s * my)
    out[:, 1] = sy * motions[:, 0] + cy * motions[:, 1] - (s * mx + (c - 1.0) * my)
    out[:, 2] = theta
    # J^-1 = [[R(-yaw), -R(-yaw) d], [0, 0, 1]] with d = d t_b / d theta
    d = np.stack([s * mx + c * my, -c * mx + s * my], axis=1)  # [G, 2]
    inv = np.zeros((motions.shape[0], 3, 3))
    inv[:, 0, 0], inv[:, 0, 1], inv[:, 1, 0], inv[:, 1, 1] = cy, sy, -sy, cy
    inv[:, :2, 2] = -np.einsum("ij,gj->gi", np.array([[cy, sy], [-sy, cy]]), d)
    inv[:, 2, 2] = 1.0
    info = np.einsum("gji,gjk,gkl->gil", inv, information, inv)
    return out, info


def match_scans(
    reference: ArrayLike,
    scan: ArrayLike,
    geometry: BeamGeometry,
    start: ArrayLike | None = None,
    *,
    scale_m: float = DEFAULT_SCALE_M,
    iterations: int = DEFAULT_ITERATIONS,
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
    prep = prepare_scans(np.stack([ref, new]), geometry)
    ok_new = prep.ok[1]
    pair = (prep.brackets[0], prep.x[1], prep.y[1], ok_new)
    residuals = np.empty(geometry.n_beams)
    hess = np.empty((3, 3))
    grad = np.empty(3)
    geo = _kernel_geometry(geometry, scale_m)
    best, best_cost = st[0].copy(), math.inf
    for row in st:
        pose = row.copy()
        cost, _ = _gauss_newton(
            pair, geo, pose, COARSE_ITERATIONS if len(st) > 1 else iterations, hess, grad,
            residuals, False, 0.0, 0,
        )  # fmt: skip
        if cost < best_cost:
            best, best_cost = pose, cost
    pose = best.copy()
    cost, n_assoc = _gauss_newton(pair, geo, pose, iterations, hess, grad, residuals, False, 0.0, 0)
    return ScanMatch(
        motion=pose,
        information=hess.copy(),
        n_associated=int(n_assoc),
        n_valid=int(ok_new.sum()),
        cost=float(cost),
        residuals=residuals.copy(),
    )

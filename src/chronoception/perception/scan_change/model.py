"""The scan-change model: features of a scan pair, the self-motion and world-change
models and the fitted model (:class:`ScanChangeCalibration`); their likelihoods are in
:mod:`.likelihood`; see the package docstring."""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...arrays import FloatArray, IntArray
from ...json_format import JsonFormat
from ..motion import as_commands, gap_commands
from ..scan_matching import (
    DEFAULT_CHANGE_THRESHOLD_M,
    DEFAULT_SCALE_M,
    BeamGeometry,
    PreparedScans,
    match_prepared_sequence,
    prepare_scans,
    to_base_motion,
)

__all__ = [
    "ChangeModel",
    "MotionNoise",
    "ScanChangeCalibration",
    "ScanFeatures",
    "between_world_bias_sd",
    "movement_regime",
    "prepared_scan_features",
    "scan_features",
]

SCAN_CHANGE_FORMAT = "chronoception.scan-change/1"

#: window lengths (s) of the calibration windows (leave-one-run-out spread, kappa)
WINDOW_LENGTHS_S = (2.0, 5.0, 10.0, 20.0, 30.0)
#: the grid of one gap's length (s): log-spaced, GRID_PER_DECADE points per decade
GRID_PER_DECADE = 400
#: most calibration gaps used in a maximum-likelihood fit (a seeded subsample beyond)
MAX_FIT_GAPS = 10000
#: passes with the command terms of the motion covariance held at the previous pass's
#: mean gap (package doc, 5)
VARIANCE_PASSES = 2
#: share of the leave-one-run-out errors trimmed at each end for their mean
TRIM = 0.025
#: kappa is never below this
MIN_KAPPA = 0.05
#: a kappa below 1 (held-out errors narrower than the posterior) is recorded only from at
#: least this many held-out windows of one length (fewer: kappa >= 1); estimation uses
#: it only when asked to (``narrow=True``: measured on the perception benchmark, the
#: narrowing that is right at home under-covers where the world differs)
MIN_WINDOWS_TO_NARROW = 20
#: How far the bias of the model differs from one world to another: the standard
#: deviation, across the 12 robot worlds of the perception benchmark's development suite
#: (``DEFAULT_SUITE``, each calibrated on 4 x 300 s, seed 0), of their calibrations'
#: trimmed-mean held-out log errors at each window length of ``WINDOW_LENGTHS_S``
#: (``perception-benchmark`` reports it again as ``between_world_log_bias_sd``).  A
#: window outside its calibration's movement has this added to its variance: what the
#: bias is elsewhere is not known, but it has varied this much across our worlds.
BETWEEN_WORLD_LOG_BIAS_SD = (0.0345, 0.0135, 0.0069, 0.0118, 0.0171)
#: a window is inside the calibration's movement when its mean speed and turn rate lie
#: within [(1 - m) lo, (1 + m) hi] of the calibration windows' range at its length, and
#: its standing share at most hi + m_stand
REGIME_MARGIN = 0.1
REGIME_STAND_MARGIN = 0.05
#: a log evidence over the mean gap that varies by less than this is flat: the frames
#: carry no information about time
UNINFORMATIVE_LOG_EVIDENCE = 1e-6


def between_world_bias_sd(tau_s: float) -> float:
    """:data:`BETWEEN_WORLD_LOG_BIAS_SD` at ``tau_s`` (interpolated in log tau between
    ``WINDOW_LENGTHS_S``, constant beyond them)."""
    return float(
        np.interp(
            math.log(max(tau_s, 1e-12)),
            np.log(np.asarray(WINDOW_LENGTHS_S)),
            np.asarray(BETWEEN_WORLD_LOG_BIAS_SD),
        )
    )


# ----------------------------------------------------------------------------- features
@dataclass(frozen=True)
class ScanFeatures:
    """What the model reads from N frames and their commands (per gap k = 0..N-2).

    ``motion`` [G, 3] (t_x, t_y, dtheta) measured by scan matching, ``information``
    [G, 3, 3] (the matcher's H over its residual variance: its inverse is the
    covariance of the matched motion were the residuals independent), ``counts`` [G, 4] (associated, valid, changed, unassociated points of
    scan k+1), ``v``, ``omega`` [G] the mean commands over the gap, ``standing`` [G]
    True where the commands at both ends of the gap are zero (the robot stood still).
    """

    motion: FloatArray
    information: FloatArray
    counts: NDArray[np.int64]
    v: FloatArray
    omega: FloatArray
    standing: NDArray[np.bool_]

    @property
    def n_gaps(self) -> int:
        return int(self.v.shape[0])


def scan_features(
    frames: ArrayLike,
    commands: ArrayLike,
    geometry: BeamGeometry,
    *,
    scale_m: float = DEFAULT_SCALE_M,
    change_threshold_m: float = DEFAULT_CHANGE_THRESHOLD_M,
) -> ScanFeatures:
    """Match every frame to the one before it (:func:`.scan_matching.match_scan_sequence`),
    starting on the commanded arcs; frames [N >= 3, M] (ranges, NaN = missing), commands
    [N, 2] (the shape checked by :func:`.scan_matching.prepare_scans`, N by
    :func:`prepared_scan_features`)."""
    prepared = prepare_scans(frames, geometry)
    return prepared_scan_features(
        prepared,
        np.arange(prepared.n_scans),
        commands,
        scale_m=scale_m,
        change_threshold_m=change_threshold_m,
    )


def prepared_scan_features(
    prepared: PreparedScans,
    index: IntArray,
    commands: ArrayLike,
    *,
    scale_m: float = DEFAULT_SCALE_M,
    change_threshold_m: float = DEFAULT_CHANGE_THRESHOLD_M,
) -> ScanFeatures:
    """:func:`scan_features` of the scans ``index`` [N] of ``prepared``
    (:func:`.scan_matching.prepare_scans`), commands [N, 2] theirs: the same values,
    without preparing a scan again for every window it is in."""
    if index.shape[0] < 3:
        raise ValueError(
            f"the scan-change model needs at least 3 frames (2 gaps between scans), got "
            f"{index.shape[0]}; expected a window of 3 or more frames"
        )
    c = as_commands(commands, index.shape[0])
    v, w = gap_commands(c)
    match = match_prepared_sequence(
        prepared, index, v, w, scale_m=scale_m, change_threshold_m=change_threshold_m
    )
    still = np.all(c == 0.0, axis=1)
    # the matcher's covariance is residual_var * H^-1: scale the information by it, so
    # that noisier scans (or a poorer match) make a less certain motion
    var = np.where(np.isfinite(match.residual_var), match.residual_var, 1.0)
    info = match.information / np.maximum(var, 1e-12)[:, None, None]
    # the scans saw the LIDAR move; the commands and the model speak of the base
    motions, info = to_base_motion(match.motions, info, prepared.geometry.mount)
    return ScanFeatures(motions, info, match.counts, v, w, still[:-1] & still[1:])


def movement_regime(features: ScanFeatures) -> FloatArray:
    """What a window's own movement was: [mean |v| (m/s), mean |omega| (rad/s), share
    of gaps standing], from the commands alone."""
    return np.array(
        [
            float(np.mean(np.abs(features.v))),
            float(np.mean(np.abs(features.omega))),
            float(np.mean(features.standing)),
        ]
    )


# ----------------------------------------------------------------------------- models
def _log_floored(x: float) -> float:
    """log x of a positive parameter, taken at the smallest normal double where a fit
    drove it to 0 (the exp of a very negative log underflows): a finite start for the
    next fit, not -inf (or a math domain error)."""
    v = float(x)
    return math.log(v if v != 0.0 else sys.float_info.min)


def _zero_floored(values: tuple[float, ...]) -> FloatArray:
    """``values`` with an exact 0 (an underflowed variance) as the smallest normal double."""
    v = np.asarray(values, dtype=np.float64)
    return np.where(v == 0.0, sys.float_info.min, v)


@dataclass(frozen=True)
class MotionNoise:
    """How the measured motion of a gap relates to the commanded arc (package doc, 1).

    The mean: the arc of the commands times the gains, the gains changing slowly with
    the gap as (Delta / GAIN_REFERENCE_S)^power (commands err more over longer gaps),
    plus a constant offset along the motion (the scan matcher's own bias, a fraction of
    a millimetre).  The scatter: ``matcher_scale`` H^-1 + Delta^2 diag(b) + Delta^3
    diag(c), Student t with ``nu`` degrees of freedom.
    """

    gain_v: float = 1.0
    gain_w: float = 1.0
    matcher_scale: float = 1.0
    b_diag: tuple[float, float, float] = (1e-4, 1e-4, 1e-3)
    c_diag: tuple[float, float, float] = (1e-2, 1e-2, 1e-1)
    nu: float = 4.0
    power_v: float = 0.0
    power_w: float = 0.0
    offset_m: float = 0.0
    offset_rad: float = 0.0

    def to_vector(self) -> FloatArray:
        return np.array(
            [
                _log_floored(self.gain_v),
                _log_floored(self.gain_w),
                _log_floored(self.matcher_scale),
                # numpy's log, as the values have always been taken (bit for bit)
                *np.log(_zero_floored(self.b_diag)),
                *np.log(_zero_floored(self.c_diag)),
                _log_floored(self.nu - 2.0),
                self.power_v,
                self.power_w,
                1e3 * self.offset_m,
                1e3 * self.offset_rad,
            ]
        )

    @classmethod
    def from_vector(cls, p: FloatArray) -> MotionNoise:
        q = np.asarray(p, dtype=np.float64)
        e = np.exp(q[:10])
        return cls(
            float(e[0]),
            float(e[1]),
            float(e[2]),
            (float(e[3]), float(e[4]), float(e[5])),
            (float(e[6]), float(e[7]), float(e[8])),
            2.0 + float(e[9]),
            float(q[10]),
            float(q[11]),
            1e-3 * float(q[12]),
            1e-3 * float(q[13]),
        )

    def arrays(self) -> FloatArray:
        """The parameters of the compiled likelihood, in its order."""
        return np.array(
            [
                self.gain_v,
                self.gain_w,
                self.matcher_scale,
                *self.b_diag,
                *self.c_diag,
                self.nu,
                self.power_v,
                self.power_w,
                self.offset_m,
                self.offset_rad,
            ]
        )


@dataclass(frozen=True)
class ChangeModel:
    """How much of a standing robot's scan changes in a gap (package doc, 2)."""

    rate_per_s: float = 0.01
    false_share: float = 1e-3

    def to_vector(self) -> FloatArray:
        return np.array([_log_floored(self.rate_per_s), _log_floored(self.false_share)])

    @classmethod
    def from_vector(cls, p: FloatArray) -> ChangeModel:
        return cls(float(math.exp(p[0])), float(min(math.exp(p[1]), 0.5)))


# ----------------------------------------------------------------------------- calibration
def _geometry_dict(geometry: BeamGeometry) -> dict[str, Any]:
    """The beams as JSON; the mount only where it is not the default (at the centre,
    facing forward), so files without one read and write as before."""
    out = asdict(geometry)
    if tuple(out["mount"]) == (0.0, 0.0, 0.0):
        del out["mount"]
    else:
        out["mount"] = list(out["mount"])
    return out


@dataclass
class ScanChangeCalibration(JsonFormat):
    """A fitted scan-change model (see the package docstring).

    Attributes
    ----------
    geometry : BeamGeometry
        The LIDAR's beams.
    motion_noise : MotionNoise
    change : ChangeModel or None
        None: the world-change term is not used.
    jitter_sd : float
        s_j, the spread of log gap lengths about the mean gap.
    kappa_window_s, kappa, log_bias, log_bias_se : list of float
        Window lengths, and the spread factor kappa, the mean log error and its standard
        error measured there (leave one run out; module doc, 4).
    regime_min, regime_max : list of [float, float, float]
        Per window length, the range of the calibration windows' movement (mean
        commanded speed, mean |turn rate|, standing share; :func:`movement_regime`).
    gap_range_s : (float, float)
        Smallest and largest gap of the calibration windows.
    scale_m, change_threshold_m : float
        Scan-matching settings (features must be computed with these).
    n_frames : int
        Frames per calibration window (as estimation is meant to use).
    diagnostics : dict
        Per window length: z statistics of the leave-one-run-out estimates.
    """

    FORMAT: ClassVar[str] = SCAN_CHANGE_FORMAT
    FORMAT_NAME: ClassVar[str] = "scan-change calibration"

    geometry: BeamGeometry
    motion_noise: MotionNoise
    change: ChangeModel | None
    jitter_sd: float
    kappa_window_s: list[float]
    kappa: list[float]
    gap_range_s: tuple[float, float]
    log_bias: list[float] = field(default_factory=list)
    log_bias_se: list[float] = field(default_factory=list)
    regime_min: list[list[float]] = field(default_factory=list)
    regime_max: list[list[float]] = field(default_factory=list)
    scale_m: float = DEFAULT_SCALE_M
    change_threshold_m: float = DEFAULT_CHANGE_THRESHOLD_M
    n_frames: int = 60
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def kappa_at(self, tau_s: float) -> float:
        """kappa at ``tau_s``: log kappa interpolated linearly in log tau between the
        calibration window lengths (constant beyond them)."""
        if not self.kappa:
            return 1.0
        return math.exp(self._interpolate(np.log(np.asarray(self.kappa)), tau_s))

    def log_bias_at(self, tau_s: float) -> float:
        """The mean log error of held-out calibration windows at ``tau_s`` (interpolated
        as :meth:`kappa_at`)."""
        if not self.log_bias:
            return 0.0
        return self._interpolate(np.asarray(self.log_bias), tau_s)

    def log_bias_se_at(self, tau_s: float) -> float:
        """The standard error of :meth:`log_bias_at` (interpolated as :meth:`kappa_at`)."""
        if not self.log_bias_se:
            return 0.0
        return self._interpolate(np.asarray(self.log_bias_se), tau_s)

    def inside_regime(self, features: ScanFeatures, tau_s: float) -> bool:
        """Whether a window's movement lies within the calibration windows' range at
        the length nearest ``tau_s`` (always True for files without the ranges)."""
        if not self.regime_min:
            return True
        lengths = np.log(np.asarray(self.kappa_window_s, dtype=np.float64))
        j = int(np.argmin(np.abs(lengths - math.log(max(tau_s, 1e-12)))))
        lo, hi = np.asarray(self.regime_min[j]), np.asarray(self.regime_max[j])
        r = movement_regime(features)
        moving = bool(
            np.all(r[:2] >= (1.0 - REGIME_MARGIN) * lo[:2] - 1e-12)
            and np.all(r[:2] <= (1.0 + REGIME_MARGIN) * hi[:2] + 1e-12)
        )
        return moving and bool(r[2] <= hi[2] + REGIME_STAND_MARGIN)

    def _interpolate(self, values: FloatArray, tau_s: float) -> float:
        lengths = np.log(np.asarray(self.kappa_window_s, dtype=np.float64))
        return float(np.interp(math.log(max(tau_s, 1e-12)), lengths, values))

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": SCAN_CHANGE_FORMAT,
            "geometry": _geometry_dict(self.geometry),
            "motion_noise": asdict(self.motion_noise),
            "change": None if self.change is None else asdict(self.change),
            "jitter_sd": self.jitter_sd,
            "kappa_window_s": list(self.kappa_window_s),
            "kappa": list(self.kappa),
            "log_bias": list(self.log_bias),
            "log_bias_se": list(self.log_bias_se),
            "regime_min": [list(v) for v in self.regime_min],
            "regime_max": [list(v) for v in self.regime_max],
            "gap_range_s": list(self.gap_range_s),
            "scale_m": self.scale_m,
            "change_threshold_m": self.change_threshold_m,
            "n_frames": self.n_frames,
            "diagnostics": self.diagnostics,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ScanChangeCalibration:
        cls.check_format(data)
        try:
            geo = data["geometry"]
            mn = data["motion_noise"]
            ch = data["change"]
            return cls(
                geometry=BeamGeometry(
                    float(geo["angle_min"]),
                    float(geo["increment"]),
                    int(geo["n_beams"]),
                    float(geo["range_max"]),
                    tuple(float(v) for v in geo.get("mount", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
                ),
                motion_noise=MotionNoise(
                    float(mn["gain_v"]),
                    float(mn["gain_w"]),
                    float(mn["matcher_scale"]),
                    tuple(float(v) for v in mn["b_diag"]),  # type: ignore[arg-type]
                    tuple(float(v) for v in mn["c_diag"]),  # type: ignore[arg-type]
                    float(mn["nu"]),
                    float(mn.get("power_v", 0.0)),
                    float(mn.get("power_w", 0.0)),
                    float(mn.get("offset_m", 0.0)),
                    float(mn.get("offset_rad", 0.0)),
                ),
                change=None
                if ch is None
                else ChangeModel(float(ch["rate_per_s"]), float(ch["false_share"])),
                jitter_sd=float(data["jitter_sd"]),
                kappa_window_s=[float(v) for v in data["kappa_window_s"]],
                kappa=[float(v) for v in data["kappa"]],
                gap_range_s=(float(data["gap_range_s"][0]), float(data["gap_range_s"][1])),
                log_bias=[float(v) for v in data.get("log_bias", [])],
                log_bias_se=[float(v) for v in data.get("log_bias_se", [])],
                regime_min=[[float(x) for x in v] for v in data.get("regime_min", [])],
                regime_max=[[float(x) for x in v] for v in data.get("regime_max", [])],
                scale_m=float(data["scale_m"]),
                change_threshold_m=float(data["change_threshold_m"]),
                n_frames=int(data["n_frames"]),
                diagnostics=dict(data.get("diagnostics") or {}),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(
                f"scan-change calibration is missing or has a malformed field: {exc}"
            ) from None

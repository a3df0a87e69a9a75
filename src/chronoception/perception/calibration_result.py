"""The result of a calibration: kernel and mean of every sensor, and its JSON file format.

:class:`Calibration` is what :func:`.calibration.calibrate` returns and what every
estimator takes.  Its JSON form (``chronoception.calibration/1``) stores the
kernel with :meth:`.kernels.StateSpaceKernel.to_dict` (sums of OU terms in the
original ``rates`` / ``scales`` / ``noise`` layout, other kernels as a list of
terms), so files written before kernel terms existed load unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..arrays import FloatArray, IntArray
from ..json_format import JsonFormat
from .dependence import ScoreWindows
from .kernels import StateSpaceKernel, kernel_from_dict
from .spacing import FrameSpacing

__all__ = ["CALIBRATION_FORMAT", "Calibration"]

CALIBRATION_FORMAT = "chronoception.calibration/1"


def per_sensor_means(mean: ArrayLike, n_sensors: int) -> FloatArray:
    """``mean`` (one value, or one per sensor) as a new float array [n_sensors]."""
    values = np.asarray(mean, dtype=np.float64)
    try:
        return np.broadcast_to(values, (n_sensors,)).copy()
    except ValueError:
        raise ValueError(
            f"'mean' must be one value or one per sensor ({n_sensors}), got shape {values.shape}"
        ) from None


@dataclass
class Calibration(JsonFormat):
    """A fitted perception model: kernel and mean of every sensor.

    Attributes
    ----------
    kernel : StateSpaceKernel
        Shared (scalar parameters) or per-sensor (arrays of length ``n_sensors``).
        Excluded sensors carry placeholder parameters (the median of the others)
        and are never used.
    mean : ndarray [M]
        Calibrated mean of each sensor (GLS/REML estimate); new frames are centred
        with it, not with their own mean.
    n_sensors : int
        M, the number of sensors the calibration is for.
    included : ndarray of int
        Sensors that passed the checks, in increasing order.
    excluded : dict
        ``{sensor index: reason}`` for the others.
    stderr : dict
        Standard errors (delta method, from the observed information) of
        ``rate``, ``scale`` and ``noise`` (arrays [J, M] / [M], NaN where a
        parameter sits at its bound or for excluded sensors).
    interval95 : dict
        95 % intervals ``{name: (low, high)}`` with the same shapes, from the
        log-parameter Wald interval (positive by construction).
    frame_spacing : FrameSpacing or None
        The gaps between the calibration log's frames (:mod:`.spacing`); None for a
        calibration not fitted to a log.  ``frame_spacing.even`` False: the log's
        recorder does not keep a fixed rate (keyframes?), and frames from it break
        the estimate's assumption of evenly spaced frames.
    scan_change : ScanChangeCalibration or None
        The efference-copy model of a LIDAR log with velocity commands
        (:mod:`.scan_change`), used by ``estimate_elapsed_time(..., commands=...)``;
        None when the log had no commands.
    """

    FORMAT = CALIBRATION_FORMAT
    FORMAT_NAME = "chronoception calibration"

    kernel: StateSpaceKernel
    mean: FloatArray
    n_sensors: int
    included: IntArray
    excluded: dict[int, str] = field(default_factory=dict)
    stderr: dict[str, FloatArray] = field(default_factory=dict)
    interval95: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    shared: bool = False
    log_likelihood: float = float("nan")
    n_frames: int = 0
    duration_s: float = 0.0
    n_starts: int = 0
    acf_check: dict[str, Any] = field(default_factory=dict)
    selection: dict[str, Any] = field(default_factory=dict)
    score_windows: ScoreWindows | None = None
    frame_spacing: FrameSpacing | None = None
    scan_change: Any = None

    def __post_init__(self) -> None:
        self.mean = per_sensor_means(self.mean, self.n_sensors)
        self.included = np.asarray(self.included, dtype=np.intp)
        m = self.kernel.n_sensors
        if m is not None and m != self.n_sensors:
            raise ValueError(f"kernel is for {m} sensors but the calibration for {self.n_sensors}")
        if self.included.size == 0:
            raise ValueError("a calibration needs at least one usable sensor")
        if np.any(self.included < 0) or np.any(self.included >= self.n_sensors):
            raise ValueError("calibration lists included sensors outside 0..n_sensors-1")
        bad = self.included[~np.isfinite(self.mean[self.included])]
        if bad.size:
            raise ValueError(
                f"the mean of included sensor {int(bad[0])} is {self.mean[bad[0]]}: a "
                "calibration needs a finite mean for every sensor it uses"
            )

    @classmethod
    def from_kernel(
        cls, kernel: StateSpaceKernel, mean: ArrayLike = 0.0, n_sensors: int | None = None
    ) -> Calibration:
        """A calibration from a known kernel and mean (no fitting): all sensors included."""
        if not isinstance(kernel, StateSpaceKernel):
            raise TypeError("'kernel' must be a StateSpaceKernel (OUKernel, Matern32Kernel, ...)")
        if n_sensors is not None and (
            isinstance(n_sensors, bool) or not isinstance(n_sensors, int | np.integer)
        ):
            raise TypeError(f"'n_sensors' must be an integer, got {n_sensors!r}")
        m = n_sensors if n_sensors is not None else kernel.n_sensors
        if m is None:
            m = int(np.size(mean)) if np.ndim(mean) == 1 else None
        if m is None or m < 1:
            raise ValueError("give 'n_sensors' (or per-sensor kernel parameters or means)")
        return cls(
            kernel=kernel,
            mean=np.asarray(mean, dtype=np.float64),
            n_sensors=int(m),
            included=np.arange(m),
            shared=kernel.is_shared,
        )

    @property
    def kernel_family(self) -> str:
        """``ou``, ``ouJ`` or another family name (:attr:`.kernels.StateSpaceKernel.family`)."""
        return self.kernel.family

    def to_dict(self) -> dict[str, Any]:
        def enc(x: Any) -> Any:
            arr = np.asarray(x, dtype=np.float64)
            return (
                [None if not np.isfinite(v) else float(v) for v in arr.ravel()]
                if arr.ndim
                else (None if not np.isfinite(arr) else float(arr))
            )

        return {
            "format": CALIBRATION_FORMAT,
            "n_sensors": self.n_sensors,
            "shared": self.shared,
            "kernel": self.kernel.to_dict(),
            "mean": [float(v) for v in self.mean],
            "included": [int(i) for i in self.included],
            "excluded": {str(k): v for k, v in sorted(self.excluded.items())},
            "stderr": {k: enc(v) for k, v in self.stderr.items()},
            "stderr_shape": {k: list(np.shape(v)) for k, v in self.stderr.items()},
            "interval95": {k: [enc(lo), enc(hi)] for k, (lo, hi) in self.interval95.items()},
            "log_likelihood": None
            if not math.isfinite(self.log_likelihood)
            else self.log_likelihood,
            "n_frames": self.n_frames,
            "duration_s": self.duration_s,
            "acf_check": self.acf_check,
            "selection": self.selection,
            "score_windows": None if self.score_windows is None else self.score_windows.to_dict(),
            "frame_spacing": None if self.frame_spacing is None else self.frame_spacing.to_dict(),
            # only with an efference-copy model: files without one are as they were
            **({} if self.scan_change is None else {"scan_change": self.scan_change.to_dict()}),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Calibration:
        cls.check_format(data)
        try:
            kernel = kernel_from_dict(data["kernel"])
            stderr = {
                k: np.array(
                    [np.nan if v is None else v for v in np.ravel(vals)], dtype=np.float64
                ).reshape(data.get("stderr_shape", {}).get(k, [-1]))
                for k, vals in data.get("stderr", {}).items()
            }
            cal = cls(
                kernel=kernel,
                mean=np.asarray(data["mean"], dtype=np.float64),
                n_sensors=int(data["n_sensors"]),
                included=np.asarray(data["included"], dtype=np.intp),
                excluded={int(k): str(v) for k, v in data.get("excluded", {}).items()},
                stderr=stderr,
                shared=bool(data.get("shared", False)),
                log_likelihood=(
                    float("nan")
                    if data.get("log_likelihood") is None
                    else float(data["log_likelihood"])
                ),
                interval95={
                    k: tuple(  # type: ignore[misc]
                        np.array([np.nan if v is None else v for v in np.ravel(part)]).reshape(
                            data.get("stderr_shape", {}).get(k, [-1])
                        )
                        for part in pair
                    )
                    for k, pair in data.get("interval95", {}).items()
                },
                n_frames=int(data.get("n_frames", 0)),
                duration_s=float(data.get("duration_s", 0.0)),
                acf_check=dict(data.get("acf_check") or {}),
                selection=dict(data.get("selection") or {}),
                score_windows=(
                    None
                    if data.get("score_windows") is None
                    else ScoreWindows.from_dict(data["score_windows"])
                ),
                frame_spacing=(
                    None
                    if data.get("frame_spacing") is None
                    else FrameSpacing.from_dict(data["frame_spacing"])
                ),
                scan_change=_scan_change_from_dict(data.get("scan_change")),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"calibration is missing or has a malformed field: {exc}") from None
        return cal


def _scan_change_from_dict(data: Any) -> Any:
    """The efference-copy model of a calibration file (None when it has none)."""
    if data is None:
        return None
    from .scan_change import ScanChangeCalibration

    return ScanChangeCalibration.from_dict(data)

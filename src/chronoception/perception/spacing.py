"""Frame spacing: are a log's frames evenly spaced in time, as the estimate assumes?

The elapsed-time estimate takes N frames without timestamps and assumes them
evenly spaced over the interval, Delta = tau / (N - 1) (paper, Problem 1).  A
fixed-rate recorder gives that; a keyframe recorder (a frame stored when the
scene changed enough, or every few seconds) does not, and then the frames say
more about the recorder than about time.  Calibration knows the timestamps, so
it can tell: :func:`frame_spacing` summarises a log's gaps, and an uneven log is
reported with an :class:`UnevenSpacingWarning`.

"Evenly" is judged by the coefficient of variation of the gaps (sd / mean),
over the gaps within recordings: a gap longer than ``BREAK_FACTOR`` median gaps
is a break between recordings (see
:func:`~chronoception.perception.concatenate_recordings`) and is ignored.
Above ``UNEVEN_CV`` the frames are uneven.  A fixed-rate log with a little
jitter has a CV of a few per cent; one frame in 25 dropped gives about 0.2;
keyframes stored 0.4-3 s apart give 0.4-0.6.

The CV is a symptom, not the harm itself.  Gaps that vary at random, whatever the
frames show, cost little: on the OU world (15 sensors, 60 frames, 200 seeds,
standard error 0.005) the mean estimate of 10 and 30 s was 0.998 and 0.975 of
the truth with gaps of CV 0.45, and 1.004 and 1.008 with even gaps.
A keyframe recorder keeps a frame *because* it changed, so its frames change by
about the same amount whatever the time between them: that is what made the
estimate on a real keyframe log worse than counting frames, and what the
warning is for.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray, IntArray

__all__ = [
    "UNEVEN_CV",
    "FrameSpacing",
    "UnevenSpacingWarning",
    "frame_spacing",
    "recording_starts",
    "warn_if_uneven",
]

#: largest coefficient of variation of the gaps for which frames count as evenly spaced
UNEVEN_CV = 0.2
#: a gap longer than this many median gaps is a break between recordings (as in calibration)
BREAK_FACTOR = 100.0

#: what to do, said in every warning
_ADVICE = (
    "record at a fixed frame rate (no keyframes), or, where the timestamps are known, "
    "estimate on the real frames nearest an even time grid coarser than the longest gap "
    "(nearest_frames_in_time)"
)


class UnevenSpacingWarning(UserWarning):
    """A log's frames are not evenly spaced in time, as the elapsed-time estimate assumes."""


@dataclass(frozen=True)
class FrameSpacing:
    """The gaps between a log's frames (within recordings).

    Attributes
    ----------
    n_gaps : int
        Gaps within recordings (breaks between recordings are not counted).
    n_breaks : int
        Breaks between recordings (gaps over ``BREAK_FACTOR`` median gaps).
    median_s, min_s, max_s : float
        Median, smallest and largest gap within recordings (s).
    cv : float
        Coefficient of variation of those gaps, sd / mean (0 for one gap).
    threshold : float
        The CV above which the frames count as unevenly spaced.
    """

    n_gaps: int
    n_breaks: int
    median_s: float
    min_s: float
    max_s: float
    cv: float
    threshold: float = UNEVEN_CV

    @property
    def even(self) -> bool:
        """True when the gaps' CV is at most ``threshold``."""
        return self.cv <= self.threshold

    def message(self, what: str = "the log's frames") -> str:
        """One line: what was found, what the estimate assumes, what to do."""
        return (
            f"{what} are not evenly spaced in time: the gaps vary from {self.min_s:.3g} to "
            f"{self.max_s:.3g} s (median {self.median_s:.3g} s, coefficient of variation "
            f"{self.cv:.2f} > {self.threshold:g}); the elapsed-time estimate assumes frames "
            f"evenly spaced over the interval, so expect biased estimates from frames recorded "
            f"this way: {_ADVICE}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "even": self.even}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FrameSpacing:
        try:
            return cls(
                n_gaps=int(data["n_gaps"]),
                n_breaks=int(data["n_breaks"]),
                median_s=float(data["median_s"]),
                min_s=float(data["min_s"]),
                max_s=float(data["max_s"]),
                cv=float(data["cv"]),
                threshold=float(data.get("threshold", UNEVEN_CV)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"malformed frame spacing record: {exc}") from None


def as_timestamps(timestamps: ArrayLike, *, min_frames: int = 1) -> NDArray[np.float64]:
    """``timestamps`` as a float64 1-D array, finite and strictly increasing (else an error)."""
    try:
        t = np.asarray(timestamps, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError("'timestamps' must be a numeric 1-D array") from None
    if t.ndim != 1 or t.size < min_frames:
        raise ValueError(
            f"'timestamps' must be 1-D with at least {min_frames} frame(s), got shape {t.shape}"
        )
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("'timestamps' must be finite and strictly increasing")
    return t


def recording_starts(timestamps: FloatArray) -> IntArray:
    """The frames that start a new recording: those after a gap longer than
    ``BREAK_FACTOR`` median gaps (recordings joined by ``concatenate_recordings``, or a
    recording that paused).  ``timestamps`` [N], N >= 2, strictly increasing."""
    gaps = np.diff(timestamps)
    return np.flatnonzero(gaps > BREAK_FACTOR * float(np.median(gaps))) + 1


def frame_spacing(timestamps: ArrayLike) -> FrameSpacing:
    """Summarise the gaps between frames at ``timestamps`` (s, strictly increasing).

    Parameters
    ----------
    timestamps : array [N]
        Frame times in seconds, N >= 2, finite and strictly increasing.

    Returns
    -------
    FrameSpacing
        ``even`` says whether the estimate's assumption of evenly spaced frames holds.
    """
    gaps = np.diff(as_timestamps(timestamps, min_frames=2))
    within = gaps[gaps <= BREAK_FACTOR * float(np.median(gaps))]
    mean = float(within.mean())
    cv = float(within.std() / mean) if within.size > 1 else 0.0
    return FrameSpacing(
        n_gaps=int(within.size),
        n_breaks=int(gaps.size - within.size),
        median_s=float(np.median(within)),
        min_s=float(within.min()),
        max_s=float(within.max()),
        cv=cv if math.isfinite(cv) else 0.0,
    )


def warn_if_uneven(spacing: FrameSpacing | None, what: str, *, stacklevel: int = 2) -> None:
    """Issue one :class:`UnevenSpacingWarning` line when ``spacing`` is uneven.

    ``what`` names the frames (e.g. "the calibration log's frames"); ``stacklevel``
    counts from the caller, as for :func:`warnings.warn`.
    """
    if spacing is not None and not spacing.even:
        warnings.warn(spacing.message(what), UnevenSpacingWarning, stacklevel=stacklevel + 1)

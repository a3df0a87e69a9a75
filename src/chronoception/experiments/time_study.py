"""The elapsed-time estimation study: one protocol, one row schema, for ``reproduce``
(result 2, paper figure fig:time_estimate) and ``robot-study``.

Calibrate once on recordings with timestamps (:func:`calibrate_on_runs`), then estimate
intervals from windows of *other* recordings with the calibration held fixed and no
timestamps used: each window is reduced to the N real frames nearest an even grid
(``nearest_frames``), never interpolated. Every interval gives one row
(:func:`time_estimation_row`, fields :data:`ROW_FIELDS`).

How the test windows are cut is the caller's protocol, and the numbers depend on it, so
it is a parameter (:data:`Windowing`), as are the seeds:

* :func:`fresh_windows` - every window a recording of its own (reset with the next
  seed, record the interval): ``reproduce`` in the OU world;
* :func:`disjoint_windows` - disjoint windows cut from a few long runs, round robin
  over the runs: ``reproduce`` on the robot;
* :func:`spread_windows` - windows spread evenly over each run (overlapping when the
  runs are short): ``robot-study``.

:func:`run_time_study` ties them together; the callers only choose the world, the
seeds and the windowing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray
from ..perception import (
    Calibration,
    CountingClock,
    ScanChangeCalibration,
    calibrate,
    concatenate_recordings,
    estimate_elapsed_time,
    estimate_elapsed_time_from_scans,
    nearest_frames,
)
from ..worlds import World, record_runs

__all__ = [
    "N_BOOTSTRAP",
    "PAPER_TIME_TABLE",
    "ROW_FIELDS",
    "Window",
    "WindowEstimates",
    "Windowing",
    "calibrate_on_runs",
    "disjoint_windows",
    "estimate_windows",
    "fresh_windows",
    "run_time_study",
    "spread_windows",
    "time_estimation_row",
]

Seed = int | np.random.Generator

#: The paper's own table of time estimates (commented out in its source, beside the
#: figure): real s -> (mean s, sd s).
PAPER_TIME_TABLE: dict[float, tuple[float, float]] = {
    2.0: (2.15, 1.13),
    3.0: (3.28, 1.69),
    5.0: (4.45, 2.17),
    7.0: (6.45, 2.41),
    9.0: (8.50, 3.68),
    10.0: (12.4, 4.1),
    12.0: (13.9, 5.37),
    14.0: (15.6, 5.9),
    15.0: (16.5, 6.6),
    17.0: (19.3, 8.4),
    20.0: (21.9, 9.3),
    22.0: (25.6, 10.6),
    25.0: (31.3, 10.2),
    30.0: (31.3, 12.1),
}

#: The fields of a row, in order (:func:`time_estimation_row`).
ROW_FIELDS: tuple[str, ...] = (
    "true_s",
    "n_trials",
    "n_failed",
    "n_runs",
    "mean_s",
    "median_s",
    "sd_s",
    "cv",
    "rel_error",
    "rel_bias",
    "rel_error_se",
    "median_rel_error",
    "coverage95",
    "rel_width95",
    "crb_sd_s",
    "mean_posterior_sd_s",
    "mean_inflation",
    "counting_clock_mean_s",
    "rel_error_boot_se",
    "median_rel_error_boot_se",
    "cv_boot_se",
    "coverage95_boot_se",
    "rel_width95_boot_se",
    "paper_mean_s",
    "paper_sd_s",
)

#: Bootstrap resamples (over runs) of the ``*_boot_se`` fields.
N_BOOTSTRAP = 1000

#: The statistics the bootstrap resamples, in the order of :func:`_cell_stats`.
_BOOT_STATS = ("rel_error", "median_rel_error", "cv", "coverage95", "rel_width95")


@dataclass(frozen=True)
class Window:
    """What the estimator sees of one test interval."""

    frames: FloatArray
    """[N, M]: the N real frames nearest an even grid of the window."""
    n_recorded: int
    """Frames the window holds: a clock, read only by the counting baseline."""
    run: int = 0
    """Index of the recording the window was cut from (windows of one run are dependent:
    the bootstrap resamples runs, not windows)."""
    commands: FloatArray | None = None
    """[N, 2]: the robot's velocity commands at those frames (the efference copy), if
    the recording has them."""


#: A windowing: interval (s) -> the windows of that interval.
Windowing = Callable[[float], list[Window]]


def calibrate_on_runs(
    world: World,
    seeds: Sequence[Seed],
    duration_s: float,
    warmup_s: float = 0.0,
    **options: Any,
) -> Calibration:
    """Calibrate (REML, :func:`~chronoception.perception.calibrate` with ``options``) on
    one recording of ``duration_s`` per seed, each after a reset and ``warmup_s`` seconds
    dropped, joined with ``concatenate_recordings`` (runs differ in how busy they are)."""
    runs = record_runs(world, seeds, duration_s, warmup_s)
    return calibrate(*concatenate_recordings([(frames, t) for t, frames in runs]), **options)


def _reduced(frames: FloatArray, n_frames: int) -> FloatArray:
    return frames[nearest_frames(len(frames), n_frames)]


def fresh_windows(
    world: World, seeds: Iterator[Seed], tau: float, count: int, n_frames: int
) -> list[Window]:
    """``count`` windows, each a new recording of ``tau`` seconds (reset with the next of
    ``seeds``: the same generator again and again draws one stream)."""
    out = []
    for r in range(count):
        world.reset(next(seeds))
        frames = world.advance(tau)[1]
        out.append(Window(_reduced(frames, n_frames), len(frames), r))
    return out


def disjoint_windows(
    runs: Sequence[FloatArray],
    tau: float,
    count: int,
    rate_hz: float,
    n_frames: int,
    commands: Sequence[FloatArray] | None = None,
) -> list[Window]:
    """Up to ``count`` disjoint windows of ``round(tau * rate_hz) + 1`` frames, taken
    round robin over the runs (frames [n, M] each; ``commands`` [n, 2] each, if given,
    go with them): the first window of every run, then the second, ..."""
    n = round(tau * rate_hz) + 1
    starts = [range(0, len(run) - n + 1, n) for run in runs]
    out: list[Window] = []
    for j in range(max(len(s) for s in starts)):
        for r, s in enumerate(starts):
            if j < len(s) and len(out) < count:
                idx = s[j] + nearest_frames(n, n_frames)
                cmd = None if commands is None else commands[r][idx]
                out.append(Window(runs[r][idx], n, r, cmd))
    return out


def spread_windows(
    runs: Sequence[tuple[FloatArray, FloatArray]], tau: float, count: int, n_frames: int
) -> list[Window]:
    """``count`` windows of ``tau`` seconds spread evenly over the runs (timestamps,
    frames): the same number from each run (up to one), as few overlaps as the runs
    allow."""
    per_run = [max(1, count // len(runs) + (i < count % len(runs))) for i in range(len(runs))]
    out = []
    for r, ((t, frames), k) in enumerate(zip(runs, per_run, strict=True)):
        latest = t[-1] - tau
        if latest < t[0]:
            raise ValueError(
                f"test recordings of {t[-1] - t[0]:g} s are too short for {tau:g} s intervals"
            )
        for start in np.linspace(t[0], latest, k):
            lo = int(np.searchsorted(t, start - 1e-9))
            hi = int(np.searchsorted(t, start + tau + 1e-9))
            out.append(Window(_reduced(frames[lo:hi], n_frames), hi - lo, r))
    return out[:count]


@dataclass(frozen=True)
class WindowEstimates:
    """The estimate of every window of one interval, as arrays (NaN: the estimate failed)."""

    map_s: FloatArray
    low95_s: FloatArray
    high95_s: FloatArray
    crb_sd_s: FloatArray
    posterior_sd_s: FloatArray
    inflation: FloatArray
    counting_clock_s: FloatArray
    run: NDArray[np.intp]

    def select(self, keep: NDArray[np.bool_]) -> WindowEstimates:
        """The windows where ``keep`` is True."""
        return WindowEstimates(**{k: v[keep] for k, v in vars(self).items()})


def estimate_windows(
    windows: Sequence[Window],
    calibration: Calibration | ScanChangeCalibration,
    rate_hz: float,
) -> WindowEstimates:
    """``estimate_elapsed_time`` (the library's defaults) on every window - with a
    :class:`ScanChangeCalibration`, ``estimate_elapsed_time_from_scans`` on the frames
    and the window's commands - and the frame-counting clock of a ``rate_hz`` sensor on
    the window's recorded frames."""
    clock = CountingClock(rate_hz)
    values = np.empty((len(windows), 7))
    for i, window in enumerate(windows):
        if isinstance(calibration, ScanChangeCalibration):
            if window.commands is None:
                raise ValueError("the scan-change model needs windows with commands")
            est = estimate_elapsed_time_from_scans(window.frames, window.commands, calibration)
        else:
            est = estimate_elapsed_time(window.frames, calibration)
        values[i] = (
            est.map,
            est.interval95[0],
            est.interval95[1],
            est.crb_sd,
            est.sd,
            est.inflation,
            clock.count(window.n_recorded),
        )
    columns = [np.ascontiguousarray(values[:, j]) for j in range(7)]
    return WindowEstimates(
        map_s=columns[0],
        low95_s=columns[1],
        high95_s=columns[2],
        crb_sd_s=columns[3],
        posterior_sd_s=columns[4],
        inflation=columns[5],
        counting_clock_s=columns[6],
        run=np.array([w.run for w in windows], dtype=np.intp),
    )


def _cell_stats(maps: FloatArray, low: FloatArray, high: FloatArray, true_s: float) -> FloatArray:
    """[rel_error, median_rel_error, cv, coverage95, rel_width95] of some windows."""
    mean = float(maps.mean())
    sd = float(maps.std(ddof=1)) if maps.size > 1 else math.nan
    return np.array(
        [
            mean / true_s - 1.0,
            float(np.median(maps)) / true_s - 1.0,
            sd / mean if mean != 0 else math.nan,
            float(np.mean((low <= true_s) & (true_s <= high))),
            float(np.mean((high - low) / true_s)),
        ]
    )


def _bootstrap_se(
    est: WindowEstimates, true_s: float, n_boot: int, rng: np.random.Generator | None
) -> dict[str, float]:
    """Standard errors of :data:`_BOOT_STATS` by a bootstrap over *runs* (a run's
    windows go together: they share its room, paths and how busy it was); NaN with fewer
    than two runs or no resamples."""
    names = [f"{k}_boot_se" for k in _BOOT_STATS]
    runs = np.unique(est.run)
    if n_boot < 2 or runs.size < 2 or rng is None:
        return dict.fromkeys(names, math.nan)
    members = [np.flatnonzero(est.run == r) for r in runs]
    boots = np.empty((n_boot, len(_BOOT_STATS)))
    for b in range(n_boot):
        pick = np.concatenate([members[i] for i in rng.integers(0, runs.size, runs.size)])
        boots[b] = _cell_stats(est.map_s[pick], est.low95_s[pick], est.high95_s[pick], true_s)
    se = np.nanstd(boots, axis=0, ddof=1)
    return {k: float(v) for k, v in zip(names, se, strict=True)}


def time_estimation_row(
    true_s: float,
    estimates: WindowEstimates,
    n_boot: int = 0,
    rng: np.random.Generator | None = None,
) -> dict[str, float]:
    """One row of the study (fields :data:`ROW_FIELDS`) from the windows of one interval.

    Windows whose estimate failed (NaN MAP) are left out and counted in ``n_failed``; with
    none left every statistic is NaN.

    Returns
    -------
    dict
        ``true_s`` (the interval), ``n_trials`` (windows estimated), ``n_failed``,
        ``n_runs`` (recordings they came from); ``mean_s``, ``median_s``, ``sd_s`` of the
        MAP; ``cv`` = sd / mean (the scalar property: constant CV = Weber's law);
        ``rel_error`` = mean / true - 1 (``rel_bias``: the same number, the name
        reproduce's results.json has always used); ``rel_error_se`` = sd / sqrt(n) / true
        (windows taken as independent); ``median_rel_error`` = median / true - 1;
        ``coverage95`` (share of 95 % intervals holding the truth) and ``rel_width95``
        (their mean width / true); ``crb_sd_s``, ``mean_posterior_sd_s``,
        ``mean_inflation`` (means of the Cramer-Rao sd, the posterior sd and its
        dependence inflation); ``counting_clock_mean_s`` (the frame-counting clock);
        ``*_boot_se`` (bootstrap over runs, ``n_boot`` resamples drawn from ``rng``; NaN
        with fewer than two runs); ``paper_mean_s``, ``paper_sd_s`` (the paper's table,
        NaN where it has no such interval).
    """
    ok = np.isfinite(estimates.map_s)
    est = estimates.select(ok)
    m = est.map_s
    n = int(m.size)
    if n == 0:  # every estimate failed: counts, and NaN for every statistic
        counts = {"true_s": true_s, "n_trials": 0, "n_failed": int(ok.size), "n_runs": 0}
        return {k: counts.get(k, math.nan) for k in ROW_FIELDS}
    mean = float(m.mean())
    sd = float(m.std(ddof=1)) if n > 1 else math.nan
    paper = PAPER_TIME_TABLE.get(true_s, (math.nan, math.nan))
    row: dict[str, float] = {
        "true_s": true_s,
        "n_trials": n,
        "n_failed": int(ok.size - n),
        "n_runs": int(np.unique(est.run).size),
        "mean_s": mean,
        "median_s": float(np.median(m)),
        "sd_s": sd,
        "cv": sd / mean,
        "rel_error": mean / true_s - 1.0,
        "rel_bias": mean / true_s - 1.0,
        "rel_error_se": float(sd / np.sqrt(n) / true_s),
        "median_rel_error": float(np.median(m) / true_s - 1.0),
        "coverage95": int(np.count_nonzero((est.low95_s <= true_s) & (true_s <= est.high95_s))) / n,
        "rel_width95": float(np.mean((est.high95_s - est.low95_s) / true_s)),
        "crb_sd_s": float(np.mean(est.crb_sd_s)),
        "mean_posterior_sd_s": float(np.mean(est.posterior_sd_s)),
        "mean_inflation": float(np.mean(est.inflation)),
        "counting_clock_mean_s": float(np.mean(est.counting_clock_s)),
        **_bootstrap_se(est, true_s, n_boot, rng),
        "paper_mean_s": paper[0],
        "paper_sd_s": paper[1],
    }
    return {k: row[k] for k in ROW_FIELDS}


def run_time_study(
    calibration: Calibration | ScanChangeCalibration,
    windows: Windowing,
    intervals_s: Sequence[float],
    rate_hz: float,
    boot_rng: np.random.Generator,
    n_boot: int = N_BOOTSTRAP,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, float]]:
    """One row per interval: estimate every window of ``windows(tau)`` with
    ``calibration`` held fixed (:func:`estimate_windows`), then
    :func:`time_estimation_row` (its bootstrap draws from ``boot_rng``, which no other
    part of the study uses, so it changes no other number)."""
    rows = []
    for tau in intervals_s:
        est = estimate_windows(windows(tau), calibration, rate_hz)
        rows.append(time_estimation_row(tau, est, n_boot, boot_rng))
        if progress is not None:
            progress(1)
    return rows

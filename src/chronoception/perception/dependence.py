"""Dependent sensors: an empirical sandwich correction measured at calibration.

The likelihood of paper eq. (2) treats the M sensors as independent.  The beams
of a LIDAR are not: a few moving things drive all of them, so the summed
log-likelihood is too sharp and the reported uncertainty too small, and the
"K most informative beams" are clusters of adjacent, redundant ones.

The calibration log knows the truth (it has timestamps), so the dependence can
be *measured* there rather than modelled: cut the log into windows of known
duration, take N real frames of each (as an estimate would), and record every
sensor's score u_i = d l_i / d log tau and observed information
I_i = -d^2 l_i / d(log tau)^2 at the true duration.  For a set S of sensors,

    kappa(S) = Var_w( sum_{i in S} u_wi ) / mean_w( sum_{i in S} I_wi )

is 1 when the model is right and the sensors independent (the information
identity), and > 1 when they are dependent or the kernel misfits: it is the
sandwich H^-1 J H^-1 / H^-1 ratio (Huber 1967; White 1982).  Estimation then
tempers the likelihood, p(tau | O) ~ L(tau)^(1/kappa) p(tau), which widens the
posterior by sqrt(kappa) and leaves the maximum-likelihood duration unchanged.
The same window scores drive a greedy, redundancy-aware choice of K sensors.
"""

from __future__ import annotations

import base64
import binascii
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..arrays import FloatArray, IntArray
from .kernels import StateSpaceKernel
from .likelihood import loglik_matrix
from .sampling import nearest_frames
from .spacing import BREAK_FACTOR, recording_starts
from .threads import map_threads, n_threads

__all__ = ["ScoreWindows", "measure_score_windows"]

#: candidate window lengths (s); those with at least ``MIN_WINDOWS`` windows in the log are used
WINDOW_LENGTHS_S = (2.0, 5.0, 10.0, 20.0, 30.0)
MIN_WINDOWS = 20
#: windows start every ``length / WINDOW_OVERLAP`` seconds: overlapping windows give a
#: steadier variance estimate from a log of fixed length
WINDOW_OVERLAP = 4
#: relative step for the numerical derivatives in log tau
_H = 0.02
#: rank of the score summary (principal components kept; 365 beams: a 0.64 MB file)
MAX_RANK = 40


@dataclass(frozen=True)
class ScoreWindows:
    """What estimation needs of the window scores, by window length (a compact summary).

    Estimation uses the scores only through their covariance across windows
    (kappa(S) needs Var_w(sum_S u) = 1_S' C 1_S, the greedy choice the same for
    growing sets) and the informations only through their mean over windows.  So
    the calibration keeps, per window length, the mean information of every
    sensor and the score covariance as a low-rank factor plus a diagonal,

        C ~= F F' + diag(d),   F [M, k],  d = diag(C) - rowsum(F^2) >= 0

    (the k = ``MAX_RANK`` leading principal components of the centred scores; the
    diagonal, and so every single sensor's kappa, is exact).  With at most
    ``MAX_RANK`` sensors or windows every component is kept and the summary is
    exact.  On the 365-beam robot log (300 s, 30 Hz) kappa of the whole scan and of
    random subsets was within 1.7 % of the windows' (median 0.06 %; its sampling error over 36-596
    overlapping windows is 10-50 %), and the greedy choice of 5-150 beams had a
    sandwich variance within 2.3 % of the choice made from every window.
    ``from_windows`` builds it; a file written before the summary (every window
    stored) loads into it.

    Attributes
    ----------
    window_s : ndarray [L]
        Window lengths (s), increasing.
    n_frames : int
        Frames per window (as an estimate would use).
    n_windows : ndarray of int [L]
        Windows scored at each length.
    info_mean : list of ndarray [M]
        Mean observed information of every sensor over the windows (0 for sensors
        not measured).
    score_factor : list of ndarray [M, k_l]
        F of each length.
    score_residual : list of ndarray [M]
        d of each length.
    """

    window_s: FloatArray
    n_frames: int
    n_windows: IntArray
    info_mean: list[FloatArray]
    score_factor: list[FloatArray]
    score_residual: list[FloatArray]

    @classmethod
    def from_windows(
        cls,
        window_s: ArrayLike,
        n_frames: int,
        scores: list[FloatArray],
        info: list[FloatArray],
        *,
        max_rank: int = MAX_RANK,
    ) -> ScoreWindows:
        """The summary of per-window scores and informations (lists of [W_l, M])."""
        factors, residuals, counts = [], [], []
        for u in scores:
            f, d = _low_rank_covariance(np.asarray(u, dtype=np.float64), max_rank)
            factors.append(f)
            residuals.append(d)
            counts.append(u.shape[0])
        return cls(
            window_s=np.asarray(window_s, dtype=np.float64),
            n_frames=int(n_frames),
            n_windows=np.asarray(counts, dtype=np.intp),
            info_mean=[np.asarray(i, dtype=np.float64).mean(axis=0) for i in info],
            score_factor=factors,
            score_residual=residuals,
        )

    def _level(self, tau: float) -> int:
        """Index of the window length nearest to tau in log scale."""
        return int(np.argmin(np.abs(np.log(self.window_s) - math.log(max(tau, 1e-12)))))

    def score_variance(self, sensors: ArrayLike, tau: float) -> float:
        """Var_w(sum_S u) at the window length nearest to ``tau``: 1_S' C 1_S."""
        idx = np.asarray(sensors, dtype=np.intp)
        lev = self._level(tau)
        g = self.score_factor[lev][idx].sum(axis=0)
        return float(g @ g + self.score_residual[lev][idx].sum())

    def inflation(self, sensors: ArrayLike, tau: float) -> float:
        """kappa(S) at the window length nearest to ``tau`` (never below 1)."""
        idx = np.asarray(sensors, dtype=np.intp)
        lev = self._level(tau)
        info = float(self.info_mean[lev][idx].sum())
        if info <= 0 or self.n_windows[lev] < 3:
            return 1.0
        return max(1.0, self.score_variance(idx, tau) / info)

    def select(self, candidates: ArrayLike, k: int, tau: float) -> IntArray:
        """Greedy choice of k sensors minimising the sandwich variance of the estimate.

        Var(log tau_hat) ~ Var(sum_S u) / (sum_S I)^2: each step adds the sensor that
        lowers it most, so a sensor that repeats what the chosen ones already say
        (its score moves with theirs) adds little.  With the summary,
        Var(sum_{S+j} u) = |g_S + F_j|^2 + d_S + d_j, g_S = sum_S F_i.
        """
        cand = np.asarray(candidates, dtype=np.intp)
        lev = self._level(tau)
        f = self.score_factor[lev][cand]  # [C, k]
        d = self.score_residual[lev][cand]
        info = self.info_mean[lev][cand]
        own = (f * f).sum(axis=1) + d  # Var(u_j)
        chosen: list[int] = []
        g = np.zeros(f.shape[1])
        total_d = 0.0
        total_i = 0.0
        remaining = np.ones(cand.size, dtype=bool)
        for _ in range(min(k, cand.size)):
            var = g @ g + total_d + 2.0 * (f @ g) + own
            # a sensor with no information at this window length (e.g. one that no window
            # saw twice) cannot lower the variance: it is never chosen, and never divided by
            crit = np.full(cand.size, np.inf)
            ok = remaining & (info > 0)
            crit[ok] = var[ok] / (total_i + info[ok]) ** 2
            j = int(np.argmin(crit))
            if not np.isfinite(crit[j]):
                break
            chosen.append(j)
            remaining[j] = False
            g = g + f[j]
            total_d += float(d[j])
            total_i += float(info[j])
        return np.sort(cand[chosen])

    def to_dict(self) -> dict[str, Any]:
        def enc(a: FloatArray) -> list[Any]:
            return [enc(r) if np.ndim(r) else float(f"{r:.6g}") for r in a]

        return {
            "layout": "summary",
            "window_s": [float(v) for v in self.window_s],
            "n_frames": self.n_frames,
            "n_windows": [int(v) for v in self.n_windows],
            "info_mean": [enc(a) for a in self.info_mean],
            # the bulk of the file (M x rank per length): float32, little-endian, base64
            "score_factor": [
                {
                    "shape": [int(v) for v in a.shape],
                    "float32_base64": base64.b64encode(a.astype("<f4").tobytes()).decode("ascii"),
                }
                for a in self.score_factor
            ],
            "score_residual": [enc(a) for a in self.score_residual],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ScoreWindows:
        """Read :meth:`to_dict` output, or the older layout that stored every window."""
        try:
            if data.get("layout") != "summary":  # before the summary: every window stored
                return cls.from_windows(
                    data["window_s"],
                    int(data["n_frames"]),
                    [np.asarray(a, dtype=np.float64) for a in data["scores"]],
                    [np.asarray(a, dtype=np.float64) for a in data["info"]],
                )
            m = len(data["info_mean"][0]) if data["info_mean"] else 0
            return cls(
                window_s=np.asarray(data["window_s"], dtype=np.float64),
                n_frames=int(data["n_frames"]),
                n_windows=np.asarray(data["n_windows"], dtype=np.intp),
                info_mean=[np.asarray(a, dtype=np.float64) for a in data["info_mean"]],
                score_factor=[_decode_factor(a, m) for a in data["score_factor"]],
                score_residual=[np.asarray(a, dtype=np.float64) for a in data["score_residual"]],
            )
        except (KeyError, TypeError, ValueError, IndexError, AttributeError, binascii.Error) as exc:
            raise ValueError(f"calibration has a malformed 'score_windows' field: {exc}") from None


def _decode_factor(block: dict[str, Any], m: int) -> FloatArray:
    """One ``score_factor`` entry of the file: float32 little-endian bytes in base64, [M, k]."""
    shape = [int(v) for v in block["shape"]]
    if len(shape) != 2 or shape[0] != m:
        raise ValueError(f"score factor of shape {shape} for {m} sensors")
    raw = base64.b64decode(block["float32_base64"], validate=True)
    return np.frombuffer(raw, dtype="<f4").astype(np.float64).reshape(shape)


def _low_rank_covariance(scores: FloatArray, max_rank: int) -> tuple[FloatArray, FloatArray]:
    """F [M, k] and d [M] with F F' + diag(d) ~= the covariance (ddof 1) of ``scores`` [W, M].

    F holds the k = ``max_rank`` leading principal components (SVD of the centred
    scores; all of them when there are fewer); d restores the diagonal exactly.
    """
    w, m = scores.shape
    centred = (scores - scores.mean(axis=0)) / math.sqrt(max(w - 1, 1))
    diag = (centred**2).sum(axis=0)
    if w < 2:
        return np.zeros((m, 0)), diag
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    k = min(sv.size, max_rank)
    factor = vt[:k].T * sv[:k]
    resid = np.maximum(diag - (factor**2).sum(axis=1), 0.0)
    return np.ascontiguousarray(factor), resid


def measure_score_windows(
    frames: FloatArray,
    timestamps: FloatArray,
    kernel: StateSpaceKernel,
    mean: FloatArray,
    sensors: IntArray,
    n_frames: int = 60,
    window_lengths_s: tuple[float, ...] = WINDOW_LENGTHS_S,
    n_jobs: int | None = None,
) -> ScoreWindows | None:
    """Scores and informations of ``sensors`` over non-overlapping windows of the log.

    Returns None when the log is too short for ``MIN_WINDOWS`` windows of the
    shortest length, or when fewer than two sensors are given.  The windows are
    scored on ``n_jobs`` threads (None: every core; the likelihoods are compiled
    without the GIL); the result does not depend on it.
    """
    m = frames.shape[1]
    if sensors.size < 2:
        return None
    gaps = np.diff(timestamps)
    med_dt = float(np.median(gaps))
    duration = float(gaps[gaps <= BREAK_FACTOR * med_dt].sum())
    lengths = [
        w for w in window_lengths_s if WINDOW_OVERLAP * (duration / w - 1) + 1 >= MIN_WINDOWS
    ]
    if not lengths:
        return None
    kern = kernel.select(sensors)
    centred = frames[:, sensors] - mean[sensors]
    # window starts within each recording (breaks between recordings split the log)
    starts = recording_starts(timestamps)
    seg_lo = np.concatenate([[0], starts])
    seg_hi = np.concatenate([starts - 1, [timestamps.size - 1]])
    windows: list[tuple[int, IntArray]] = []  # (length's index, frames of the window)
    for level, w in enumerate(lengths):
        starts = np.concatenate(
            [
                np.arange(timestamps[a], timestamps[b] - w, w / WINDOW_OVERLAP)
                for a, b in zip(seg_lo, seg_hi, strict=True)
            ]
        )
        for t0 in starts:
            lo = int(np.searchsorted(timestamps, t0, side="left"))
            hi = int(np.searchsorted(timestamps, t0 + w, side="right"))
            if hi - lo < 3 or np.max(np.diff(timestamps[lo:hi])) > BREAK_FACTOR * med_dt:
                continue  # too short, or across a break between recordings
            windows.append((level, lo + nearest_frames(hi - lo, n_frames)))

    def score(window: tuple[int, IntArray]) -> tuple[FloatArray, FloatArray]:
        idx = window[1]
        y = centred[idx]  # an all-NaN column contributes 0 to the likelihood
        tau = float(timestamps[idx[-1]] - timestamps[idx[0]])
        taus = tau * np.exp(np.array([-_H, 0.0, _H]))
        ll = loglik_matrix(y, kern, taus / (len(idx) - 1))  # [3, |S|]
        u = np.zeros(m)
        info = np.zeros(m)
        u[sensors] = (ll[2] - ll[0]) / (2 * _H)
        info[sensors] = -(ll[2] - 2 * ll[1] + ll[0]) / _H**2
        return u, info

    scored = map_threads(score, windows, n_threads(n_jobs))
    scores, infos, used = [], [], []
    for level, w in enumerate(lengths):
        rows = [r for (lev, _), r in zip(windows, scored, strict=True) if lev == level]
        if len(rows) >= MIN_WINDOWS:
            scores.append(np.array([u for u, _ in rows]))
            infos.append(np.array([i for _, i in rows]))
            used.append(w)
    if not used:
        return None
    return ScoreWindows.from_windows(np.array(used), n_frames, scores, infos)

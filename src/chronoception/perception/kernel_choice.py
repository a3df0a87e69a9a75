"""Kernel choice by BIC: ``calibrate(kernel="auto")`` fits the families of
:data:`AUTO_KERNELS` and keeps the one with the lowest BIC (-2 REML + parameters x log
observations), compared on the sensors every candidate kept.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from threadpoolctl import threadpool_limits

from .calibration import Calibrator
from .calibration_log import MIN_OBSERVED, validate_timestamps
from .calibration_result import Calibration
from .dependence import measure_score_windows
from .likelihood import as_frames
from .spacing import warn_if_uneven
from .threads import map_threads, n_threads

__all__ = ["AUTO_KERNELS", "CONCURRENT_CANDIDATES", "calibrate_by_bic"]

#: kernel families tried by ``kernel="auto"`` (one and two OU terms, chosen by BIC)
AUTO_KERNELS = ("ou", "ou2")
#: ``kernel="auto"`` fits its candidate families at the same time (each on its own
#: threads), so that one's serial steps (the screening's stragglers, the diagnostics)
#: overlap the other's fits; False: one after the other, as before.  The same fits
#: either way (no fit depends on the threads it runs on)
CONCURRENT_CANDIDATES = True


def calibrate_by_bic(
    frames: ArrayLike, timestamps: ArrayLike, options: dict[str, Any]
) -> Calibration:
    """Fit every family of ``AUTO_KERNELS``; keep the lowest BIC (-2 REML + P log n).

    The window scores (:mod:`.dependence`) are measured for the chosen kernel only
    (the candidates' are never used).  The candidates are fitted at the same time, each
    on its own threads (:data:`CONCURRENT_CANDIDATES`; one after the other with
    ``n_jobs=1``).
    """
    candidate_options = {**options, "measure_dependence": False}

    def fit_candidate(name: str) -> Calibrator:
        return Calibrator(kernel=name, **candidate_options).fit(frames, timestamps)

    # BLAS held to one thread around all candidates: threadpoolctl's limit is process-wide,
    # and each fit's own limit, left while another still runs, restores what it found
    with threadpool_limits(limits=1, user_api="blas"):
        # n_jobs=1: one thread in all, the candidates one after the other
        alongside = CONCURRENT_CANDIDATES and n_threads(options["n_jobs"]) > 1
        concurrent = len(AUTO_KERNELS) if alongside else 1
        ests = dict(
            zip(AUTO_KERNELS, map_threads(fit_candidate, AUTO_KERNELS, concurrent), strict=True)
        )
        bics, n_common = _bics(ests)
        fits = {name: (bics[name], est.calibration_) for name, est in ests.items()}
        best = min(fits, key=lambda name: fits[name][0])
        chosen = fits[best][1]
        if options["measure_dependence"]:
            y = as_frames(frames, min_frames=MIN_OBSERVED)
            t = validate_timestamps(timestamps, y.shape[0])
            chosen.score_windows = measure_score_windows(
                y, t, chosen.kernel, chosen.mean, chosen.included, n_jobs=options["n_jobs"]
            )
    chosen.selection = {
        "criterion": "BIC",
        "sensors_compared": n_common,
        "candidates": {
            name: {
                "bic": bic,
                "n_included": int(cal.included.size),
                "acf_max_abs_diff": cal.acf_check.get("max_abs_diff"),
            }
            for name, (bic, cal) in fits.items()
        },
        "chosen": chosen.kernel_family,
    }
    warn_if_uneven(chosen.frame_spacing, "the calibration log's frames")
    return chosen


def _bics(ests: dict[str, Calibrator]) -> tuple[dict[str, float], int]:
    """BIC = -2 REML + P log n of every candidate, on the same sensors, and how many.

    Each candidate excludes the sensors its own kernel flags, and a fit on fewer sensors
    has a smaller REML magnitude: compared as fitted, the candidate that excluded most
    would win for it.  So where the candidates kept different sensors, each is scored
    on the sensors all of them kept (its REML there at its fitted parameters, P and n
    of those sensors); where they kept the same, on all of them, as fitted.
    """
    kept = [frozenset(est.calibration_.included.tolist()) for est in ests.values()]
    shared_sensors = frozenset.intersection(*kept)
    if len(set(kept)) == 1:
        return {
            name: -2.0 * est.calibration_.log_likelihood
            + est.n_parameters_ * math.log(est.n_observations_)
            for name, est in ests.items()
        }, len(shared_sensors)
    if not shared_sensors:
        raise ValueError(
            "the kernel candidates kept no sensor in common (each excluded the others' "
            "sensors), so their BICs cannot be compared; choose the kernel (kernel='ou')"
        )
    common = np.array(sorted(shared_sensors), dtype=np.intp)
    out: dict[str, float] = {}
    for name, est in ests.items():
        npar = est.family().template().n_parameters
        ll = float(np.sum(est.sensor_log_likelihood_used_[common]))
        p = npar if est.shared else npar * common.size
        n = int(np.sum(est.sensor_observations_[common]))
        out[name] = -2.0 * ll + p * math.log(n)
    return out, common.size

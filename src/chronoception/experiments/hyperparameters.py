"""Result 1 -- hyperparameter recovery (paper appendix, table tab:hypEst).

Synthetic OU recordings with known (lambda, sigma), 10 s and 20 s long, M sensors with
unknown means; one shared kernel fitted by REML (paper eq. (3); the restricted
likelihood integrates the unknown means out). The paper's table is "simulated", so this
result always uses the OU model, whatever ``--world``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..perception import OUKernel, calibrate
from ..worlds import sample_ou_frames
from .config import ReproduceConfig

__all__ = ["PAPER_TABLE", "run_hyperparameter_recovery"]

#: The paper's table: (true lambda, true sigma, duration s) -> (est lambda, est sigma).
PAPER_TABLE: dict[tuple[float, float, float], tuple[float, float]] = {
    (0.65, 0.45, 20.0): (0.66, 0.41),
    (0.65, 0.2, 20.0): (0.61, 0.26),
    (0.3, 0.45, 20.0): (0.41, 0.41),
    (0.65, 0.45, 10.0): (0.56, 0.46),
    (0.65, 0.2, 10.0): (0.71, 0.21),
    (0.3, 0.45, 10.0): (0.26, 0.46),
}


def run_hyperparameter_recovery(cfg: ReproduceConfig, rng: np.random.Generator) -> dict[str, Any]:
    """Fit (lambda, sigma) for each setting and duration of the paper's table.

    Returns
    -------
    dict
        ``rows``: one per (setting, duration) with ``true_lambda``, ``true_sigma``,
        ``duration_s``, ``est_lambda``, ``est_sigma``, ``est_scale``, ``se_lambda``,
        ``se_sigma``, ``rel_error_lambda``, ``rel_error_sigma``, ``paper_lambda``,
        ``paper_sigma``; plus ``n_sensors``, ``rate_hz`` and ``method``.
    """
    rows: list[dict[str, Any]] = []
    for lam, sig in cfg.hyper_settings:
        for dur in cfg.hyper_durations_s:
            t = np.arange(round(dur * cfg.hyper_rate_hz)) / cfg.hyper_rate_hz
            means = rng.normal(0.0, 5.0, cfg.hyper_sensors)
            y = sample_ou_frames(OUKernel(rate=lam, noise=sig), t, cfg.hyper_sensors, means, rng)
            cal = calibrate(y, t, shared=True, n_terms=1, measure_dependence=False)
            k = cal.kernel
            if not isinstance(k, OUKernel):  # pragma: no cover - calibrate(n_terms=1) is OU
                raise TypeError("expected an OU kernel")
            paper = PAPER_TABLE.get((lam, sig, dur), (float("nan"), float("nan")))
            rows.append(
                {
                    "true_lambda": lam,
                    "true_sigma": sig,
                    "duration_s": dur,
                    "est_lambda": float(k.rate),
                    "est_sigma": float(k.noise),
                    "est_scale": float(k.scale),
                    "se_lambda": float(np.nanmean(cal.stderr["rate"])),
                    "se_sigma": float(np.nanmean(cal.stderr["noise"])),
                    "rel_error_lambda": float(k.rate) / lam - 1.0,
                    "rel_error_sigma": float(k.noise) / sig - 1.0,
                    "paper_lambda": paper[0],
                    "paper_sigma": paper[1],
                }
            )
    return {
        "rows": rows,
        "n_sensors": cfg.hyper_sensors,
        "rate_hz": cfg.hyper_rate_hz,
        "method": "REML, one shared OU kernel, unknown per-sensor means",
    }

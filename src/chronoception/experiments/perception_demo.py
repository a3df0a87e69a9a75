"""The perception demo: the paper's "From Sensing to Time" results on synthetic OU worlds.

1. Hyperparameter recovery (the appendix's table of simulated hyperparameter
   estimates): the three (lambda, sigma) settings, 10 s and 20 s of data.
2. Elapsed-time estimation (the figure of estimated vs simulated interval):
   calibrate on one recording, estimate intervals of 2-30 s from N real frames
   of other recordings; mean +- 1 sd, the coefficient of variation (scalar
   property) and the Cramer-Rao bound.
"""

from __future__ import annotations

import io as _io
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..io import atomic_write_bytes, atomic_write_text
from ..perception import (
    Calibration,
    CountingClock,
    OUKernel,
    calibrate,
    estimate_elapsed_time,
    nearest_frames,
)
from ..worlds import SyntheticOUWorld, sample_ou_frames

__all__ = ["DemoConfig", "run_demo", "run_hyperparameter_recovery", "run_time_estimation"]


@dataclass
class DemoConfig:
    """Parameters of the demo (defaults: the paper's setting)."""

    seed: int = 0
    #: intervals to estimate (s) and trials per interval
    intervals_s: tuple[float, ...] = (2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
    trials: int = 100
    #: frames per estimate (the paper's code used N = 60) and sensors used
    n_frames: int = 60
    n_sensors: int = 15
    rate_hz: float = 20.0
    #: true world kernel and the length of the calibration recording
    rate: float = 0.65
    noise: float = 0.2
    calibration_s: float = 300.0
    #: hyperparameter recovery: (lambda, sigma) settings, record lengths, sensors, scan rate
    hyper_settings: tuple[tuple[float, float], ...] = ((0.65, 0.45), (0.65, 0.2), (0.3, 0.45))
    hyper_durations_s: tuple[float, ...] = (20.0, 10.0)
    hyper_sensors: int = 365
    hyper_rate_hz: float = 10.0
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def quick(cls, seed: int = 0) -> DemoConfig:
        return cls(
            seed=seed,
            intervals_s=(2.0, 10.0, 30.0),
            trials=20,
            hyper_sensors=60,
            calibration_s=120.0,
        )


def run_hyperparameter_recovery(
    cfg: DemoConfig, rng: np.random.Generator
) -> list[dict[str, float]]:
    """Fit (lambda, sigma) by REML (shared kernel, unknown per-sensor means) for each setting."""
    rows = []
    for lam, sig in cfg.hyper_settings:
        for dur in cfg.hyper_durations_s:
            t = np.arange(round(dur * cfg.hyper_rate_hz)) / cfg.hyper_rate_hz
            means = rng.normal(0.0, 5.0, cfg.hyper_sensors)
            y = sample_ou_frames(OUKernel(rate=lam, noise=sig), t, cfg.hyper_sensors, means, rng)
            cal = calibrate(y, t, shared=True)
            k = cal.kernel
            assert isinstance(k, OUKernel)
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
                    "n_sensors": cfg.hyper_sensors,
                }
            )
    return rows


def run_time_estimation(
    cfg: DemoConfig, rng: np.random.Generator
) -> tuple[list[dict[str, float]], Calibration]:
    """Calibrate on one recording, then estimate intervals from the frames of new recordings."""
    world = SyntheticOUWorld(OUKernel(rate=cfg.rate, noise=cfg.noise), cfg.n_sensors, cfg.rate_hz)
    world.reset(rng)
    t_cal, y_cal = world.advance(cfg.calibration_s)
    cal = calibrate(y_cal, t_cal)
    clock = CountingClock(cfg.rate_hz)
    rows = []
    for tau in cfg.intervals_s:
        maps, sds, crbs, covered, counted = [], [], [], 0, []
        for _ in range(cfg.trials):
            world.reset(rng)
            _, frames = world.advance(tau)
            idx = nearest_frames(frames.shape[0], cfg.n_frames)
            est = estimate_elapsed_time(frames[idx], cal)
            maps.append(est.map)
            sds.append(est.sd)
            crbs.append(est.crb_sd)
            covered += est.interval95[0] <= tau <= est.interval95[1]
            counted.append(clock.count(frames.shape[0]))
        m = np.array(maps)
        rows.append(
            {
                "true_s": tau,
                "mean_s": float(m.mean()),
                "sd_s": float(m.std(ddof=1)),
                "n_trials": cfg.trials,
                "cv": float(m.std(ddof=1) / m.mean()),
                "rel_bias": float(m.mean() / tau - 1.0),
                "mean_posterior_sd_s": float(np.mean(sds)),
                "crb_sd_s": float(np.mean(crbs)),
                "coverage95": covered / cfg.trials,
                "counting_clock_mean_s": float(np.mean(counted)),
            }
        )
    return rows, cal


def _figure(rows: list[dict[str, float]]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    true = np.array([r["true_s"] for r in rows])
    mean = np.array([r["mean_s"] for r in rows])
    sd = np.array([r["sd_s"] for r in rows])
    crb = np.array([r["crb_sd_s"] for r in rows])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.8))
    ax1.plot(true, true, color="0.6", ls="--", lw=1, label="identity")
    ax1.plot(true, mean, "o-", color="tab:blue", label="mean estimate")
    ax1.fill_between(true, mean - sd, mean + sd, color="tab:blue", alpha=0.2, label="+-1 sd")
    ax1.set_xlabel("simulated interval [s]")
    ax1.set_ylabel("estimated interval [s]")
    ax1.set_title("Elapsed-time estimation (paper fig. time_estimate)")
    ax1.legend(loc="upper left", fontsize=8)
    ax2.plot(true, sd / mean, "o-", color="tab:blue", label="empirical CV")
    ax2.plot(true, crb / true, "s--", color="tab:orange", label="Cramer-Rao sd / tau")
    ax2.set_ylim(0, max(0.3, float(np.max(sd / mean)) * 1.2))
    ax2.set_xlabel("simulated interval [s]")
    ax2.set_ylabel("coefficient of variation")
    ax2.set_title("Scalar property")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def run_demo(cfg: DemoConfig, out_dir: Path) -> str:
    """Run both parts, write ``results.json`` and ``time_estimation.png``; return a summary."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    seq = np.random.SeedSequence(cfg.seed)
    hyper_seed, time_seed = seq.spawn(2)
    hyper = run_hyperparameter_recovery(cfg, np.random.default_rng(hyper_seed))
    rows, cal = run_time_estimation(cfg, np.random.default_rng(time_seed))
    results = {
        "config": asdict(cfg),
        "hyperparameters": hyper,
        "time_estimation": rows,
        "calibration": cal.to_dict(),
        "run_time_s": time.perf_counter() - start,
    }
    atomic_write_bytes(out_dir / "time_estimation.png", _figure(rows))
    atomic_write_text(out_dir / "results.json", json.dumps(results, indent=2))
    lines = ["hyperparameter recovery (shared kernel, REML):"]
    for h in hyper:
        lines.append(
            f"  lambda {h['true_lambda']:.2f} sigma {h['true_sigma']:.2f} {h['duration_s']:.0f} s -> "
            f"lambda {h['est_lambda']:.3f} +- {h['se_lambda']:.3f}, sigma {h['est_sigma']:.3f} +- {h['se_sigma']:.3f}"
        )
    lines.append(f"elapsed-time estimation ({cfg.n_sensors} sensors, N = {cfg.n_frames} frames):")
    for r in rows:
        lines.append(
            f"  {r['true_s']:5.1f} s -> {r['mean_s']:6.2f} +- {r['sd_s']:.2f} s "
            f"(CV {r['cv']:.3f}, Cramer-Rao {r['crb_sd_s']:.2f} s, 95% coverage {r['coverage95']:.2f})"
        )
    lines.append(f"wrote {out_dir / 'results.json'} and {out_dir / 'time_estimation.png'}")
    return "\n".join(lines)

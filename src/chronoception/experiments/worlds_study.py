"""Perception on the simulated robot: accuracy, the environment's effect, and beam selection.

Three studies of the issue "Worlds" (and of the paper's first conclusion, that the
environment shapes perceived time), each calibrating on one recording of the robot
world and estimating on other recordings (N real frames nearest an even grid):

* :func:`robot_time_estimation` - mean and sd of the estimate for intervals of 2-30 s,
  the relative error and the coverage of the reported 95 % intervals;
* :func:`environment_speed_effect` - calibrate in one world, then judge a fixed interval
  in worlds whose robot and obstacles move faster or slower;
* :func:`beam_selection_curve` - the error as a function of the number of beams used,
  chosen with redundancy in mind (the sandwich-greedy choice), by the independent-sensor
  Fisher ranking, or at random.

``chronoception robot-study --out DIR`` runs all three and writes ``robot_study.json``
and a figure.  Test intervals are windows of new recordings (other seeds than the
calibration's), taken after a warm-up: a world that was just reset changes faster than
one that has been running.
"""

from __future__ import annotations

import io as _io
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io import atomic_write_bytes, atomic_write_text
from ..perception import (
    Calibration,
    calibrate,
    concatenate_recordings,
    estimate_elapsed_time,
    nearest_frames,
)
from ..worlds import RobotWorld, RobotWorldConfig, record_runs

FloatArray = NDArray[np.float64]

__all__ = [
    "RobotStudyConfig",
    "beam_selection_curve",
    "environment_speed_effect",
    "robot_time_estimation",
    "run_robot_study",
]


@dataclass(frozen=True)
class RobotStudyConfig:
    """Parameters of the robot studies (defaults: the full run)."""

    seed: int = 0
    #: calibration: this many recordings of ``calibration_s`` each (after the warm-up),
    #: joined with ``concatenate_recordings`` (runs differ in how busy they are), and the
    #: kernel family ("auto", 1 or 2 OU terms)
    calibration_runs: int = 4
    calibration_s: float = 300.0
    n_terms: int | str = 2
    #: every ``beam_step``-th of the 365 beams is used (calibration cost grows with beams)
    beam_step: int = 8
    #: frames per estimate and trials (windows) per interval
    n_frames: int = 60
    trials: int = 60
    #: test recordings: their number and length (s), after a warm-up (s) that is dropped:
    #: a world just reset (robot and obstacles placed at random) changes faster than one
    #: that has been running, and the calibration log is mostly the latter
    test_runs: int = 20
    test_run_s: float = 100.0
    warmup_s: float = 60.0
    intervals_s: tuple[float, ...] = (2.0, 5.0, 10.0, 20.0, 30.0)
    #: the environment study: speed factors of robot and obstacles, and the interval judged
    speed_factors: tuple[float, ...] = (0.5, 0.75, 1.0, 1.5, 2.0)
    speed_interval_s: float = 10.0
    #: the beam-selection study: numbers of beams and the interval
    beam_counts: tuple[int, ...] = (1, 2, 4, 8, 15, 23, 46)
    selection_interval_s: float = 10.0
    world: RobotWorldConfig = field(default_factory=RobotWorldConfig)

    @classmethod
    def quick(cls, seed: int = 0) -> RobotStudyConfig:
        return cls(
            seed=seed,
            calibration_runs=1,
            calibration_s=120.0,
            n_terms=1,
            beam_step=24,
            trials=6,
            test_runs=1,
            test_run_s=100.0,
            warmup_s=10.0,
            intervals_s=(5.0, 15.0),
            speed_factors=(0.5, 1.0, 2.0),
            beam_counts=(1, 4, 16),
        )


def _beams(cfg: RobotStudyConfig) -> NDArray[np.intp]:
    return np.arange(0, cfg.world.n_beams, cfg.beam_step)


def calibrate_robot(cfg: RobotStudyConfig, world: RobotWorldConfig | None = None) -> Calibration:
    """Calibrate on ``cfg.calibration_runs`` recordings of the (base) robot world."""
    seeds = [cfg.seed * 1009 + r for r in range(cfg.calibration_runs)]
    runs = record_runs(RobotWorld(world or cfg.world), seeds, cfg.calibration_s, cfg.warmup_s)
    y, t = concatenate_recordings([(frames[:, _beams(cfg)], t) for t, frames in runs])
    return calibrate(y, t, n_terms=cfg.n_terms)


def _recordings(
    cfg: RobotStudyConfig, world: RobotWorldConfig, salt: int
) -> list[tuple[FloatArray, FloatArray]]:
    """``cfg.test_runs`` new recordings (seeds unlike the calibration's), warm-up dropped."""
    seeds = [1_000_003 * (cfg.seed + 1) + 1000 * salt + r for r in range(cfg.test_runs)]
    return record_runs(RobotWorld(world), seeds, cfg.test_run_s, cfg.warmup_s)


def _windows(
    runs: list[tuple[FloatArray, FloatArray]], tau: float, count: int, cfg: RobotStudyConfig
) -> list[FloatArray]:
    """``count`` windows of length tau spread evenly over the recordings (as few overlaps as
    the recordings allow), each reduced to the N real frames nearest an even grid."""
    beams = _beams(cfg)
    per_run = [max(1, count // len(runs) + (i < count % len(runs))) for i in range(len(runs))]
    out = []
    for (t, frames), k in zip(runs, per_run, strict=True):
        latest = t[-1] - tau
        if latest < t[0]:
            raise ValueError(
                f"test recordings of {cfg.test_run_s:g} s are too short for {tau:g} s intervals"
            )
        for start in np.linspace(t[0], latest, k):
            lo = int(np.searchsorted(t, start - 1e-9))
            hi = int(np.searchsorted(t, start + tau + 1e-9))
            win = frames[lo:hi]
            out.append(win[nearest_frames(len(win), cfg.n_frames)][:, beams])
    return out[:count]


def robot_time_estimation(cfg: RobotStudyConfig, cal: Calibration) -> list[dict[str, float]]:
    """Mean, sd, relative error and 95 % coverage of the estimate per interval."""
    runs = _recordings(cfg, cfg.world, salt=1)
    rows = []
    for tau in cfg.intervals_s:
        maps, sds, cover, kappas = [], [], 0, []
        windows = _windows(runs, tau, cfg.trials, cfg)
        for frames in windows:
            est = estimate_elapsed_time(frames, cal)
            maps.append(est.map)
            sds.append(est.sd)
            kappas.append(est.inflation)
            cover += est.interval95[0] <= tau <= est.interval95[1]
        m = np.array(maps)
        rows.append(
            {
                "true_s": tau,
                "mean_s": float(m.mean()),
                "median_s": float(np.median(m)),
                "sd_s": float(m.std(ddof=1)),
                "n_trials": len(windows),
                "rel_error": float(m.mean() / tau - 1.0),
                "rel_error_se": float(m.std(ddof=1) / np.sqrt(len(windows)) / tau),
                "median_rel_error": float(np.median(m) / tau - 1.0),
                "coverage95": cover / len(windows),
                "mean_posterior_sd_s": float(np.mean(sds)),
                "mean_inflation": float(np.mean(kappas)),
            }
        )
    return rows


def environment_speed_effect(cfg: RobotStudyConfig, cal: Calibration) -> list[dict[str, float]]:
    """Judge the same interval in worlds that move faster or slower than the calibration's."""
    rows = []
    for j, factor in enumerate(cfg.speed_factors):
        wcfg = replace(
            cfg.world,
            robot_speed_m_s=cfg.world.robot_speed_m_s * factor,
            obstacle_speed_m_s=cfg.world.obstacle_speed_m_s * factor,
        )
        runs = _recordings(cfg, wcfg, salt=10 + j)
        windows = _windows(runs, cfg.speed_interval_s, cfg.trials, cfg)
        m = np.array([estimate_elapsed_time(f, cal).map for f in windows])
        rows.append(
            {
                "speed_factor": factor,
                "true_s": cfg.speed_interval_s,
                "mean_s": float(m.mean()),
                "median_s": float(np.median(m)),
                "sd_s": float(m.std(ddof=1)),
                "n_trials": len(windows),
            }
        )
    return rows


def beam_selection_curve(cfg: RobotStudyConfig, cal: Calibration) -> list[dict[str, Any]]:
    """Relative RMSE of the estimate against the number of beams, by selection rule."""
    tau = cfg.selection_interval_s
    trials = _windows(_recordings(cfg, cfg.world, salt=2), tau, cfg.trials, cfg)
    beams = _beams(cfg)
    rng = np.random.default_rng(cfg.seed)
    rows = []
    for count in cfg.beam_counts:
        k = min(count, beams.size)
        errs: dict[str, list[float]] = {"redundancy_aware": [], "fisher": [], "random": []}
        for frames in trials:
            errs["redundancy_aware"].append(estimate_elapsed_time(frames, cal, sensors=k).map)
            errs["fisher"].append(
                estimate_elapsed_time(frames, cal, sensors=k, dependence="independent").map
            )
            pick = np.sort(rng.choice(cal.included, size=min(k, cal.included.size), replace=False))
            errs["random"].append(estimate_elapsed_time(frames, cal, sensors=pick).map)
        row: dict[str, Any] = {"n_beams": k, "true_s": tau, "n_trials": len(trials)}
        for rule, maps in errs.items():
            m = np.array(maps)
            row[f"{rule}_rel_rmse"] = float(np.sqrt(np.mean((m - tau) ** 2)) / tau)
            row[f"{rule}_rel_error"] = float(m.mean() / tau - 1.0)
        rows.append(row)
    return rows


def _figure(results: dict[str, Any]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    te = results["time_estimation"]
    x = np.array([r["true_s"] for r in te])
    mean = np.array([r["mean_s"] for r in te])
    sd = np.array([r["sd_s"] for r in te])
    ax = axes[0]
    ax.plot(x, x, ls="--", color="0.6", lw=1, label="identity")
    ax.plot(x, mean, "o-", label="mean estimate")
    ax.fill_between(x, mean - sd, mean + sd, alpha=0.2, label="+-1 sd")
    ax.set_xlabel("real interval [s]")
    ax.set_ylabel("estimated interval [s]")
    ax.set_title("Robot LIDAR: elapsed-time estimation")
    ax.legend(fontsize=8)
    sp = results["speed_effect"]
    ax = axes[1]
    f = [r["speed_factor"] for r in sp]
    ax.errorbar(
        f,
        [r["mean_s"] for r in sp],
        yerr=[r["sd_s"] / np.sqrt(r["n_trials"]) for r in sp],
        fmt="o-",
    )
    ax.axhline(sp[0]["true_s"], ls="--", color="0.6", lw=1)
    ax.set_xscale("log")
    ax.set_xticks(f, [f"{v:g}" for v in f])
    ax.minorticks_off()
    ax.set_xlabel("speed of robot and obstacles (x calibration world)")
    ax.set_ylabel(f"perceived duration of {sp[0]['true_s']:g} s [s]")
    ax.set_title("A busier world is judged longer")
    bs = results["beam_selection"]
    ax = axes[2]
    n = [r["n_beams"] for r in bs]
    for rule, label in (
        ("redundancy_aware", "redundancy-aware"),
        ("fisher", "Fisher ranking"),
        ("random", "random"),
    ):
        ax.plot(n, [r[f"{rule}_rel_rmse"] for r in bs], "o-", label=label)
    ax.set_xscale("log")
    ax.set_xticks(n, [str(v) for v in n])
    ax.minorticks_off()
    ax.set_xlabel("beams used")
    ax.set_ylabel("relative RMSE")
    ax.set_title(f"Beam selection ({bs[0]['true_s']:g} s intervals)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def run_robot_study(cfg: RobotStudyConfig, out_dir: Path) -> dict[str, Any]:
    """Run the three studies; write ``robot_study.json`` and ``robot_study.png``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    cal = calibrate_robot(cfg)
    results: dict[str, Any] = {
        "config": asdict(cfg),
        "calibration": {
            "kernel_family": cal.kernel_family,
            "n_beams": int(cal.included.size),
            "acf_check": cal.acf_check,
            "duration_s": cal.duration_s,
        },
        "time_estimation": robot_time_estimation(cfg, cal),
        "speed_effect": environment_speed_effect(cfg, cal),
        "beam_selection": beam_selection_curve(cfg, cal),
    }
    results["run_time_s"] = time.perf_counter() - start
    atomic_write_bytes(out_dir / "robot_study.png", _figure(results))
    atomic_write_text(out_dir / "robot_study.json", json.dumps(results, indent=2, default=str))
    return results

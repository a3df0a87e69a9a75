"""Benchmark section ``perception``: likelihood, estimate, long series and calibration
(a synthetic case beside scikit-learn, and a robot log at the scale of issue 11).

Peers: celerite2 (the fastest 1-D GP library; matrix right-hand side and looped
over sensors), dense scipy Cholesky and scikit-learn's GaussianProcessRegressor.
They are test dependencies; a missing peer is reported, not faked.  Every
comparison also checks that the peer computes the same numbers.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..perception import OUKernel, calibrate, estimate_elapsed_time, log_likelihood
from ..perception import kalman as _kalman
from ..perception import kalman_reml_fast as _reml_fast
from ..perception.calibration import Calibration
from ..worlds import sample_ou_frames
from .timing import best_time as _best_time

__all__ = ["KEYS", "format_lines", "run"]

#: the section's keys in ``bench.json``
KEYS: tuple[str, ...] = (
    "likelihood_paper_case",
    "estimate",
    "long_series",
    "calibration",
    "robot_calibration",
)
#: issue 11 item 5: ``calibrate`` on 300 s of 365 beams at 30 Hz, kernel chosen by BIC
ROBOT_CALIBRATION_TARGETS = {"wall_s": 30.0, "peak_rss_mb": 1024.0, "file_mb": 1.0}


def _celerite2_matrix(y: np.ndarray, k: OUKernel, spacings: np.ndarray) -> np.ndarray:
    """Total log-likelihood per candidate with celerite2, all sensors as one matrix right-hand side."""
    import celerite2
    from celerite2 import driver

    n, m = y.shape
    out = np.empty(spacings.size)
    term = celerite2.terms.RealTerm(a=float(k.scale) ** 2, c=float(k.rate))
    gp = celerite2.GaussianProcess(term)
    for j, d in enumerate(spacings):
        gp.compute(np.arange(n) * d, diag=np.full(n, float(k.noise) ** 2), quiet=True)
        z = driver.solve_lower(gp._t, gp._c, gp._U, gp._W, y.copy(), y.copy())
        out[j] = m * gp._norm - 0.5 * float(np.sum(z * z / gp._d[:, None]))
    return out


def _dense_loglik(kmat: np.ndarray, y: np.ndarray) -> float:
    """Gaussian log-likelihood of ``y`` [n] or [n, m] (independent columns) under the dense
    covariance ``kmat`` [n, n], by Cholesky."""
    from scipy.linalg import cho_factor, cho_solve

    n = y.shape[0]
    m = 1 if y.ndim == 1 else y.shape[1]
    c, low = cho_factor(kmat, lower=True)
    alpha = cho_solve((c, low), y)
    logdet = 2.0 * float(np.sum(np.log(np.diag(c))))
    loglik: float = -0.5 * (float(np.sum(y * alpha)) + m * (logdet + n * math.log(2 * math.pi)))
    return loglik


def _dense_matrix(y: np.ndarray, k: OUKernel, spacings: np.ndarray) -> np.ndarray:
    """Total log-likelihood per candidate, dense Cholesky, all sensors as one right-hand side."""
    n = y.shape[0]
    return np.array([_dense_loglik(k.to_dense(np.arange(n) * d), y) for d in spacings])


def _celerite2_one(y: np.ndarray, rate: float, noise: float, spacings: np.ndarray) -> np.ndarray:
    """One sensor's log-likelihood per candidate with celerite2 (one GP, recomputed)."""
    import celerite2

    n = y.size
    gp = celerite2.GaussianProcess(celerite2.terms.RealTerm(a=1.0, c=rate))
    out = np.empty(spacings.size)
    for j, d in enumerate(spacings):
        gp.compute(np.arange(n) * d, diag=np.full(n, noise**2), quiet=True)
        out[j] = gp.log_likelihood(y)
    return out


def _dense_one(y: np.ndarray, rate: float, noise: float, spacings: np.ndarray) -> np.ndarray:
    """One sensor's log-likelihood per candidate, dense Cholesky."""
    kernel = OUKernel(rate=rate, noise=noise)
    return np.array([_dense_loglik(kernel.to_dense(np.arange(y.size) * d), y) for d in spacings])


def _looped(
    peer: Callable[[np.ndarray, float, float, np.ndarray], np.ndarray],
    y: np.ndarray,
    rates: np.ndarray,
    noise: np.ndarray,
    spacings: np.ndarray,
) -> np.ndarray:
    """Total log-likelihood per candidate, a one-sensor ``peer`` called sensor by sensor."""
    out = np.zeros(spacings.size)
    for i in range(y.shape[1]):
        out += peer(np.ascontiguousarray(y[:, i]), float(rates[i]), float(noise[i]), spacings)
    return out


def _max_rel_diff(values: np.ndarray, reference: np.ndarray | float) -> float:
    """The largest relative difference of ``values`` from ``reference``,
    max |values / reference - 1| (a peer's log-likelihoods against ours)."""
    return float(np.max(np.abs(values / reference - 1)))


def bench_paper_case(quick: bool) -> dict[str, Any]:
    """M = 365 sensors, N = 60 frames, 200 candidate spacings (the paper's case)."""
    rng = np.random.default_rng(0)
    n, m, t = 60, 365, 200
    k = OUKernel(rate=0.65, noise=0.45)
    y = sample_ou_frames(k, np.arange(n) * 0.1, m, seed=rng)
    spacings = np.geomspace(0.01, 1.0, t)
    reps = 3 if quick else 7
    ours_shared = _best_time(lambda: log_likelihood(y, k, spacings), reps)
    rates = np.full(m, 0.65) * rng.uniform(0.9, 1.1, m)
    noise = np.full(m, 0.45)
    kp = OUKernel(rate=rates, noise=noise)
    ours_per = _best_time(lambda: log_likelihood(y, kp, spacings), reps)
    res: dict[str, Any] = {
        "case": "paper: M=365, N=60, T=200 candidates, total log-likelihood per candidate",
        "ours_shared_s": ours_shared,
        "ours_per_sensor_s": ours_per,
    }
    ref_shared = log_likelihood(y, k, spacings)
    ref_per = log_likelihood(y, kp, spacings)
    try:
        c2 = _celerite2_matrix(y, k, spacings)
        res["celerite2_matrix_max_rel_diff"] = _max_rel_diff(c2, ref_shared)
        res["celerite2_matrix_s"] = _best_time(lambda: _celerite2_matrix(y, k, spacings), reps)
        res["speedup_vs_celerite2_matrix"] = res["celerite2_matrix_s"] / ours_shared
        sub = 12 if quick else 40  # looped peers are slow: time a subset, report per sensor
        c2l = _looped(_celerite2_one, y[:, :sub], rates[:sub], noise[:sub], spacings)
        res["celerite2_looped_max_rel_diff"] = _max_rel_diff(
            c2l, log_likelihood(y[:, :sub], kp.select(np.arange(sub)), spacings)
        )
        per = (
            _best_time(
                lambda: _looped(_celerite2_one, y[:, :sub], rates[:sub], noise[:sub], spacings), 1
            )
            / sub
        )
        res["celerite2_looped_s"] = per * m
        res["speedup_vs_celerite2_looped"] = per * m / ours_per
    except ImportError as exc:
        res["celerite2"] = f"unavailable: {exc}"
    dense = _dense_matrix(y, k, spacings)
    res["dense_matrix_max_rel_diff"] = _max_rel_diff(dense, ref_shared)
    res["dense_matrix_s"] = _best_time(lambda: _dense_matrix(y, k, spacings), reps)
    res["speedup_vs_dense_matrix"] = res["dense_matrix_s"] / ours_shared
    sub = 8 if quick else 24
    dl = _looped(_dense_one, y[:, :sub], rates[:sub], noise[:sub], spacings)
    res["dense_looped_max_rel_diff"] = _max_rel_diff(
        dl, log_likelihood(y[:, :sub], kp.select(np.arange(sub)), spacings)
    )
    per = (
        _best_time(lambda: _looped(_dense_one, y[:, :sub], rates[:sub], noise[:sub], spacings), 1)
        / sub
    )
    res["dense_per_sensor_s"] = per
    res["speedup_vs_dense_per_sensor"] = per / (ours_per / m)
    res["ours_numpy_reference_s"] = _best_time(
        lambda: _kalman.kalman_loglik_numpy(y, rates, np.ones(m), noise**2, spacings), 1
    )
    res["ours_per_sensor_max_rel_diff_vs_numpy"] = _max_rel_diff(
        _kalman.kalman_loglik_numpy(y, rates, np.ones(m), noise**2, spacings).sum(1), ref_per
    )
    return res


def bench_estimate(quick: bool) -> dict[str, Any]:
    """The whole estimate_elapsed_time (grid + refinement + Cramer-Rao) for the paper case."""
    rng = np.random.default_rng(1)
    n, m = 60, 365
    k = OUKernel(rate=0.65, noise=0.45)
    y = sample_ou_frames(k, np.linspace(0, 10, n), m, seed=rng)
    cal_shared = Calibration.from_kernel(k, 0.0, m)
    kp = OUKernel(rate=np.full(m, 0.65), noise=np.full(m, 0.45))
    cal_per = Calibration.from_kernel(kp, 0.0, m)
    reps = 3 if quick else 7
    return {
        "case": "estimate_elapsed_time, M=365, N=60, tau=10 s",
        "shared_kernel_s": _best_time(lambda: estimate_elapsed_time(y, cal_shared), reps),
        "per_sensor_kernel_s": _best_time(lambda: estimate_elapsed_time(y, cal_per), reps),
        "per_sensor_15_beams_s": _best_time(
            lambda: estimate_elapsed_time(
                y[:, :15],
                Calibration.from_kernel(
                    OUKernel(rate=np.full(15, 0.65), noise=np.full(15, 0.45)), 0.0, 15
                ),
            ),
            reps,
        ),
        "target_s": 0.005,
    }


def bench_long_series(quick: bool) -> dict[str, Any]:
    """One series of N = 1e5 and 1e6 frames: time, linearity, peak memory; and the sigma = 0 path."""
    out: dict[str, Any] = {"case": "one series, one candidate"}
    k = OUKernel(rate=0.65, noise=0.45)
    sizes = (10**5, 10**6)
    times = {}
    for n in sizes:
        y = sample_ou_frames(k, np.arange(n) * 0.05, 1, seed=n)
        ours = _best_time(lambda y=y: log_likelihood(y, k, 0.05), 2 if quick else 3)  # type: ignore[misc]
        tracemalloc.start()
        log_likelihood(y, k, 0.05)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        row: dict[str, Any] = {
            "ours_s": ours,
            "ours_peak_traced_bytes": peak,
            "data_bytes": y.nbytes,
        }
        times[n] = ours
        try:
            import celerite2

            gp = celerite2.GaussianProcess(celerite2.terms.RealTerm(a=1.0, c=0.65))

            def c2(y: np.ndarray = y, n: int = n, gp: Any = gp) -> float:
                gp.compute(np.arange(n) * 0.05, diag=np.full(n, 0.45**2), quiet=True)
                return float(gp.log_likelihood(y[:, 0]))

            row["celerite2_s"] = _best_time(c2, 2 if quick else 3)
            row["celerite2_rel_diff"] = abs(c2() / float(log_likelihood(y, k, 0.05)) - 1)
            row["speedup_vs_celerite2"] = row["celerite2_s"] / ours
        except ImportError as exc:
            row["celerite2"] = f"unavailable: {exc}"
        out[f"n_{n}"] = row
    out["time_ratio_1e6_over_1e5"] = times[sizes[1]] / times[sizes[0]]
    # sigma = 0: one pass for the statistics, then O(1) per candidate (shared kernel)
    k0 = OUKernel(rate=0.65, noise=0.0)
    y = sample_ou_frames(k0, np.arange(10**5) * 0.05, 1, seed=3)
    t1 = _best_time(lambda: log_likelihood(y, k0, np.geomspace(0.01, 1, 10)), 3)
    t2 = _best_time(lambda: log_likelihood(y, k0, np.geomspace(0.01, 1, 10_000)), 3)
    out["noise_free"] = {
        "n": 10**5,
        "candidates_10_s": t1,
        "candidates_10000_s": t2,
        "per_extra_candidate_s": (t2 - t1) / 9990,
        "one_pass_s": t1,
    }
    return out


def bench_calibration(quick: bool) -> dict[str, Any]:
    """Calibration of 365 sensors x 600 frames vs scikit-learn's GaussianProcessRegressor."""
    m, n = 365, 600
    t = np.arange(n) * 0.05
    k = OUKernel(rate=0.65, noise=0.45)
    y = sample_ou_frames(k, t, m, mean=0.0, seed=5)
    res: dict[str, Any] = {"case": f"calibration, M={m} sensors x N={n} frames"}
    # one value + gradient of the REML, all sensors
    theta = np.tile(np.log([0.65, 1.0, 0.45]), (m, 1))
    vals, grads, means = np.empty(m), np.empty((m, 3)), np.empty(m)
    yT = np.ascontiguousarray(y.T)
    dts = np.diff(t)
    res["ours_value_grad_s"] = _best_time(
        lambda: _reml_fast.reml_batch(yT, dts, theta, vals, grads, means), 3
    )
    start = time.perf_counter()
    cal = calibrate(y, t, n_terms=1)  # the OU kernel scikit-learn fits too
    res["ours_fit_s"] = time.perf_counter() - start
    res["ours_median_rate"] = float(np.median(np.asarray(cal.kernel.term_rates[0])))
    try:
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        sub = 2 if quick else 6
        kern = ConstantKernel(1.0) * Matern(length_scale=1.5, nu=0.5) + WhiteKernel(0.2)
        gpr = GaussianProcessRegressor(kern, normalize_y=False)
        gpr.fit(t[:, None], y[:, 0])
        th = gpr.kernel_.theta
        start = time.perf_counter()
        for _ in range(sub):
            gpr.log_marginal_likelihood(th, eval_gradient=True)
        res["sklearn_value_grad_s"] = (time.perf_counter() - start) / sub * m
        start = time.perf_counter()
        rates = []
        for i in range(sub):
            g = GaussianProcessRegressor(kern, normalize_y=False).fit(t[:, None], y[:, i])
            rates.append(1.0 / g.kernel_.k1.k2.length_scale)
        res["sklearn_fit_s"] = (time.perf_counter() - start) / sub * m
        res["sklearn_sensors_timed"] = sub
        res["speedup_value_grad"] = res["sklearn_value_grad_s"] / res["ours_value_grad_s"]
        res["speedup_fit"] = res["sklearn_fit_s"] / res["ours_fit_s"]
    except ImportError as exc:
        res["sklearn"] = f"unavailable: {exc}"
    return res


#: the child process of :func:`bench_robot_calibration` for the REML fit as it was before
#: the steady-state shortcut and the abandoning of repeated optimiser starts (same CLI)
_PLAIN_REML_CHILD = (
    "import sys; from chronoception.perception import reml; "
    "reml.STEADY_STATE = False; reml.SAME_OPTIMUM = 0.0; "
    "from chronoception.cli import main; main(sys.argv[1:])"
)
#: the same for the fits as they were before the thinned-log starts
#: (:data:`.calibration.COARSE_FRAMES`), the analytic gradient of the scan-change
#: motion model (:data:`.scan_change.fitting.ANALYTIC_GRADIENT`), the scans prepared
#: once per recording (:data:`.scan_change.fitting.PREPARE_ONCE`), the commanded arcs
#: computed once per estimate (:data:`.scan_change.likelihood.ARCS_ONCE`) and the
#: latent-gap moments from one forward FFT (:data:`.scan_change.likelihood.ONE_FORWARD_FFT`),
#: the candidate kernels fitted at the same time (:data:`.kernel_choice.CONCURRENT_CANDIDATES`)
#: and the REML fits driving L-BFGS-B directly (:data:`.reml.DIRECT_LBFGSB`); the scan
#: matcher's compiled passes, and the window scores measured on threads, are today's in both
_BEFORE_CHILD = (
    "import sys; from chronoception.perception import calibration, kernel_choice, reml; "
    "from chronoception.perception.scan_change import fitting, likelihood; "
    "calibration.COARSE_FRAMES = 0; fitting.ANALYTIC_GRADIENT = False; "
    "fitting.PREPARE_ONCE = False; likelihood.ARCS_ONCE = False; "
    "likelihood.ONE_FORWARD_FFT = False; kernel_choice.CONCURRENT_CANDIDATES = False; "
    "reml.DIRECT_LBFGSB = False; "
    "from chronoception.cli import main; main(sys.argv[1:])"
)


def _timed_calibrate(cmd: list[str], out: Path) -> dict[str, Any]:
    """Run one ``calibrate`` child process: wall, CPU, peak RSS, the file and its kernel."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    stderr = proc.stderr.read().decode() if proc.stderr is not None else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"calibrate failed: {' '.join(stderr.strip().splitlines()[-1:])}")
    cal = json.loads(out.read_text())
    return {
        "wall_s": wall,
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "peak_rss_mb": usage.ru_maxrss / 1024.0,  # Linux: kilobytes
        "file_mb": out.stat().st_size / 1e6,
        "kernel_chosen": cal["kernel"]["family"],
        "log_likelihood": float(cal["log_likelihood"]),
    }


def bench_robot_calibration(quick: bool) -> dict[str, Any]:
    """``chronoception calibrate`` on a robot log, in a fresh process as a user runs it.

    300 s of the default robot's 365 beams at 30 Hz (9001 frames; ``quick``: 60 s of
    every 5th beam), recorded by ``chronoception simulate`` with the robot's velocity
    commands, kernel ``auto`` (one or two OU terms by BIC) on every core: wall and CPU
    time, peak resident memory of the process and the calibration file's size, beside
    the targets of issue 11 (:data:`ROBOT_CALIBRATION_TARGETS`).  The log without its
    commands (the REML fit alone) first, beside the same command with the REML fit as
    it was before its steady-state shortcut (``plain_reml``, whose REML it must match)
    and as it was before the thinned-log starts, the candidates fitted at the same time
    and the direct L-BFGS-B loop (``before``); then the log with its
    commands (``with_commands``: the scan-change model too), beside the fits as they
    were before the thinned-log starts, the motion model's analytic gradient and the
    scan-change shortcuts of :data:`_BEFORE_CHILD` (``with_commands_before``; the scan
    matcher's compiled passes are today's in both).  The log is simulated first (not
    timed).
    """
    from ..io import read_log, write_log

    duration_s, step = (60.0, 5) if quick else (300.0, 1)
    cli = [sys.executable, "-m", "chronoception.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        log, bare, out = Path(tmp) / "robot.npz", Path(tmp) / "bare.npz", Path(tmp) / "cal.json"
        simulate = [
            *cli, "simulate", "--world", "robot", "--duration", f"{duration_s:g}",
            "-w", "rate_hz=30", "-w", f"sensor_step={step}", "--seed", "0", "--out", str(log),
        ]  # fmt: skip
        subprocess.run(simulate, check=True, stdout=subprocess.DEVNULL)
        data = read_log(log)
        write_log(bare, data.frames, data.timestamps)
        frames = data.frames
        args = ["calibrate", str(bare), "--out", str(out)]
        ours = _timed_calibrate([*cli, *args], out)
        plain = _timed_calibrate([sys.executable, "-c", _PLAIN_REML_CHILD, *args], out)
        before = _timed_calibrate([sys.executable, "-c", _BEFORE_CHILD, *args], out)
        args = ["calibrate", str(log), "--out", str(out)]
        with_commands = _timed_calibrate([*cli, *args], out)
        with_commands_before = _timed_calibrate([sys.executable, "-c", _BEFORE_CHILD, *args], out)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "case": f"calibrate --kernel auto, {frames.shape[1]} beams x {frames.shape[0]} frames at 30 Hz",
        "n_beams": int(frames.shape[1]),
        "n_frames": int(frames.shape[0]),
        "duration_s": duration_s,
        "cores": cores,
        **ours,
        "plain_reml": plain,
        "speedup_cpu_vs_plain": plain["cpu_s"] / ours["cpu_s"],
        "log_likelihood_rel_diff_vs_plain": abs(ours["log_likelihood"] - plain["log_likelihood"])
        / abs(plain["log_likelihood"]),
        "before": before,
        "log_likelihood_rel_diff_vs_before": abs(ours["log_likelihood"] - before["log_likelihood"])
        / abs(before["log_likelihood"]),
        "with_commands": with_commands,
        "with_commands_before": with_commands_before,
        "targets": dict(ROBOT_CALIBRATION_TARGETS),
    }


def run(quick: bool) -> dict[str, Any]:
    """The section's results, by their keys in ``bench.json``."""
    return {
        "likelihood_paper_case": bench_paper_case(quick),
        "estimate": bench_estimate(quick),
        "long_series": bench_long_series(quick),
        "calibration": bench_calibration(quick),
        "robot_calibration": bench_robot_calibration(quick),
    }


def format_lines(results: dict[str, Any]) -> list[str]:
    """The section's lines of the bench table."""
    lines = []
    lk = results["likelihood_paper_case"]
    ms = 1e3
    lines.append("likelihood, paper case (M=365, N=60, 200 candidates):")
    lines.append(f"  ours shared kernel      {lk['ours_shared_s'] * ms:8.2f} ms")
    lines.append(f"  ours per-sensor kernels {lk['ours_per_sensor_s'] * ms:8.2f} ms")
    for key, label in (
        ("celerite2_matrix_s", "celerite2 matrix RHS"),
        ("dense_matrix_s", "dense scipy matrix RHS"),
        ("celerite2_looped_s", "celerite2 looped"),
    ):
        if key in lk:
            lines.append(f"  {label:23s} {lk[key] * ms:8.2f} ms")
    for key in (
        "speedup_vs_celerite2_matrix",
        "speedup_vs_dense_matrix",
        "speedup_vs_celerite2_looped",
        "speedup_vs_dense_per_sensor",
    ):
        if key in lk:
            lines.append(f"  {key:32s} {lk[key]:8.1f}x")
    es = results["estimate"]
    lines.append(
        f"estimate_elapsed_time (M=365, N=60): shared {es['shared_kernel_s'] * ms:.2f} ms, "
        f"per-sensor {es['per_sensor_kernel_s'] * ms:.2f} ms, 15 beams {es['per_sensor_15_beams_s'] * ms:.2f} ms"
    )
    ls = results["long_series"]
    for key in ("n_100000", "n_1000000"):
        row = ls[key]
        extra = f", celerite2 {row['celerite2_s'] * ms:.2f} ms" if "celerite2_s" in row else ""
        lines.append(
            f"one series {key[2:]:>8s}: ours {row['ours_s'] * ms:.2f} ms{extra}, "
            f"peak traced {row['ours_peak_traced_bytes'] / 1e6:.1f} MB"
        )
    lines.append(f"  time ratio 1e6/1e5: {ls['time_ratio_1e6_over_1e5']:.2f}")
    nf = ls["noise_free"]
    lines.append(
        f"  sigma=0: {nf['per_extra_candidate_s'] * 1e6:.3f} us per extra candidate after one pass"
    )
    ca = results["calibration"]
    lines.append(
        f"calibration 365x600: ours fit {ca['ours_fit_s']:.2f} s, value+grad {ca['ours_value_grad_s'] * ms:.2f} ms"
    )
    if "sklearn_fit_s" in ca:
        lines.append(
            f"  sklearn fit {ca['sklearn_fit_s']:.1f} s (x{ca['speedup_fit']:.0f}), "
            f"value+grad {ca['sklearn_value_grad_s'] * ms:.1f} ms (x{ca['speedup_value_grad']:.0f})"
        )
    rc = results["robot_calibration"]
    tg = rc["targets"]
    lines.append(
        f"calibrate robot log {rc['n_beams']} beams x {rc['n_frames']} frames ({rc['cores']} cores; "
        f"targets {tg['wall_s']:.0f} s wall, {tg['peak_rss_mb']:.0f} MB, file {tg['file_mb']:.0f} MB):"
    )
    rows: tuple[tuple[str | None, str], ...] = (
        (None, "without commands"),
        ("before", "  same, fits as before (whole-log starts, a candidate at a time)"),
        ("plain_reml", "  same, plain REML recursion (before the steady state)"),
        ("with_commands", "with commands (+ scan-change model)"),
        (
            "with_commands_before",
            "  same, as before (whole-log starts, numeric grad., 3 FFTs, ...)",
        ),
    )
    for name, label in rows:
        row = rc if name is None else rc.get(name)
        if row is None:
            continue
        lines.append(
            f"  {label:66s} {row['wall_s']:6.1f} s wall, {row['cpu_s']:6.1f} s CPU, "
            f"{row['peak_rss_mb']:4.0f} MB peak, file {row['file_mb']:.2f} MB ({row['kernel_chosen']})"
        )
    if "plain_reml" in rc:
        lines.append(f"  REML rel. diff vs plain {rc['log_likelihood_rel_diff_vs_plain']:.1e}")
    if "before" in rc:
        lines.append(f"  REML rel. diff vs before {rc['log_likelihood_rel_diff_vs_before']:.1e}")
    return lines

"""The user path: chronoception's default recipe on the independent simulator (sim.py).

Public API only (README.md of this folder: the test as written down before it ran).
  python run.py all [DIR]     # every stage below, about 6 min on 2 cores
  python run.py sim [DIR]     # simulate / cache every recording (DIR/*.npz)
  python run.py cal [DIR]     # calibrate on seeds 1000-1003 (4 x 300 s), DIR/cal.json
  python run.py est [DIR]     # estimate every test window, DIR/windows.json
  python run.py report [DIR]  # DIR/results.json
DIR defaults to ./independent_simulator_data.
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.abspath(sys.argv[2] if len(sys.argv) > 2 else "independent_simulator_data")
sys.path.insert(0, HERE)
import sim  # noqa: E402  (the independent world; imports nothing from chronoception)

CAL_SEEDS = [1000, 1001, 1002, 1003]
CAL_S = 300.0
TEST_SEEDS = list(range(2000, 2020))
TEST_S = 100.0
INTERVALS = [2.0, 5.0, 10.0, 20.0, 30.0]
PER_RUN = 3
N_FRAMES = 60
SPEEDS = [0.3, 1.2]
SPEED_L = 10.0


def rec(seed, dur, v_top=sim.V_TOP):
    tag = "" if v_top == sim.V_TOP else f"_v{v_top:g}"
    return sim.load_or_run(os.path.join(DATA, f"run{seed}_{dur:.0f}s{tag}.npz"), seed, dur, v_top)


def stage_sim():
    t0 = time.time()
    for s in CAL_SEEDS:
        rec(s, CAL_S)
    for s in TEST_SEEDS:
        rec(s, TEST_S)
        for v in SPEEDS:
            rec(s, TEST_S, v)
    print(f"simulation (or cache) {time.time() - t0:.1f} s")


def _timed(fn, *args, **kwargs):
    """fn(*args, **kwargs) as a JSON row wants it: the result, its wall seconds and the
    warnings it gave ("Category: message")."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.time()
        out = fn(*args, **kwargs)
        seconds = time.time() - t0
    return out, seconds, [f"{x.category.__name__}: {x.message}" for x in caught]


def stage_cal():
    from chronoception.perception import calibrate, concatenate_recordings

    logs = [rec(s, CAL_S) for s in CAL_SEEDS]
    frames, t, C = concatenate_recordings([(L["ranges"], L["t"], L["commands"]) for L in logs])
    lidar = tuple(float(x) for x in logs[0]["lidar"])
    cal, wall, warns = _timed(calibrate, frames, t, commands=C, lidar=lidar)
    print(f"calibration {wall:.1f} s; warnings: {warns}")
    with open(os.path.join(DATA, "cal.json"), "w") as f:
        f.write(cal.to_json())
    meta = {
        "wall_s": wall,
        "warnings": warns,
        "n_frames": int(frames.shape[0]),
        "median_spacing_s": float(np.median(np.concatenate([np.diff(L["t"]) for L in logs]))),
        "lidar": lidar,
        "frame_spacing": getattr(cal, "frame_spacing", None),
        "excluded_n": len(cal.excluded) if cal.excluded is not None else None,
    }
    with open(os.path.join(DATA, "cal_meta.json"), "w") as f:
        json.dump(meta, f, indent=1, default=str)


def windows(log, L):
    t = log["t"]
    n = round(L * sim.SCAN_HZ) + 1
    starts = np.linspace(0, len(t) - n, PER_RUN)
    for k, s0 in enumerate(np.rint(starts).astype(int)):
        yield k, s0, n


def stage_est():
    from chronoception.perception import Calibration, estimate_elapsed_time, nearest_frames

    with open(os.path.join(DATA, "cal.json")) as f:
        cal = Calibration.from_json(f.read())
    meta = json.load(open(os.path.join(DATA, "cal_meta.json")))
    dt_med = meta["median_spacing_s"]
    jobs = [("test", s, L, sim.V_TOP) for L in INTERVALS for s in TEST_SEEDS]
    jobs += [(f"speed{v:g}", s, SPEED_L, v) for v in SPEEDS for s in TEST_SEEDS]
    out = []
    t0 = time.time()
    for set_, s, L, v in jobs:
        log = rec(s, TEST_S, v)
        for k, s0, n in windows(log, L):
            idx = s0 + nearest_frames(n, N_FRAMES)
            fr = log["ranges"][idx]
            cm = log["commands"][idx]
            true = float(log["t"][idx[-1]] - log["t"][idx[0]])
            row = {
                "set": set_,
                "seed": s,
                "L": L,
                "v_top": v,
                "k": k,
                "true": true,
                "n_real": int(n),
                "n_sel": len(idx),
            }
            e, row["sc_s"], row["warnings"] = _timed(estimate_elapsed_time, fr, cal, commands=cm)
            lo, hi = (float(x) for x in e.interval95)
            row.update(map=float(e.map), lo=lo, hi=hi, sd=float(e.sd))
            row["at_boundary"] = bool(e.at_boundary)
            row["outside_calibration"] = bool(e.outside_calibration)
            g, row["gp_s"], row["gp_warnings"] = _timed(estimate_elapsed_time, fr, cal)
            lo, hi = (float(x) for x in g.interval95)
            row.update(gp_map=float(g.map), gp_lo=lo, gp_hi=hi, gp_at_boundary=bool(g.at_boundary))
            row["count_nm1"] = (n - 1) * dt_med
            row["count_n"] = n * dt_med
            # movement of the window (diagnosis only)
            seg = log["commands"][s0 : s0 + n]
            row["mean_v_cmd"] = float(np.mean(seg[:, 0]))
            row["mean_absw_cmd"] = float(np.mean(np.abs(seg[:, 1])))
            P = log["pose"][s0 : s0 + n]
            row["path_m"] = float(np.sum(np.hypot(np.diff(P[:, 0]), np.diff(P[:, 1]))))
            out.append(row)
        print(f"{set_} seed {s} L {L}: done ({time.time() - t0:.0f} s)", flush=True)
    with open(os.path.join(DATA, "windows.json"), "w") as f:
        json.dump(out, f)


def summarise(rows, key="map", lo="lo", hi="hi"):
    true = np.array([r["true"] for r in rows])
    est = np.array([r[key] for r in rows])
    ratio = est / true
    err = ratio - 1
    seeds = sorted({r["seed"] for r in rows})
    per_run = np.array(
        [np.mean([e for e, r in zip(err, rows, strict=True) if r["seed"] == s]) for s in seeds]
    )
    d = {
        "n": len(rows),
        "mean_rel_error": float(np.mean(err)),
        "mean_rel_error_se_runs": float(np.std(per_run, ddof=1) / np.sqrt(len(per_run))),
        "median_rel_error": float(np.median(err)),
        "mean_estimate_s": float(np.mean(est)),
        "mean_true_s": float(np.mean(true)),
        "cv": float(np.std(ratio, ddof=1) / np.mean(ratio)),
    }
    if lo is not None:
        cov = np.array([r[lo] <= r["true"] <= r[hi] for r in rows])
        p = float(np.mean(cov))
        d.update(
            coverage=p,
            coverage_k=int(cov.sum()),
            coverage_se=float(np.sqrt(p * (1 - p) / len(rows))),
            median_halfwidth_rel=float(np.median([(r[hi] - r[lo]) / 2 / r["true"] for r in rows])),
        )
    return d


def stage_report():
    rows = json.load(open(os.path.join(DATA, "windows.json")))
    meta = json.load(open(os.path.join(DATA, "cal_meta.json")))
    res = {"calibration": meta, "intervals": {}, "speed": {}}
    for L in INTERVALS:
        R = [r for r in rows if r["set"] == "test" and r["L"] == L]
        d = {"scan_change": summarise(R)}
        d["scan_change"]["share_at_boundary"] = float(np.mean([r["at_boundary"] for r in R]))
        d["scan_change"]["share_outside_calibration"] = float(
            np.mean([r["outside_calibration"] for r in R])
        )
        d["scan_change"]["windows_with_warnings"] = int(sum(bool(r["warnings"]) for r in R))
        d["scan_change"]["warnings"] = sorted({w for r in R for w in r["warnings"]})
        d["scan_change"]["time_per_window_s"] = float(np.mean([r["sc_s"] for r in R]))
        d["gp"] = summarise(R, "gp_map", "gp_lo", "gp_hi")
        d["gp"]["share_at_boundary"] = float(np.mean([r["gp_at_boundary"] for r in R]))
        d["gp"]["warnings"] = sorted({w for r in R for w in r["gp_warnings"]})
        d["counting_nminus1"] = summarise(R, "count_nm1", None, None)
        d["counting_n"] = summarise(R, "count_n", None, None)
        res["intervals"][f"{L:g}"] = d
    for v in SPEEDS:
        R = [r for r in rows if r["set"] == f"speed{v:g}"]
        d = {"scan_change": summarise(R), "gp": summarise(R, "gp_map", "gp_lo", "gp_hi")}
        d["scan_change"]["share_at_boundary"] = float(np.mean([r["at_boundary"] for r in R]))
        d["scan_change"]["share_outside_calibration"] = float(
            np.mean([r["outside_calibration"] for r in R])
        )
        d["scan_change"]["warnings"] = sorted({w for r in R for w in r["warnings"]})
        d["mean_v_cmd"] = float(np.mean([r["mean_v_cmd"] for r in R]))
        res["speed"][f"{v:g}"] = d
    R10 = [r for r in rows if r["set"] == "test" and r["L"] == SPEED_L]
    res["speed"]["0.6 (test set, same windows)"] = {
        "mean_v_cmd": float(np.mean([r["mean_v_cmd"] for r in R10])),
        "mean_map_s": float(np.mean([r["map"] for r in R10])),
    }
    with open(os.path.join(DATA, "results.json"), "w") as f:
        json.dump(res, f, indent=1)
    print(json.dumps(res, indent=1)[:6000])


def stage_all():
    for stage in (stage_sim, stage_cal, stage_est, stage_report):
        stage()


if __name__ == "__main__":
    os.makedirs(DATA, exist_ok=True)
    stages = {"all": stage_all, "sim": stage_sim, "cal": stage_cal, "est": stage_est}
    stages["report"] = stage_report
    stages[sys.argv[1] if len(sys.argv) > 1 else "all"]()

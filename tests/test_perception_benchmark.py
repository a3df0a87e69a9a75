"""The perception benchmark: windows, statistics with run-level bootstrap, determinism."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("mujoco")

from chronoception.experiments.perception_benchmark import (
    DEFAULT_SUITE,
    DEFAULT_TRANSFERS,
    HELDOUT_SETS,
    HELDOUT_SUITE,
    HELDOUT_SUITE_2,
    HELDOUT_SUITE_3,
    HELDOUT_SUITE_4,
    HELDOUT_SUITE_5,
    HELDOUT_TRANSFERS,
    HELDOUT_WORLDS,
    ROW_FIELDS,
    TABLE_FIELDS,
    BenchmarkConfig,
    CountingEstimator,
    OUWorldEstimator,
    Recording,
    Variant,
    Window,
    benchmark_markdown,
    cut_windows,
    run_perception_benchmark,
    summarise,
    write_benchmark,
)
from chronoception.experiments.perception_benchmark.files import MARKDOWN_CELL_KEY
from chronoception.experiments.perception_benchmark.suite import _seed
from chronoception.experiments.time_study import ROW_FIELDS as TIME_ROW_FIELDS
from chronoception.worlds import RobotWorldConfig


def _tiny(cache_dir: Path | None = None) -> BenchmarkConfig:
    """A very small benchmark: one robot variant (24 beams) and a turning one."""
    small = RobotWorldConfig(n_beams=24)
    return replace(
        BenchmarkConfig.quick(cache_dir=cache_dir),
        variants=(
            Variant("default", "24 beams", small),
            Variant("turn", "turning", replace(small, robot_behaviour="turn")),
        ),
        transfers=(("default", "turn"),),
        calibration_runs=1,
        calibration_s=40.0,
        test_runs=2,
        test_run_s=12.0,
        windows=4,
        intervals_s=(2.0, 5.0),
        bootstrap=20,
    )


ESTIMATORS = (OUWorldEstimator("ou", n_terms=1, beam_step=3), CountingEstimator())


def test_suite_has_the_variants_users_differ_in() -> None:
    names = [v.name for v in DEFAULT_SUITE]
    assert len(names) >= 9 and len(set(names)) == len(names)
    behaviours = {
        v.world.robot_behaviour for v in DEFAULT_SUITE if isinstance(v.world, RobotWorldConfig)
    }
    assert behaviours == {"wander", "turn", "stop-and-go", "wall-follow"}
    assert "ou" in names
    speeds = {
        v.name: v.world.robot_speed_m_s
        for v in DEFAULT_SUITE
        if isinstance(v.world, RobotWorldConfig)
    }
    assert speeds["slow"] == 0.5 * speeds["default"] and speeds["fast"] == 2 * speeds["default"]
    # every robot variant but the default is a held-out test of the default calibration
    assert {t for c, t in DEFAULT_TRANSFERS if c == "default"} == set(names) - {"default", "ou"}


def test_other_robots_are_calibrated_on_themselves_only() -> None:
    """The mounted robots and those whose LIDAR sees less than all round are other
    robots, each calibrated on itself; the suite's robots have the default LIDAR."""
    import math

    from chronoception.experiments.perception_benchmark import FOV_SUITE, MOUNTED_SUITE

    cfg = BenchmarkConfig()
    assert cfg.variants == DEFAULT_SUITE + MOUNTED_SUITE + FOV_SUITE
    names = {v.name for v in MOUNTED_SUITE + FOV_SUITE}
    assert len(names) == 5 and not names & {v.name for v in DEFAULT_SUITE}
    mounts = [v.world.lidar_mount for v in MOUNTED_SUITE]  # type: ignore[union-attr]
    assert len(set(mounts)) == 3 and (0.0, 0.0, 0.0) not in mounts
    views = [(v.world.lidar_fov_rad, v.world.n_beams) for v in FOV_SUITE]  # type: ignore[union-attr]
    assert views == [(1.5 * math.pi, 271), (math.pi, 181)]  # beams 1 degree apart
    # another robot, not a held-out world of the default one: no transfers either way
    assert not any(c in names or t in names for c, t in cfg.transfers)
    default = RobotWorldConfig()
    assert all(
        (v.world.lidar_mount, v.world.lidar_fov_rad) == (default.lidar_mount, default.lidar_fov_rad)
        for v in DEFAULT_SUITE + HELDOUT_WORLDS
        if isinstance(v.world, RobotWorldConfig)
    )


def test_heldout_worlds_are_new_and_only_tested_from_the_default() -> None:
    suite = {v.name: v.world for v in DEFAULT_SUITE}
    heldout = HELDOUT_WORLDS
    names = [v.name for v in heldout]
    assert HELDOUT_SETS == (
        HELDOUT_SUITE,
        HELDOUT_SUITE_2,
        HELDOUT_SUITE_3,
        HELDOUT_SUITE_4,
        HELDOUT_SUITE_5,
    )
    assert heldout == tuple(v for one in HELDOUT_SETS for v in one)
    assert [len(one) >= 6 for one in HELDOUT_SETS] == [True] * 5
    assert len(set(names)) == len(names) and not set(names) & set(suite)
    # each is a robot world unlike every world of the suite and of the other held-out sets
    worlds = [v.world for v in heldout]
    assert all(w not in suite.values() and worlds.count(w) == 1 for w in worlds)
    assert all(isinstance(w, RobotWorldConfig) for w in worlds)
    transfers = HELDOUT_TRANSFERS
    assert {c for c, _ in transfers} == {"default"}
    assert [t for _, t in transfers] == names
    cfg = BenchmarkConfig()
    assert cfg.heldout == heldout and set(transfers) <= set(cfg.transfers)


def test_a_heldout_world_gets_held_out_rows_only() -> None:
    base = _tiny()
    small = replace(base.variants[0].world, room_size_m=(5.0, 4.0), n_static_obstacles=3)  # type: ignore[type-var]
    cfg = replace(
        base,
        heldout=(Variant("small-room", "5 x 4 m", small),),
        transfers=(("default", "turn"), ("default", "small-room")),
    )
    result = run_perception_benchmark(cfg, ESTIMATORS)
    rows = [r for r in result.rows if r["variant"] == "small-room"]
    assert len(rows) == 2 * 2  # 2 estimators x 2 intervals, from the default only
    assert all(r["calibrated_on"] == "default" and not r["matched"] for r in rows)
    assert not any(k.startswith("small-room/") for k in result.fit_s)
    with pytest.raises(ValueError, match="not in the suite"):
        replace(cfg, transfers=(("small-room", "default"),))


def test_seeds_differ_by_role_variant_and_index() -> None:
    seeds = {_seed(0, n, role, i) for n in ("a", "b") for role in (0, 1) for i in range(5)}
    assert len(seeds) == 20
    assert _seed(0, "a", 1, 3) == _seed(0, "a", 1, 3)
    assert _seed(1, "a", 1, 3) != _seed(0, "a", 1, 3)


def test_windows_start_and_end_on_frames_and_spread_over_runs() -> None:
    t = np.arange(0, 401) / 20.0  # 20 s at 20 Hz
    frames = np.arange(401.0)[:, None] * np.ones((1, 3))
    runs = [Recording(t, frames), Recording(t, frames + 1000.0)]
    wins = cut_windows(runs, 5.0, 5, 60, "x")
    assert len(wins) == 5
    assert [w.run for w in wins] == [0, 0, 0, 1, 1]
    for w in wins:
        assert w.true_s == 5.0  # 100 gaps of 0.05 s, first and last frames kept
        assert w.frames.shape == (60, 3) and w.n_recorded == 101
        steps = np.diff(w.frames[:, 0])
        assert set(np.unique(steps)) <= {1.0, 2.0}  # the real frames nearest an even grid
    assert wins[0].frames[0, 0] == 0.0 and wins[2].frames[-1, 0] == 400.0  # spread to the ends
    assert len({w.key for w in wins}) == 5
    with pytest.raises(ValueError, match="too short"):
        cut_windows(runs, 30.0, 2, 60)


def _windows(true: np.ndarray, runs: np.ndarray) -> list[Window]:
    return [
        Window(np.zeros((3, 1)), None, None, float(t), int(r), 11)
        for t, r in zip(true, runs, strict=True)
    ]


def test_summary_statistics_and_run_bootstrap() -> None:
    rng = np.random.default_rng(0)
    true = np.full(40, 10.0)
    runs = np.repeat(np.arange(8), 5)
    # every run biased by its own factor: windows of a run move together
    factor = np.exp(rng.normal(0, 0.2, 8))[runs]
    est = true * factor
    lo, hi = est * 0.8, est * 1.25
    nan = np.full(40, np.nan)
    values = np.stack([est, lo, hi, 0.1 * est, nan, np.ones(40)], axis=1)
    out = summarise(values, _windows(true, runs), 10.0, 2.0, 500, np.random.default_rng(1))
    assert list(out) == list(TIME_ROW_FIELDS)
    assert out["n_trials"] == 40 and out["n_runs"] == 8 and out["n_failed"] == 0
    assert out["true_s"] == 10.0
    assert out["rel_error"] == pytest.approx(np.mean(factor) - 1.0)
    assert out["median_rel_error"] == pytest.approx(np.median(factor) - 1.0)
    assert out["cv"] == pytest.approx(np.std(est, ddof=1) / np.mean(est))
    assert out["coverage95"] == pytest.approx(np.mean((lo <= 10) & (10 <= hi)))
    assert out["counting_clock_mean_s"] == pytest.approx(5.0)  # (11 - 1) frames at 2 Hz
    # the bootstrap over runs sees 8 independent values of sd ~0.2: se ~0.2 / sqrt(8);
    # over 40 windows as if independent it would be ~sqrt(5) times smaller
    assert 0.04 < out["rel_error_boot_se"] < 0.12
    assert out["rel_error_boot_se"] > 1.5 * out["rel_error_se"]
    # failed windows are dropped and counted
    values[:3, 0] = np.nan
    out2 = summarise(values, _windows(true, runs), 10.0, 2.0, 50, np.random.default_rng(1))
    assert out2["n_trials"] == 37 and out2["n_failed"] == 3


def test_a_window_longer_than_its_interval_counts_its_own_error() -> None:
    # windows end on frames: one of 10.2 s judged 10.2 s is exact for a 10 s interval
    true = np.array([10.2, 9.9, 10.0, 10.1])
    values = np.stack([true, 0.9 * true, 1.1 * true, 0.1 * true, true, true], axis=1)
    out = summarise(values, _windows(true, np.arange(4)), 10.0, 1.0, 20, np.random.default_rng(0))
    assert out["rel_error"] == pytest.approx(0.0, abs=1e-12)
    assert out["cv"] == pytest.approx(0.0, abs=1e-12) and out["coverage95"] == 1.0


def test_benchmark_rows_are_complete_deterministic_and_cached(tmp_path: Path) -> None:
    first = run_perception_benchmark(_tiny(), ESTIMATORS)
    rows = first.rows
    # 2 matched variants + 1 transfer, 2 estimators, 2 intervals
    assert len(rows) == 3 * 2 * 2
    for row in rows:
        assert list(row) == list(ROW_FIELDS)
        assert row["n_trials"] + row["n_failed"] == 4 and row["n_runs"] == 2
    held = [r for r in rows if not r["matched"]]
    assert {(r["calibrated_on"], r["variant"]) for r in held} == {("default", "turn")}
    counting = [r for r in rows if r["estimator"] == "counting"]
    assert all(abs(r["rel_error"]) < 1e-9 and r["coverage95"] == 1.0 for r in counting)
    ou = [r for r in rows if r["estimator"] == "ou"]
    assert all(math.isfinite(r["rel_error"]) and r["mean_s"] > 0 for r in ou)
    # the same windows for the matched and the held-out rows of a variant
    est = [e for e in first.estimates if e["variant"] == "turn" and e["estimator"] == "ou"]
    assert {e["calibrated_on"] for e in est} == {"turn", "default"}
    # cached (written, then read) runs, and two workers, give the same rows
    cached = _tiny(tmp_path)
    second = run_perception_benchmark(cached, ESTIMATORS, workers=2)
    third = run_perception_benchmark(cached, ESTIMATORS)
    assert _same(second.rows, rows) and _same(third.rows, rows)
    assert any((tmp_path / "recordings").iterdir()) and any((tmp_path / "fits").iterdir())
    # the files: strict JSON (NaN as null), the CSV table, the figure
    write_benchmark(first, tmp_path / "out")
    data = json.loads((tmp_path / "out" / "perception_benchmark.json").read_text())
    assert data["row_fields"] == list(ROW_FIELDS) and len(data["rows"]) == len(rows)
    summary = data["coverage_summary"]
    assert set(summary) == {"ou"}  # the counting clock has no interval
    assert summary["ou"]["matched"]["cells"] == 4 and summary["ou"]["held_out"]["cells"] == 2
    table = (tmp_path / "out" / "perception_benchmark.csv").read_text().splitlines()
    assert table[0].split(",") == list(TABLE_FIELDS) and len(table) == len(rows) + 1
    markdown = (tmp_path / "out" / "perception_benchmark.md").read_text()
    assert markdown == benchmark_markdown(rows)
    assert "## ou: matched" in markdown and "## ou: held out" in markdown
    png = (tmp_path / "out" / "perception_benchmark.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def _same(a: list[dict[str, object]], b: list[dict[str, object]]) -> bool:
    """Rows equal, NaN equal to NaN."""
    return json.dumps(a, default=str) == json.dumps(b, default=str)


def test_bad_config_is_refused() -> None:
    with pytest.raises(ValueError, match="not in the suite"):
        BenchmarkConfig(transfers=(("default", "nowhere"),))
    with pytest.raises(ValueError, match="shorter than the longest"):
        BenchmarkConfig(test_run_s=10.0)
    twice = (DEFAULT_SUITE[0], DEFAULT_SUITE[0])
    with pytest.raises(ValueError, match="unique"):
        BenchmarkConfig(variants=twice, transfers=())


def test_cli_quick_run_writes_the_four_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from chronoception.cli import main

    out = tmp_path / "pb"
    with pytest.raises(SystemExit) as exc:
        main(["perception-benchmark", "--quick", "--out", str(out), "--workers", "2"])
    assert exc.value.code == 0
    data = json.loads((out / "perception_benchmark.json").read_text())
    names = {r["estimator"] for r in data["rows"]}
    assert names == {
        "paper-independent",
        "gp-default",
        "scan-change",
        "scan-change-narrow",
        "counting",
    }
    # the narrowed twin: the same calibration and features, so the same estimates of the
    # same windows (in the same order), and an interval never wider
    windows: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for e in data["estimates"]:
        key = (e["variant"], e["calibrated_on"], e["interval_s"], e["estimator"])
        windows.setdefault(key, []).append(e)
    twins = [k for k in windows if k[3] == "scan-change-narrow"]
    assert twins
    for key in twins:
        default = windows[(*key[:3], "scan-change")]
        assert len(default) == len(windows[key])
        for a, b in zip(default, windows[key], strict=True):
            assert (a["run"], a["true_s"]) == (b["run"], b["true_s"])
            assert b["estimate_s"] == pytest.approx(a["estimate_s"], rel=1e-9)
            assert b["high_s"] - b["low_s"] <= (a["high_s"] - a["low_s"]) * (1 + 1e-12)
    assert (out / "perception_benchmark.csv").exists()
    assert (out / "perception_benchmark.png").exists()
    assert "## scan-change-narrow: matched" in (out / "perception_benchmark.md").read_text()
    # the efference-copy model on the robot it was calibrated on: within 10 % on 6 windows
    cells = [
        r
        for r in data["rows"]
        if r["estimator"] == "scan-change" and r["matched"] and r["variant"] != "ou"
    ]
    assert cells and all(abs(r["rel_error"]) < 0.10 for r in cells)
    printed = capsys.readouterr().out
    assert "scan-change" in printed
    assert "scan-change: matched coverage in 0.90-0.97 in " in printed
    assert "beyond chance in " in printed and " worlds pooled; held out >= 0.85 in " in printed
    # the last line names the four files it wrote (it once left out the .md)
    assert f"wrote {out / 'perception_benchmark.json'}, .csv, .md and .png in " in printed


def test_cli_refuses_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from chronoception.cli import main

    for args, needle in (
        (["--workers", "0"], "--workers"),
        (["--seed", "-1"], "--seed"),
    ):
        with pytest.raises(SystemExit) as exc:
            main(["perception-benchmark", "--quick", "--out", str(tmp_path / "x"), *args])
        assert exc.value.code == 2
        assert needle in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_between_world_bias_spread_is_the_sd_of_the_calibrations_biases() -> None:
    from chronoception.experiments.perception_benchmark.run import between_world_bias_spread
    from chronoception.perception.scan_change import MotionNoise, ScanChangeCalibration
    from chronoception.perception.scan_matching import BeamGeometry

    def cal(biases: list[float]) -> ScanChangeCalibration:
        return ScanChangeCalibration(
            geometry=BeamGeometry.from_angles(np.linspace(-1, 1, 5)),
            motion_noise=MotionNoise(), change=None, jitter_sd=0.25,
            kappa_window_s=[2.0, 10.0], kappa=[1.0, 1.0], gap_range_s=(0.05, 0.2),
            log_bias=biases,
        )  # fmt: skip

    b = [[-0.01, 0.0], [0.02, -0.01], [0.0, 0.01]]
    models = {f"w{i}": {"sc": cal(v), "ou": object()} for i, v in enumerate(b)}
    out = between_world_bias_spread(models)
    assert set(out) == {"sc"} and out["sc"]["window_s"] == [2.0, 10.0]
    assert out["sc"]["sd"] == pytest.approx(np.std(np.array(b), axis=0, ddof=1).tolist())
    assert out["sc"]["n_variants"] == 3
    # fewer than three calibrations say nothing about how worlds differ
    assert between_world_bias_spread({k: models[k] for k in ("w0", "w1")}) == {}


def _cell(variant: str, cal: str, tau: float, n: int, covered: int, se: float = 0.05) -> dict:
    return {
        "variant": variant,
        "calibrated_on": cal,
        "matched": variant == cal,
        "estimator": "scan-change",
        "true_s": tau,
        "n_trials": n,
        "coverage95": covered / n if n else math.nan,
        "coverage95_boot_se": se,
    }


def test_share_in_band_if_exact_is_the_binomial_probability() -> None:
    from scipy.stats import binom

    from chronoception.experiments.perception_benchmark import share_in_band_if_exact

    # 0.90 <= k / 60 <= 0.97: k = 54 ... 58
    assert share_in_band_if_exact(60) == pytest.approx(
        binom.cdf(58, 60, 0.95) - binom.cdf(53, 60, 0.95), rel=1e-12
    )
    assert share_in_band_if_exact(200, (0.0, 1.0)) == pytest.approx(1.0, rel=1e-12)
    assert math.isnan(share_in_band_if_exact(0))


def test_coverage_summary_counts_pools_and_lists() -> None:
    from chronoception.experiments.perception_benchmark import coverage_summary

    rows = [
        _cell("a", "a", 2.0, 60, 57),  # 0.95: in the band
        _cell("b", "b", 2.0, 60, 60),  # 1.00: above
        _cell("a", "a", 30.0, 60, 53),  # 0.883: below
        _cell("b", "b", 30.0, 40, 38),  # 0.95: in the band
        _cell("c", "a", 2.0, 60, 48, se=0.04),  # 0.80 held out: 1.25 se below 0.85
        _cell("c", "a", 30.0, 60, 51),  # 0.85 exactly: at the floor
        _cell("d", "a", 2.0, 0, 0),  # nothing estimated: not counted
        {**_cell("a", "a", 2.0, 60, 60), "estimator": "counting"},  # a clock: left out
    ]
    out = coverage_summary(rows)
    assert set(out) == {"scan-change"}
    m, h = out["scan-change"]["matched"], out["scan-change"]["held_out"]
    assert (m["cells"], m["in_band"], m["above"], m["below"]) == (4, 2, 1, 1)
    assert m["in_band"] + m["above"] + m["below"] == m["cells"]
    from chronoception.experiments.perception_benchmark import share_in_band_if_exact

    exact = 3 * share_in_band_if_exact(60) + share_in_band_if_exact(40)
    assert m["in_band_if_exact"] == pytest.approx(exact, rel=1e-12)
    two, thirty = m["pooled"]
    assert (two["true_s"], two["cells"], two["windows"]) == (2.0, 2, 120)
    assert two["coverage95"] == pytest.approx(117 / 120, rel=1e-12)
    assert two["binomial_se"] == pytest.approx(math.sqrt(0.95 * 0.05 / 120), rel=1e-12)
    assert two["z_from_nominal"] == pytest.approx((117 / 120 - 0.95) / two["binomial_se"])
    assert thirty["windows"] == 100 and thirty["coverage95"] == pytest.approx(91 / 100)
    # the cells' own spread: sd over cells / sqrt(cells)
    assert two["cell_se"] == pytest.approx(np.std([0.95, 1.0], ddof=1) / math.sqrt(2))
    assert (h["cells"], h["at_least_floor"]) == (2, 1)
    # the held-out windows pooled per interval, one world each here (no spread to measure)
    h2, h30 = h["pooled"]
    assert (h2["true_s"], h2["cells"], h2["windows"]) == (2.0, 1, 60)
    assert h2["coverage95"] == pytest.approx(0.8) and h30["coverage95"] == pytest.approx(0.85)
    assert math.isnan(h2["cell_se"])
    (low,) = h["below"]
    assert (low["variant"], low["calibrated_on"], low["true_s"]) == ("c", "a", 2.0)
    assert low["se_below_floor"] == pytest.approx((0.85 - 0.8) / 0.04)
    # rows read back from the JSON carry NaN as null: the same summary
    back = json.loads(json.dumps([{**r, "coverage95_boot_se": None} for r in rows]))
    again = coverage_summary(back)["scan-change"]
    assert again["matched"] == m
    assert json.dumps(again["held_out"]["pooled"]) == json.dumps(h["pooled"])
    assert math.isnan(again["held_out"]["below"][0]["se_below_floor"])


@pytest.mark.parametrize(
    ("k", "n", "p"), [(60, 60, 0.97), (50, 60, 0.9), (998, 1080, 0.97), (0, 5, 0.5), (3, 3, 0.2)]
)
def test_binomial_tail_matches_scipy(k: int, n: int, p: float) -> None:
    from scipy import stats

    from chronoception.experiments.perception_benchmark import binomial_tail

    assert binomial_tail(k, n, p, upper=True) == pytest.approx(stats.binom.sf(k - 1, n, p), 1e-9)
    assert binomial_tail(k, n, p, upper=False) == pytest.approx(stats.binom.cdf(k, n, p), 1e-9)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        binomial_tail(n + 1, n, p, upper=True)


def test_coverage_summary_says_what_lies_beyond_chance() -> None:
    from scipy import stats

    from chronoception.experiments.perception_benchmark import coverage_summary

    rows = [
        _cell("a", "a", 2.0, 60, 60),  # 1.00: above the band, but 0.97 gives it 16 %
        _cell("a", "a", 30.0, 60, 60),  # the same: world a pooled is 120 / 120
        _cell("b", "b", 2.0, 60, 48),  # 0.80: below the band beyond chance
        _cell("b", "b", 30.0, 60, 51),  # 0.85 alone is within chance of 0.90; b pooled is not
        _cell("c", "a", 2.0, 60, 48),  # held out, 0.80 at the 0.85 floor: 15 %
        _cell("c", "a", 30.0, 60, 40),  # held out, 0.67: beyond chance
    ]
    out = coverage_summary(rows)["scan-change"]
    m, h = out["matched"], out["held_out"]
    (low,) = m["beyond_chance"]
    assert (low["variant"], low["true_s"]) == ("b", 2.0)
    assert low["p_below_band"] == pytest.approx(stats.binom.cdf(48, 60, 0.90), 1e-9)
    worlds = {w["variant"]: w for w in m["worlds"]}
    assert worlds["a"]["windows"] == 120
    assert worlds["a"]["p_above_band"] == pytest.approx(0.97**120, 1e-9)  # 0.026
    assert worlds["b"]["coverage95"] == pytest.approx(99 / 120)
    assert worlds["b"]["p_below_band"] == pytest.approx(stats.binom.cdf(99, 120, 0.90), 1e-9)
    assert m["worlds_beyond_chance"] == ["a", "b"]
    two = m["pooled"][0]
    assert two["p_above_band"] == pytest.approx(stats.binom.sf(107, 120, 0.97), 1e-9)
    assert "p_above_band" not in h["pooled"][0]  # the band is for matched cells only
    assert [b["p_at_floor"] for b in h["below"]] == pytest.approx(
        [stats.binom.cdf(48, 60, 0.85), stats.binom.cdf(40, 60, 0.85)], 1e-9
    )
    assert h["below_beyond_chance"] == 1


def test_markdown_tables_per_estimator_and_side_by_side() -> None:
    def row(variant: str, cal: str, name: str, tau: float, err: float, share: float) -> dict:
        return {
            **_cell(variant, cal, tau, 60, 57),
            "estimator": name,
            "rel_error": err,
            "rel_error_boot_se": 0.004,
            "cv": 0.0123,
            "outside_calibration_share": share,
        }

    rows = [
        row("a", "a", "scan-change", 2.0, 0.0123, 0.0),
        row("a", "a", "scan-change", 12.0, -0.05, 0.25),
        row("b", "a", "scan-change", 2.0, math.nan, 0.004),
        row("a", "a", "counting", 2.0, 0.0, 0.0),
        row("a", "a", "counting", 12.0, 0.0, 0.0),
    ]
    text = benchmark_markdown(rows)
    lines = text.splitlines()
    i = lines.index("## scan-change: matched")
    assert lines[i + 2] == "| calibrated on -> tested on | 2 s | 12 s |"
    assert lines[i + 4] == (
        "| a -> a | +1.2 (0.4) / 0.012 / 0.95 (0.05) | -5.0 (0.4) / 0.012 / 0.95 (0.05) [25%] |"
    )
    j = lines.index("## scan-change: held out")
    # a NaN error is "n/a"; an outside share under 0.5 % is not shown; no 12 s cell
    assert lines[j + 4] == "| a -> b | n/a (0.4) / 0.012 / 0.95 (0.05) |  |"
    assert "## counting: matched" not in text  # a clock has no interval
    # the side-by-side at the interval nearest 10 s, matched cells first
    k = lines.index("## Every estimator at 12 s")
    assert lines[k + 4] == "| calibrated on -> tested on | scan-change | counting |"
    assert lines[k + 6].startswith("| a -> a | -5.0 (0.4), cv 0.01, cov 0.95 | +0.0 (0.4)")
    assert len(lines) == k + 7  # a -> b has no 12 s cell: no row
    # rows read back from the JSON (NaN as null) give the same text
    assert benchmark_markdown(json.loads(json.dumps(rows).replace("NaN", "null"))) == text
    assert benchmark_markdown([]) == "# Perception benchmark\n\n" + MARKDOWN_CELL_KEY + "\n"

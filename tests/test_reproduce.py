"""``chronoception reproduce``: the quick run end to end, its JSON, its page in Chromium."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from chronoception.cli import main
from chronoception.experiments.config import ReproduceConfig
from chronoception.experiments.reproduce import REQUIRED_KEYS, reproduce
from chronoception.experiments.runs import plan_runs, run_all
from chronoception.report import SECTIONS, render_report
from chronoception.report.browser import check_page, find_chromium

VOLATILE = ("run_time_s", "stage_times_s", "software")


def _run_cli(args: list[str]) -> int:
    try:
        main(args)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], float]:
    out = tmp_path_factory.mktemp("reproduce")
    start = time.perf_counter()
    code = _run_cli(["reproduce", "--quick", "--seed", "0", "--out", str(out)])
    elapsed = time.perf_counter() - start
    assert code == 0
    return out, json.loads((out / "results.json").read_text()), elapsed


def test_quick_run_writes_everything(quick: tuple[Path, dict[str, Any], float]) -> None:
    out, results, _ = quick
    assert (out / "report.html").stat().st_size > 10_000
    page = (out / "report.html").read_text()
    assert page.count("<h2>") == len(SECTIONS) and "<h2>Calibrations</h2>" in page
    for name in ("psychometric", "time_estimation", "learning", "incorrect_intervals"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert results["config"]["quick"] is True


def test_schema(quick: tuple[Path, dict[str, Any], float]) -> None:
    _, r, _ = quick
    for key in REQUIRED_KEYS:
        assert key in r, key
    ps = r["psychometric"]
    for key in ("intervals_s", "p_long", "n_trials", "pse_s", "weber_fraction", "rmse_vs_mouse"):
        assert key in ps, key
    assert len(ps["intervals_s"]) == len(ps["p_long"]) == len(ps["n_trials"]) == 8
    for row in r["time_estimation"]["rows"]:
        assert {"true_s", "mean_s", "sd_s", "n_trials"} <= set(row)
    for row in r["hyperparameters"]["rows"]:
        assert {"true_lambda", "true_sigma", "duration_s", "est_lambda", "est_sigma"} <= set(row)
    assert len(r["hyperparameters"]["rows"]) == 6
    assert len(r["learning"]["mean_points"]) == r["config"]["n_episodes"]
    assert {"intervals_s", "count_per_agent", "total_per_agent", "mean_s", "median_s"} <= set(
        r["incorrect_intervals"]
    )
    assert r["td_error"]["stages"] and r["td_error"]["reward_abs_delta_by_block"]


def test_sanity(quick: tuple[Path, dict[str, Any], float]) -> None:
    _, r, _ = quick
    ps = r["psychometric"]
    p = np.array(ps["p_long"])
    n = np.array(ps["n_trials"], dtype=float)
    # monotone: no drop larger than two standard errors of the difference
    se = np.sqrt(p * (1 - p) / n + 0.25 / n**2)
    drops = p[:-1] - p[1:]
    assert np.all(drops <= 2 * np.hypot(se[:-1], se[1:])), p
    assert p[0] < 0.2 and p[-1] > 0.8
    assert 0.9 < ps["pse_s"] < 2.1
    assert math.isfinite(ps["rmse_vs_mouse"]) and ps["rmse_vs_mouse"] < 0.3
    for row in r["time_estimation"]["rows"]:
        assert abs(row["mean_s"] / row["true_s"] - 1.0) < 0.15, row
    for row in r["hyperparameters"]["rows"]:
        assert abs(row["est_lambda"] / row["true_lambda"] - 1) < 0.5, row
        assert abs(row["est_sigma"] / row["true_sigma"] - 1) < 0.5, row
    lc = r["learning"]
    assert np.mean(lc["mean_points"][-200:]) > np.mean(lc["mean_points"][:200])
    # 0.3 * 0.9995^t < 0.01 after 6802 steps: the episode it happens in matches the step count
    assert 0 < lc["epsilon_below_001_episode"] < len(lc["mean_points"])
    steps = lc["mean_steps_per_episode_before_epsilon_001"] * lc["epsilon_below_001_episode"]
    assert 6800 < steps < 6800 + 15  # crossed during the episode before it (<= 14 steps)
    td = r["td_error"]["reward_abs_delta_by_block"]
    assert np.mean(td[-3:]) < np.mean(td[:3])
    comp = r["comparisons"]
    # presence features carry no timing: far from the boundary it is near chance
    assert comp["microstimuli_ideal_clock"]["correct_far_from_boundary"] > 0.8
    assert comp["presence_gp"]["correct_far_from_boundary"] < 0.75


def test_report_opens_in_chromium(quick: tuple[Path, dict[str, Any], float]) -> None:
    out, _, _ = quick
    binary = find_chromium()
    if binary is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("chromium is not installed but CI=true: .ci/run must install it")
        pytest.skip("chromium not installed (apt-get install chromium); required in CI")
    check = check_page(out / "report.html", binary)
    assert check["loaded"] is True
    assert check["images"] >= 6
    assert check["broken_images"] == []
    assert check["errors"] == []


def test_report_rebuilds_the_page_and_figures_byte_for_byte(
    quick: tuple[Path, dict[str, Any], float], tmp_path: Path
) -> None:
    """``chronoception report results.json`` in another process gives the same bytes as
    ``reproduce``: the page and every PNG come from the results.json fields alone."""
    out, _, _ = quick
    rebuilt = tmp_path / "rebuilt"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "chronoception.cli",
            "report",
            str(out / "results.json"),
            "--out",
            str(rebuilt),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    written = sorted(p.name for p in rebuilt.iterdir())
    assert written == sorted(
        ["report.html", *(f"{s.figure.name}.png" for s in SECTIONS if s.figure)]
    )
    for name in written:
        assert (rebuilt / name).read_bytes() == (out / name).read_bytes(), name


def test_page_of_a_full_run_shows_both_worlds(
    quick: tuple[Path, dict[str, Any], float],
) -> None:
    """A full OU run carries the robot world beside it (time estimation, agents, their
    calibration): the page shows each, from those fields alone."""
    import copy

    _, quick_results, _ = quick
    results = copy.deepcopy(quick_results)
    te, ps = results["time_estimation"], results["psychometric"]
    robot = copy.deepcopy(te) | {"world": "robot"}
    robot["calibration"] = results["time_estimation"]["calibration"] | {"n_beams_used": 17}
    te["other_world"] = robot
    ps["other_world"] = copy.deepcopy(ps) | {"world": "robot", "n_agents": 2}
    results["task_robot_calibration"] = robot["calibration"] | {"n_beams_read": 9}
    page = render_report(results).page
    assert page.count("<table><tr><th>true [s]</th>") == 2 and "17 kept by the calibration" in page
    assert "Robot-world agents (2 agent(s)" in page and "robot world CV" in page
    assert "time estimation (robot)" in page and "learning agents (robot turning" in page


def test_robot_runs_train_as_many_agents_as_the_ou_run(
    quick: tuple[Path, dict[str, Any], float],
) -> None:
    """The full robot run trains the OU run's 12 agents (6 per comparison); the page says
    a robot run has fewer agents only for runs that had (4 once, or --quick)."""
    import copy

    from chronoception.report.sections import headline

    robot, ou = ReproduceConfig.make(world="robot"), ReproduceConfig.make(world="ou")
    assert (robot.n_agents, robot.comparison_agents) == (ou.n_agents, ou.comparison_agents)
    assert headline._OU_DEFAULT_AGENTS == ou.n_agents == 12
    _, quick_results, _ = quick
    results = copy.deepcopy(quick_results)
    results["psychometric"]["world"] = "robot"
    for n_agents, fewer in ((12, False), (4, True)):
        results["psychometric"]["n_agents"] = n_agents
        page = render_report(results).page
        assert ("fewer agents than the OU default" in page) == fewer


def _tiny(seed: int) -> ReproduceConfig:
    return ReproduceConfig(
        seed=seed,
        quick=True,
        hyper_sensors=20,
        hyper_settings=((0.65, 0.2),),
        time_intervals_s=(2.0, 5.0),
        time_trials=4,
        time_calibration_s=60.0,
        n_episodes=700,
        n_agents=2,
        comparison_agents=1,
        robot_agents=0,
        first_episode=300,
        td_stages=((0, 100), (600, 700)),
        n_jobs=1,
    )


def _same_result(a: Any, b: Any, name: str) -> None:
    for table in ("episodes", "td_errors"):
        x, y = getattr(a, table), getattr(b, table)
        assert list(x) == list(y)
        for key in x:  # bit for bit (NaN included)
            u, v = np.asarray(x[key]), np.asarray(y[key])
            assert u.dtype == v.dtype and u.tobytes() == v.tobytes(), (name, table, key)
    assert a.weights.shape == b.weights.shape and a.weights.tobytes() == b.weights.tobytes()


def test_training_runs_give_the_same_tables_for_any_worker_count() -> None:
    """reproduce's training runs go through the executor: one worker (in process) or two
    (processes, tasks finishing in any order) give the same tables bit for bit, those of
    one run per job, though the GP jobs of one world train together (agent k of each
    sharing k's world) and two workers split their agents into interleaved blocks."""
    from dataclasses import replace

    from chronoception.experiments.runs import _groups, _split_group
    from chronoception.learning import train

    cfg = replace(
        _tiny(5),
        n_episodes=100,
        first_episode=50,
        td_stages=((0, 50),),
        n_agents=3,
        comparison_agents=2,
    )
    jobs = plan_runs(cfg, None)
    assert [[j.name for j in g] for g in _groups(jobs)] == [["main", "csc", "presence"], ["ideal"]]
    # agents 0 and 1 cost more (three jobs read their worlds) than agent 2 (one)
    assert _split_group(_groups(jobs)[0], 2) == [((0, 2), (0,), (0,)), ((1,), (1,), (1,))]
    one, two = run_all(jobs, 1), run_all(jobs, 2)
    assert list(one) == list(two) == [j.name for j in jobs]
    for job in jobs:
        _same_result(one[job.name], two[job.name], job.name)
        _same_result(one[job.name], train(job.config), job.name)


def _stable(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(path.read_text())
    for key in VOLATILE:
        data.pop(key)
    return data


def test_same_seed_same_json_bit_for_bit(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    reproduce(_tiny(3), a)
    reproduce(_tiny(3), b)
    reproduce(_tiny(4), c)
    assert json.dumps(_stable(a / "results.json")) == json.dumps(_stable(b / "results.json"))
    assert _stable(a / "results.json") != _stable(c / "results.json")
    assert (a / "psychometric.png").read_bytes() == (b / "psychometric.png").read_bytes()


def _loky_workers() -> set[int]:
    """Process ids of this process's loky workers (joblib's local pool)."""
    import psutil

    return {
        p.pid
        for p in psutil.Process().children(recursive=True)
        if "popen_loky_posix" in " ".join(p.cmdline())
    }


def test_a_failing_stage_stops_the_background_training(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Time estimation fails while training runs on two worker processes: the error
    reaches the caller unchanged within seconds, training stopped (Cancelled), its
    workers killed."""
    from dataclasses import replace

    import psutil

    from chronoception.executor import Cancelled
    from chronoception.experiments import reproduce as module

    training: dict[str, Any] = {}

    def watched_run_all(*args: Any) -> Any:
        try:
            return run_all(*args)
        except BaseException as error:
            training["error"] = error
            raise

    busy: set[int] = set()

    def failing_time_estimation(*args: Any) -> Any:
        deadline = time.monotonic() + 60
        while len(busy) < 2 and time.monotonic() < deadline:
            busy.update(_loky_workers())
            time.sleep(0.05)
        training["failed_at"] = time.monotonic()
        training["raised"] = ValueError("time estimation broke")
        raise training["raised"]

    monkeypatch.setattr(module, "run_all", watched_run_all)
    monkeypatch.setattr(module, "run_time_estimation", failing_time_estimation)
    # long enough a training to be still running when the stage fails
    cfg = replace(_tiny(0), n_episodes=50_000, td_stages=((0, 100),), n_jobs=2)
    with pytest.raises(ValueError) as raised:
        reproduce(cfg, tmp_path / "out")
    assert raised.value is training["raised"]  # the very error, unchanged
    assert time.monotonic() - training["failed_at"] < 5.0
    assert isinstance(training["error"], Cancelled)
    assert len(busy) == 2
    assert not any(psutil.pid_exists(pid) for pid in busy)
    assert not (tmp_path / "out" / "results.json").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--world", "mars"], "unknown world"),
        (["--seed", "-1"], "'--seed': Input should be greater than or equal to 0"),
    ],
)
def test_bad_options_one_line_exit_2(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = _run_cli(["reproduce", "--quick", "--out", str(tmp_path / "r"), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / "r").exists()


def test_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "file"
    target.write_text("x")
    assert _run_cli(["reproduce", "--quick", "--out", str(target)]) == 2
    err = " ".join(capsys.readouterr().err.replace("│", " ").split())
    assert "not a directory" in err
    assert target.read_text() == "x"


def test_robot_sensor_subset_reads_every_kth_beam_and_trains_with_a_shared_calibration() -> None:
    from chronoception.learning import GPTimerConfig, TrainingConfig, train
    from chronoception.perception import calibrate
    from chronoception.worlds import RobotWorld, RobotWorldConfig, SensorSubsetConfig

    spec = SensorSubsetConfig(RobotWorldConfig(), sensor_step=15)
    world = spec.build()
    assert world.n_sensors == 25 and tuple(world.sensors[:3]) == (0, 15, 30)
    world.reset(7)
    t, frames = world.advance(20.0)
    full = RobotWorld(RobotWorldConfig())
    full.reset(7)
    _, all_beams = full.advance(20.0)
    assert np.array_equal(frames, all_beams[:, world.sensors])
    cal = calibrate(frames, t, shared=True, n_terms=1)
    config = TrainingConfig(
        n_episodes=150, n_agents=1, seed=0, world=spec, timer=GPTimerConfig(calibration=cal)
    )
    result = train(config)
    perceived = np.asarray(result.episodes["perceived_interval_s"])
    assert np.isfinite(perceived).any()
    with pytest.raises(ValueError, match="sensor_step"):
        SensorSubsetConfig(RobotWorldConfig(), sensor_step=0)
    with pytest.raises(ValueError, match="sensor_step must be in"):
        SensorSubsetConfig(RobotWorldConfig(n_beams=10), sensor_step=11).build()
    other = calibrate(frames[:, :5], t, shared=True, n_terms=1)
    with pytest.raises(ValueError, match="sensors"):
        train(TrainingConfig(n_episodes=2, world=spec, timer=GPTimerConfig(calibration=other)))


def test_robot_time_estimation_calibrates_on_warmed_up_runs() -> None:
    from dataclasses import replace

    from chronoception.experiments.config import stage_rng
    from chronoception.experiments.time_estimation import calibrate_robot, run_time_estimation

    cfg = replace(
        ReproduceConfig.make(world="robot", quick=True),
        robot_calibration_runs=2,
        robot_efference_calibration_runs=3,
        robot_calibration_s=40.0,
        robot_run_s=40.0,
        time_intervals_s=(2.0, 5.0),
        time_trials=6,
    )
    with pytest.raises(ValueError, match="robot_efference_calibration_runs"):
        replace(cfg, robot_efference_calibration_runs=0)
    cal, info = calibrate_robot(cfg, stage_rng(0, "robot_calibration"))
    assert info["runs"] == 2 and info["duration_s"] == 80.0
    assert cal.n_sensors == info["n_beams_read"] == 25
    assert cal.kernel_family == "ou" and info["acf_check"] is not None
    # two runs joined with a break: the record counts the runs, not the gap between them
    assert 79.0 < cal.duration_s < 81.0
    te = run_time_estimation(cfg, "robot", stage_rng(0, "time_estimation_robot"), (cal, info))
    assert [r["n_trials"] for r in te["rows"]] == [6, 6]
    assert all(0.2 * r["true_s"] < r["mean_s"] < 5.0 * r["true_s"] for r in te["rows"])
    # beside the paper's model, the default with commands (scan-change, efference copy):
    # the same protocol on its own runs, all beams; within a few per cent here
    eff = te["efference_copy"]
    # its own number of calibration runs (the perception benchmark's recipe takes 4)
    assert eff["n_sensors"] == 365 and eff["calibration"]["runs"] == 3
    assert eff["calibration"]["duration_s"] == 120.0
    assert [r["n_trials"] for r in eff["rows"]] == [6, 6]
    assert all(abs(r["rel_error"]) < 0.1 for r in eff["rows"])


def test_quick_robot_run_is_all_on_the_robot(tmp_path: Path) -> None:
    """``make reproduce`` runs ``--world robot``: every learning result on the robot."""
    out = tmp_path / "robot"
    assert _run_cli(["reproduce", "--quick", "--world", "robot", "--out", str(out)]) == 0
    r = json.loads((out / "results.json").read_text())
    for key in REQUIRED_KEYS:
        assert key in r, key
    assert r["config"]["world"] == "robot" and r["psychometric"]["world"] == "robot"
    assert r["time_estimation"]["world"] == "robot"
    eff = r["time_estimation"]["efference_copy"]["rows"]
    assert [row["true_s"] for row in eff] == r["config"]["time_intervals_s"]
    assert "efference copy" in (out / "report.html").read_text()
    task = r["task_robot_calibration"]
    assert task["robot_speed_m_s"] == 0.0 and task["robot_turn_rate_rad_s"] > 0.0
    assert task["n_beams_read"] == len(range(0, 365, r["config"]["task_robot_beam_step"]))
    ps = r["psychometric"]
    assert ps["p_long"][0] < 0.2 and ps["p_long"][-1] > 0.8
    assert {"rmse_ok", "pse_ok"} <= set(ps["criteria"])
    assert (out / "report.html").stat().st_size > 10_000

"""Velocity commands (efference copy) in logs, bags, calibration files and the defaults:
round trips bit for bit, one-line errors, and the scan-change model chosen when a
recording carries its commands."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from chronoception.cli import main
from chronoception.io import COMMAND_COLUMNS, LogError, read_log, write_log

FRAMES = np.random.default_rng(0).uniform(0.5, 5.0, (30, 6))
TIMES = np.arange(30) / 20.0
COMMANDS = np.random.default_rng(1).normal(0.0, 0.5, (30, 2))
LIDAR = (-math.pi, math.pi - 2 * math.pi / 6, 8.0)


@pytest.mark.parametrize("ext", ["csv", "npz", "parquet"])
def test_commands_round_trip_in_every_log_format(tmp_path: Path, ext: str) -> None:
    path = tmp_path / f"run.{ext}"
    lidar = LIDAR if ext in ("npz", "parquet") else None  # a CSV has nowhere to keep it
    write_log(path, FRAMES, TIMES, commands=COMMANDS, lidar=lidar)
    log = read_log(path)
    assert np.array_equal(log.frames, FRAMES) and np.array_equal(log.timestamps, TIMES)
    assert log.commands is not None and np.array_equal(log.commands, COMMANDS)
    assert log.sensor_names == tuple(f"sensor_{j}" for j in range(6))
    assert log.lidar == lidar
    # without commands, nothing changes
    write_log(path, FRAMES, TIMES)
    assert read_log(path).commands is None


def test_command_columns_are_documented_names(tmp_path: Path) -> None:
    assert COMMAND_COLUMNS == ("cmd_linear_m_s", "cmd_angular_rad_s")
    path = tmp_path / "run.csv"
    write_log(path, FRAMES[:3, :1], TIMES[:3], ["range"], commands=COMMANDS[:3])
    assert path.read_text().splitlines()[0] == "t,range,cmd_linear_m_s,cmd_angular_rad_s"
    # a user's CSV with the two columns anywhere
    path.write_text("cmd_angular_rad_s,t,a,cmd_linear_m_s\n0.1,0,1.5,0.3\n0.2,0.05,1.6,0.4\n")
    log = read_log(path)
    assert log.sensor_names == ("a",)
    assert np.array_equal(log.commands, [[0.3, 0.1], [0.4, 0.2]])


def test_bad_commands_are_one_line_errors(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    path.write_text("t,a,cmd_linear_m_s\n0,1.5,0.3\n0.05,1.6,0.4\n")
    with pytest.raises(LogError, match="without 'cmd_angular_rad_s'"):
        read_log(path)
    path.write_text("t,a,cmd_linear_m_s,cmd_angular_rad_s\n0,1.5,0.3,\n0.05,1.6,0.4,0\n")
    with pytest.raises(LogError, match="command at frame 0 is not finite"):
        read_log(path)
    with pytest.raises(ValueError, match=r"one \(linear, angular\) command per frame"):
        write_log(tmp_path / "x.npz", FRAMES, TIMES, commands=COMMANDS[:5])
    with pytest.raises(ValueError, match="reserved for the velocity commands"):
        write_log(tmp_path / "x.csv", FRAMES[:, :2], TIMES, ["a", "cmd_linear_m_s"])
    with pytest.raises(ValueError, match="do not keep the LIDAR"):
        write_log(tmp_path / "x.csv", FRAMES, TIMES, lidar=LIDAR)
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x.npz").exists()


def _command_bag(path: Path, frames: np.ndarray, angle_min: float, angle_max: float) -> None:
    """A bag of ``frames`` with COMMANDS, its beams from ``angle_min`` to ``angle_max``."""
    from chronoception.io import write_rosbag

    write_rosbag(
        path,
        frames,
        TIMES + 100.0,
        angle_min=angle_min,
        angle_max=angle_max,
        range_max=LIDAR[2],
        commands=COMMANDS,
    )


def test_commands_round_trip_in_a_ros2_bag(tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    from chronoception.io import read_rosbag, write_rosbag

    _command_bag(tmp_path / "bag", FRAMES, LIDAR[0], LIDAR[1])
    log = read_rosbag(tmp_path / "bag")
    assert log.commands is not None and np.array_equal(log.commands, COMMANDS)  # float64
    assert log.lidar == pytest.approx(LIDAR, rel=1e-6)  # float32 in the LaserScan
    assert read_log(tmp_path / "bag").commands is not None
    with pytest.raises(LogError, match="no geometry_msgs/msg/Twist topic '/other'"):
        read_rosbag(tmp_path / "bag", command_topic="/other")
    # a bag without commands reads as before
    write_rosbag(tmp_path / "plain", FRAMES, TIMES + 100.0)
    assert read_rosbag(tmp_path / "plain").commands is None
    with pytest.raises(ValueError, match="must differ"):
        write_rosbag(tmp_path / "b2", FRAMES, TIMES, commands=COMMANDS, command_topic="/scan")


def test_a_clockwise_scanner_is_read_counter_clockwise(tmp_path: Path) -> None:
    """A LaserScan whose angles decrease (angle_increment < 0) reads as the same scan
    with its beams reversed: beam 0 at the smallest angle, the lidar's angles increasing
    (the scan-change model's geometry needs them so; until now its lidar was dropped)."""
    pytest.importorskip("rosbags")
    from chronoception.io import read_rosbag

    _command_bag(tmp_path / "cw", FRAMES[:, ::-1], LIDAR[1], LIDAR[0])
    log = read_rosbag(tmp_path / "cw")
    assert np.array_equal(log.frames, FRAMES.astype(np.float32).astype(np.float64))
    assert log.lidar == pytest.approx(LIDAR, rel=1e-6)
    assert log.commands is not None and np.array_equal(log.commands, COMMANDS)


def test_commands_at_scans_are_the_last_received() -> None:
    from chronoception.io.rosbag.reading import _commands_at

    scans = np.array([5, 10, 15, 20, 30], dtype=np.int64)
    times = [10, 18, 25]
    values = np.array([[1.0, 0.1], [2.0, 0.2], [3.0, 0.3]])
    out = _commands_at(scans, times, values)
    # before the first command: standing; at its time: that command
    assert np.array_equal(out, [[0, 0], [1, 0.1], [1, 0.1], [2, 0.2], [3, 0.3]])


# ----------------------------------------------------------------------------- defaults
@pytest.fixture(scope="module")
def robot_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 120-beam robot log with commands (40 s) and its calibration by the CLI."""
    pytest.importorskip("mujoco")
    d = tmp_path_factory.mktemp("efference")
    log, cal = d / "cal.npz", d / "cal.json"
    for args in (
        [
            *("simulate", "--world", "robot", "-w", "n_beams=120", "--duration", "40"),
            "--seed",
            "3",
            "--out",
            str(log),
        ],
        ["calibrate", str(log), "--out", str(cal), "--kernel", "ou"],
    ):
        with pytest.raises(SystemExit) as exc:
            main(args)
        assert exc.value.code == 0
    return log, cal


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_calibration_file_keeps_the_efference_copy_model(robot_log: tuple[Path, Path]) -> None:
    from chronoception.perception import Calibration, ScanChangeCalibration

    log, cal_path = robot_log
    data = read_log(log)
    assert data.commands is not None and data.lidar is not None
    cal = Calibration.from_json(cal_path.read_text())
    assert isinstance(cal.scan_change, ScanChangeCalibration)
    assert cal.scan_change.geometry.n_beams == 120
    assert json.loads(cal.to_json()) == json.loads(cal_path.read_text())
    # a calibration without commands has no such key (its files are as before)
    plain = Calibration.from_kernel(cal.kernel, cal.mean, cal.n_sensors)
    assert "scan_change" not in plain.to_dict()


def test_api_default_with_commands_is_the_scan_change_model(
    robot_log: tuple[Path, Path],
) -> None:
    from chronoception.perception import (
        Calibration,
        estimate_elapsed_time,
        estimate_elapsed_time_from_scans,
        nearest_frames,
    )

    log, cal_path = robot_log
    cal = Calibration.from_json(cal_path.read_text())
    data = read_log(log)
    assert data.commands is not None and data.timestamps is not None
    idx = 200 + nearest_frames(201, 60)  # a 10 s window (20 Hz)
    tau = data.timestamps[idx[-1]] - data.timestamps[idx[0]]
    est = estimate_elapsed_time(data.frames[idx], cal, commands=data.commands[idx])
    ref = estimate_elapsed_time_from_scans(data.frames[idx], data.commands[idx], cal.scan_change)
    assert est.map == ref.map and est.interval95 == ref.interval95
    assert est.interval95[0] <= tau <= est.interval95[1]
    assert abs(est.map / tau - 1) < 0.1
    plain = Calibration.from_kernel(cal.kernel, cal.mean, cal.n_sensors)
    with pytest.raises(ValueError, match="no efference-copy model"):
        estimate_elapsed_time(data.frames[idx], plain, commands=data.commands[idx])
    with pytest.raises(ValueError, match="do not apply"):
        estimate_elapsed_time(data.frames[idx], cal, sensors=3, commands=data.commands[idx])
    # narrow=True is passed through to the scan-change model, and refused without commands
    nar = estimate_elapsed_time(data.frames[idx], cal, commands=data.commands[idx], narrow=True)
    ref = estimate_elapsed_time_from_scans(
        data.frames[idx], data.commands[idx], cal.scan_change, narrow=True
    )
    assert nar.map == ref.map and nar.interval95 == ref.interval95
    assert nar.inflation <= est.inflation  # narrowing never widens
    with pytest.raises(ValueError, match="'narrow' applies with 'commands' only"):
        estimate_elapsed_time(data.frames[idx], cal, narrow=True)
    with pytest.raises(TypeError, match="'narrow' must be True or False"):
        estimate_elapsed_time(data.frames[idx], cal, commands=data.commands[idx], narrow=1)  # type: ignore[arg-type]


def test_cli_estimate_uses_the_commands_by_default(
    robot_log: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, cal = robot_log
    test = tmp_path / "test.npz"
    code, _, _ = _run(
        [
            *("simulate", "--world", "robot", "-w", "n_beams=120", "--duration", "10"),
            "--seed",
            "11",
            "--out",
            str(test),
        ],
        capsys,
    )
    assert code == 0
    args = ["estimate", str(test), "--calibration", str(cal), "--frames", "60"]
    code, out, err = _run([*args, "--json"], capsys)
    assert code == 0 and err == ""
    est = json.loads(out)
    assert est["crb_sd"] is None and abs(est["map"] / 10.0 - 1) < 0.1
    code, out, _ = _run(args, capsys)
    assert code == 0 and "scan-change model with the robot's commands" in out
    assert "narrow" not in out
    # this calibration's held-out windows erred more than its posterior said (kappa >= 1):
    # --narrow changes nothing, and the text says so rather than "narrowed"
    assert min(json.loads(cal.read_text())["scan_change"]["kappa"]) >= 1
    code, narrow_out, _ = _run([*args, "--narrow"], capsys)
    assert code == 0 and "(--narrow: not narrowed, the calibration's held-out" in narrow_out
    assert "narrowed at home" not in narrow_out
    assert narrow_out.split("; scan-change")[0] == out.split("; scan-change")[0]
    code, out, _ = _run([*args, "--model", "gp"], capsys)
    assert code == 0 and "Cramer-Rao" in out
    code, _, err = _run([*args, "--model", "clock"], capsys)
    assert code == 2 and "--model must be" in err
    code, _, err = _run([*args, "--sensors", "3"], capsys)
    assert code == 2 and "--sensors applies to the gp model" in err
    # --narrow is the API's narrow=True (shown with a calibration whose held-out windows
    # erred a quarter as much as its posterior said: kappa 0.25, as if measured from enough
    # windows); the gp model has no such choice
    doc = json.loads(cal.read_text())
    doc["scan_change"]["kappa"] = [0.25] * len(doc["scan_change"]["kappa"])
    tight = tmp_path / "tight.json"
    tight.write_text(json.dumps(doc))
    args = ["estimate", str(test), "--calibration", str(tight), "--frames", "60", "--json"]
    code, out, err = _run(args, capsys)
    wide = json.loads(out)
    code, out, err = _run([*args, "--narrow"], capsys)
    assert code == 0 and err == ""
    narrowed = json.loads(out)
    assert narrowed["inflation"] < wide["inflation"] and narrowed["map"] == wide["map"]
    assert narrowed["interval95"][1] - narrowed["interval95"][0] < (
        wide["interval95"][1] - wide["interval95"][0]
    )
    from chronoception.perception import Calibration, estimate_elapsed_time, nearest_frames

    data = read_log(test)
    assert data.commands is not None and data.lidar is not None
    keep = nearest_frames(data.frames.shape[0], 60)
    api = estimate_elapsed_time(
        data.frames[keep],
        Calibration.from_json(tight.read_text()),
        commands=data.commands[keep],
        range_max=float(data.lidar[2]),
        narrow=True,
    )
    assert narrowed["interval95"] == list(api.interval95)
    code, out, _ = _run([*args[:-1], "--narrow"], capsys)
    assert code == 0 and "scan-change model with the robot's commands (narrowed at home)" in out
    # the text shows the narrowed estimate itself (the default's only decides the note)
    lo, hi = api.interval95
    assert f"elapsed time: {api.map:.4g} s (MAP)" in out and f"[{lo:.4g}, {hi:.4g}] s" in out
    code, _, err = _run([*args, "--narrow", "--model", "gp"], capsys)
    assert code == 2 and "--narrow applies to the scan-change model only" in err
    assert err.count("\n") == 1


def test_cli_estimate_says_when_the_robot_moved_unlike_its_calibration(
    robot_log: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, cal = robot_log  # a wandering robot (0.6 m/s)
    turning = tmp_path / "turn.npz"
    code, _, _ = _run(
        [
            *("simulate", "--world", "robot", "-w", "n_beams=120", "-w", "robot_behaviour=turn"),
            *("-w", "robot_turn_rate_rad_s=0.6", "--duration", "10", "--seed", "12"),
            *("--out", str(turning)),
        ],
        capsys,
    )
    assert code == 0
    args = ["estimate", str(turning), "--calibration", str(cal), "--frames", "60"]
    code, out, err = _run(args, capsys)
    assert code == 0 and "elapsed time:" in out
    assert err.count("\n") == 1 and "moved unlike anything in the calibration log" in err
    code, out, _ = _run([*args, "--json"], capsys)
    assert json.loads(out)["outside_calibration"] is True

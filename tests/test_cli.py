"""The command line: round trips and one-line errors with exit code 2, no partial output."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from chronoception.cli import main


def run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("cli")
    main_args = [
        "simulate",
        "--duration",
        "120",
        "--sensors",
        "6",
        "--seed",
        "0",
        "--out",
        str(d / "cal.csv"),
    ]
    with pytest.raises(SystemExit) as exc:
        main(main_args)
    assert exc.value.code == 0
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", str(d / "cal.csv"), "--out", str(d / "cal.json")])
    assert exc.value.code == 0
    return d


def test_round_trip_estimate(calibrated: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = calibrated
    code, _, _ = run(
        [
            "simulate",
            "--duration",
            "6",
            "--sensors",
            "6",
            "--seed",
            "3",
            "--out",
            str(d / "iv.parquet"),
        ],
        capsys,
    )
    assert code == 0
    code, out, err = run(
        [
            "estimate",
            str(d / "iv.parquet"),
            "--calibration",
            str(d / "cal.json"),
            "--frames",
            "60",
            "--json",
        ],
        capsys,
    )
    assert code == 0, err
    est = json.loads(out)
    for key in ("map", "mean", "sd", "interval95", "grid", "posterior", "sensors", "crb_sd"):
        assert key in est
    assert 3.0 < est["map"] < 12.0
    assert len(est["grid"]) == len(est["posterior"])
    code, out, _ = run(
        ["estimate", str(d / "iv.parquet"), "--calibration", str(d / "cal.json")], capsys
    )
    assert code == 0 and "elapsed time" in out


def test_calibration_json_is_readable(calibrated: Path) -> None:
    data = json.loads((calibrated / "cal.json").read_text())
    assert data["format"] == "chronoception.calibration/1"
    assert data["n_sensors"] == 6
    assert 0.4 < np.median(data["kernel"]["rates"][0]) < 1.0
    assert data["acf_check"]["lags_s"]


def test_calibrate_auto_kernel_reports_choice(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "two.npz"
    code, _, _ = run(
        [
            "simulate",
            "--duration",
            "150",
            "--sensors",
            "4",
            "--seed",
            "1",
            "--kernel",
            "ou2:rates=0.2/4,scales=1/0.7,noise=0.1",
            "--out",
            str(log),
        ],
        capsys,
    )
    assert code == 0
    code, out, err = run(
        ["calibrate", str(log), "--out", str(tmp_path / "c.json"), "--kernel", "auto"], capsys
    )
    assert code == 0, err
    assert "ou2" in out and "autocorrelation" in out
    assert json.loads((tmp_path / "c.json").read_text())["kernel"]["family"] == "ou2"


@pytest.mark.parametrize(
    ("content", "suffix", "needle"),
    [
        ("t,a\n", ".csv", "no data rows"),
        ("t,a\n0,1\n", ".csv", "frames"),
        ("t,a\n0,1\n1,x\n", ".csv", "not a number"),
        ("t,a\n0,nan\n1,nan\n2,nan\n", ".csv", "NaN"),
        ("hello", ".txt", "unsupported log format"),
        ("garbage\x00\x01", ".npz", ""),
    ],
)
def test_bad_logs_fail_cleanly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, suffix: str, needle: str
) -> None:
    log = tmp_path / f"bad{suffix}"
    log.write_text(content)
    out_file = tmp_path / "cal.json"
    code, _, err = run(["calibrate", str(log), "--out", str(out_file)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("chronoception: error:"), err
    assert needle.lower() in lines[0].lower()
    assert not out_file.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [log.name]


def test_estimate_errors(
    calibrated: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = calibrated
    other = tmp_path / "other.npz"
    np.savez(other, frames=np.random.default_rng(0).standard_normal((50, 3)))
    cases = [
        (["estimate", str(other), "--calibration", str(d / "cal.json")], "sensors"),
        (
            ["estimate", str(d / "cal.csv"), "--calibration", str(tmp_path / "missing.json")],
            "calibration",
        ),
        (["estimate", str(d / "cal.csv"), "--calibration", str(d / "cal.csv")], "json"),
        (
            ["estimate", str(d / "cal.csv"), "--calibration", str(d / "cal.json"), "--frames", "2"],
            "--frames",
        ),
        (
            [
                "estimate",
                str(d / "cal.csv"),
                "--calibration",
                str(d / "cal.json"),
                "--prior",
                "cauchy",
            ],
            "prior",
        ),
        (
            [
                "estimate",
                str(d / "cal.csv"),
                "--calibration",
                str(d / "cal.json"),
                "--sensors",
                "0",
            ],
            "--sensors",
        ),
    ]
    for args, needle in cases:
        code, _, err = run(args, capsys)
        assert code == 2, (args, err)
        assert len(err.strip().splitlines()) == 1 and needle.lower() in err.lower(), (args, err)


def test_simulate_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = [
        ["--duration", "0"],
        ["--rate-hz", "-1"],
        ["--sensors", "0"],
        ["--kernel", "rate=-1"],
        ["--kernel", "rate=abc"],
        ["--world", "moon"],
    ]
    for extra in cases:
        out = tmp_path / "x.csv"
        code, _, err = run(["simulate", "--out", str(out), *extra], capsys)
        assert code == 2, (extra, err)
        assert len(err.strip().splitlines()) == 1, err
        assert not out.exists()


def test_usage_error_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, _ = run(["estimate"], capsys)
    assert code == 2


def test_installed_entry_point_has_no_traceback(tmp_path: Path) -> None:
    """The real console script, as a user runs it."""
    exe = Path(sys.executable).with_name("chronoception")
    res = subprocess.run(
        [str(exe), "calibrate", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o.json")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_robot_world_to_ros_bag_and_back(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """simulate --world robot --out run.mcap writes a ROS 2 bag; calibrate/estimate read it."""
    from chronoception.io import read_log

    code, out, err = run(
        [
            "simulate",
            "--world",
            "robot",
            "--duration",
            "30",
            "--sensors",
            "24",
            "--seed",
            "1",
            "--out",
            str(tmp_path / "run.mcap"),
        ],
        capsys,
    )
    assert code == 0, err
    bag = tmp_path / "run"
    assert (bag / "metadata.yaml").exists() and (bag / "run.mcap").exists()
    log = read_log(bag)
    assert log.frames.shape == (601, 24) and log.timestamps is not None
    code, out, err = run(
        [
            "calibrate",
            str(bag),
            "--out",
            str(tmp_path / "c.json"),
            "--kernel",
            "ou",
            "--topic",
            "/scan",
        ],
        capsys,
    )
    assert code == 0, err
    code, out, err = run(
        [
            "estimate",
            str(bag / "run.mcap"),
            "--calibration",
            str(tmp_path / "c.json"),
            "--frames",
            "60",
            "--json",
        ],
        capsys,
    )
    assert code == 0, err
    assert json.loads(out)["map"] > 0
    code, _, err = run(
        ["calibrate", str(bag), "--out", str(tmp_path / "d.json"), "--topic", "/other"], capsys
    )
    assert code == 2 and "/other" in err and not (tmp_path / "d.json").exists()


def test_simulate_help_states_the_robot_worlds_own_defaults() -> None:
    import typing

    from chronoception import cli
    from chronoception.worlds import RobotWorldConfig

    hints = typing.get_type_hints(cli.simulate, include_extras=True)
    defaults = RobotWorldConfig()
    for option, attribute in (
        ("robot_speed", "robot_speed_m_s"),
        ("obstacle_speed", "obstacle_speed_m_s"),
        ("moving_obstacles", "n_moving_obstacles"),
    ):
        help_text = hints[option].__metadata__[0].help
        assert f"[default: {getattr(defaults, attribute):g}]" in help_text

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
        "-w",
        "n_sensors=6",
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
            "--world-option",
            "n_sensors=6",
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
            "-w",
            "n_sensors=4",
            "--seed",
            "1",
            "-w",
            "kernel_spec=ou2:rates=0.2/4,scales=1/0.7,noise=0.1",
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
        # an empty bag option on a CSV log is named too (the message began ': for ROS 2')
        (
            ["estimate", str(d / "cal.csv"), "--calibration", str(d / "cal.json"), "--topic", ""],
            "error: --topic: for ROS 2 bags only",
        ),
        (
            [
                "estimate",
                str(d / "cal.csv"),
                "--calibration",
                str(d / "cal.json"),
                "--command-topic",
                "",
            ],
            "error: --command-topic: for ROS 2 bags only",
        ),
    ]
    for args, needle in cases:
        code, _, err = run(args, capsys)
        assert code == 2, (args, err)
        assert len(err.strip().splitlines()) == 1 and needle.lower() in err.lower(), (args, err)


def test_simulate_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = [
        (["--duration", "0"], "--duration"),
        (["-w", "rate_hz=-1"], "rate_hz must be > 0"),
        (["-w", "n_sensors=0"], "n_sensors must be >= 1"),
        (["-w", "n_sensors=1.5"], "n_sensors must be an integer"),
        (["-w", "kernel_spec=rate=-1"], "kernel"),
        (["-w", "kernel_spec=rate=abc"], "rate must be a number"),
        (["-w", "speed=2"], "unknown option 'speed' of world 'ou'"),
        (["-w", "sensor_step=16"], "sensor_step must be in [1, 15]"),
        (
            ["--world", "robot", "-w", "n_beam=5"],
            "'n_beam' of world 'robot' (did you mean 'n_beams'?)",
        ),
        (["--world", "robot", "-w", "miss=zero"], "choose one of: max, nan"),
        (["--world", "moon"], "unknown world 'moon'; choose one of: ou, robot"),
        (["--duration", "1e12"], "out of memory: Unable to allocate"),  # was a traceback
    ]
    for extra, message in cases:
        out = tmp_path / "x.csv"
        code, _, err = run(["simulate", "--out", str(out), *extra], capsys)
        assert code == 2, (extra, err)
        assert len(err.strip().splitlines()) == 1 and message in err, (extra, err)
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
            "-w",
            "n_beams=24",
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


def test_simulate_takes_worlds_and_defaults_from_the_registry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import typing

    from chronoception.worlds import WORLDS, OUWorldConfig, RobotWorldConfig
    from chronoception.worlds.cli import simulate_command

    hints = typing.get_type_hints(simulate_command, include_extras=True)
    help_text = hints["world"].__metadata__[0].help
    assert all(name in help_text for name in WORLDS.names())
    for world, n in (("ou", OUWorldConfig().n_sensors), ("robot", RobotWorldConfig().n_beams)):
        out = tmp_path / f"{world}.npz"
        code, text, err = run(
            ["simulate", "--world", world, "--duration", "0.1", "--out", str(out)], capsys
        )
        assert code == 0, err
        assert f"3 frames x {n} sensors" in text
    # the generic sensor subset: every 15th of the 365 beams
    code, text, _ = run(
        [
            "simulate",
            "--world",
            "Robot",
            "-w",
            "sensor_step=15",
            "--duration",
            "0.1",
            "--out",
            str(tmp_path / "sub.npz"),
        ],
        capsys,
    )
    assert code == 0 and "x 25 sensors" in text and "(robot world" in text


# ----------------------------------------------------------------------------- sharp edges
def warning_lines(err: str) -> list[str]:
    lines = err.strip().splitlines()
    assert all(line.startswith("chronoception: warning: ") for line in lines), err
    assert "Traceback" not in err and "warnings.warn" not in err and "UserWarning" not in err
    return lines


def test_uneven_frames_warn_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Keyframe logs: calibrate warns once, the calibration keeps it, estimate says it again
    (for the calibration, and for the timestamps of the file it is given)."""
    from chronoception.io import write_log
    from chronoception.perception import OUKernel
    from chronoception.worlds import sample_ou_frames

    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.4, 3.0, 400))
    y = sample_ou_frames(OUKernel(rate=0.1, noise=0.2), t, 4, seed=rng)
    write_log(tmp_path / "keyframes.csv", y, t)
    code, out, err = run(
        ["calibrate", str(tmp_path / "keyframes.csv"), "--out", str(tmp_path / "c.json")], capsys
    )
    assert code == 0, err
    (line,) = warning_lines(err)
    assert "the calibration log's frames are not evenly spaced in time" in line
    assert "assumes frames evenly spaced over the interval" in line
    assert json.loads((tmp_path / "c.json").read_text())["frame_spacing"]["even"] is False
    # the autocorrelation check names each lag once (frames ~1.7 s apart)
    acf = next(x for x in out.splitlines() if "autocorrelation check" in x)
    lags = acf.split(" at ")[1].split(" s:")[0].split(", ")
    assert len(lags) == len(set(lags)), acf
    code, out, err = run(
        [
            "estimate",
            str(tmp_path / "keyframes.csv"),
            "--calibration",
            str(tmp_path / "c.json"),
            "--frames",
            "8",
        ],
        capsys,
    )
    assert code == 0 and "elapsed time" in out, err
    lines = warning_lines(err)
    assert sum("the calibration log's frames" in x for x in lines) == 1
    assert sum(f"the frames of {tmp_path / 'keyframes.csv'}" in x for x in lines) == 1


def test_even_log_gives_no_warning(calibrated: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(
        ["estimate", str(calibrated / "cal.csv"), "--calibration", str(calibrated / "cal.json")],
        capsys,
    )
    assert code == 0 and "warning" not in err, err


def test_errors_name_the_file(
    calibrated: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    short = tmp_path / "short.csv"
    short.write_text("t,a,b\n" + "".join(f"{k},{k % 3},{k % 2}\n" for k in range(5)))
    code, _, err = run(["calibrate", str(short), "--out", str(tmp_path / "o.json")], capsys)
    assert code == 2 and err.strip() == (
        f"chronoception: error: {short}: 'frames' needs at least 8 frames, got 5"
    )
    bad_cal = tmp_path / "bad.json"
    bad_cal.write_text('{"format": "something else"}')
    code, _, err = run(
        ["estimate", str(calibrated / "cal.csv"), "--calibration", str(bad_cal)], capsys
    )
    assert code == 2 and len(err.strip().splitlines()) == 1 and f"error: {bad_cal}: " in err
    other = tmp_path / "three.npz"
    np.savez(other, frames=np.ones((10, 3)))
    code, _, err = run(
        ["estimate", str(other), "--calibration", str(calibrated / "cal.json")], capsys
    )
    assert code == 2 and f"error: {other}: frames have 3 sensors" in err


def test_bag_sharp_edges(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two LaserScan topics name --topic; all-+inf ranges name --out-of-range; a truncated
    bag is read up to its last complete chunk with a one-line warning."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from chronoception.io import write_rosbag

    ts = get_typestore(Stores.ROS2_HUMBLE)
    scan_type = ts.types["sensor_msgs/msg/LaserScan"]

    def scan(k: int, ranges: list[float]) -> object:
        return scan_type(
            header=ts.types["std_msgs/msg/Header"](
                stamp=ts.types["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="l"
            ),
            angle_min=-1.0,
            angle_max=1.0,
            angle_increment=1.0,
            time_increment=0.0,
            scan_time=0.0,
            range_min=0.1,
            range_max=30.0,
            ranges=np.asarray(ranges, dtype=np.float32),
            intensities=np.zeros(0, dtype=np.float32),
        )

    two = tmp_path / "two"
    with Writer(two, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = [
            writer.add_connection(n, scan_type.__msgtype__, typestore=ts) for n in ("/a", "/b")
        ]
        for k in range(10):
            for conn in conns:
                writer.write(conn, k + 1, ts.serialize_cdr(scan(k, [1.0, 2.0, 3.0]), conn.msgtype))
    code, _, err = run(["calibrate", str(two), "--out", str(tmp_path / "o.json")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{two}: the bag has 2" in err and "--topic /a" in err

    blind = tmp_path / "blind"
    with Writer(blind, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/scan", scan_type.__msgtype__, typestore=ts)
        for k in range(10):
            writer.write(conn, k + 1, ts.serialize_cdr(scan(k, [np.inf] * 3), conn.msgtype))
    code, _, err = run(["calibrate", str(blind), "--out", str(tmp_path / "o.json")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "all 30 readings are +inf (no return within range)" in err
    assert "--out-of-range max" in err and "NaN" not in err
    code, _, err = run(
        ["calibrate", str(blind), "--out", str(tmp_path / "o.json"), "--out-of-range", "max"],
        capsys,
    )
    assert code == 2 and "constant data" in err and f"error: {blind}: " in err

    from chronoception.perception import Calibration, OUKernel
    from chronoception.worlds import sample_ou_frames

    t = np.arange(600) / 10.0
    frames = 10.0 + sample_ou_frames(OUKernel(rate=0.65, noise=0.2), t, 600, seed=0)
    bag = tmp_path / "run"
    write_rosbag(bag, frames, t)
    data = (bag / "run.mcap").read_bytes()
    (bag / "run.mcap").write_bytes(data[: len(data) * 17 // 20])  # inside the second chunk
    cal = Calibration.from_kernel(OUKernel(rate=0.65, noise=0.2), 10.0, 600)
    (tmp_path / "c.json").write_text(cal.to_json())
    code, out, err = run(
        ["estimate", str(bag), "--calibration", str(tmp_path / "c.json"), "--frames", "30"],
        capsys,
    )
    assert code == 0 and "elapsed time" in out, err
    (line,) = warning_lines(err)
    assert f"{bag}: run.mcap is truncated" in line and "of the 600 that metadata.yaml lists" in line

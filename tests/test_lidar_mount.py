"""A LIDAR off the base's centre (``lidar_mount``): the scan-change model speaks of the
base's motion, the scans see the LIDAR's; the two are related exactly (M^-1 T M)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chronoception.perception.scan_matching import BeamGeometry, to_base_motion
from chronoception.perception.scan_matching_kernels import _arc_into, _mounted_arc_into


@settings(max_examples=200, deadline=None)
@given(
    v=st.floats(-1.5, 1.5),
    w=st.floats(-2.0, 2.0),
    gap=st.floats(0.01, 1.0),
    mount=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi)),
)
def test_the_base_motion_is_recovered_from_the_lidars(
    v: float, w: float, gap: float, mount: tuple[float, float, float]
) -> None:
    base, lidar = np.empty(3), np.empty(3)
    _arc_into(v, w, gap, base)
    _mounted_arc_into(v, w, gap, mount, lidar)
    back, _ = to_base_motion(lidar[None, :], np.eye(3)[None], mount)
    np.testing.assert_allclose(back[0], base, rtol=0, atol=1e-12)
    assert lidar[2] == base[2]  # the same turn
    # a LIDAR at the centre facing forward moves as the base does, to the bit
    _mounted_arc_into(v, w, gap, (0.0, 0.0, 0.0), lidar)
    assert np.array_equal(lidar, base)


def test_the_information_follows_the_jacobian() -> None:
    rng = np.random.default_rng(0)
    mount = (0.12, -0.07, 2.1)
    motions = rng.normal(0.0, [0.05, 0.02, 0.3], (20, 3))
    a = rng.normal(size=(20, 3, 3))
    info = np.einsum("gij,gkj->gik", a, a) + 0.1 * np.eye(3)
    _, info_b = to_base_motion(motions, info, mount)
    h = 1e-6
    for g in range(motions.shape[0]):
        jac = np.empty((3, 3))
        for j in range(3):
            up, down = motions[g].copy(), motions[g].copy()
            up[j] += h
            down[j] -= h
            jac[:, j] = (
                to_base_motion(up[None], info[g : g + 1], mount)[0][0]
                - to_base_motion(down[None], info[g : g + 1], mount)[0][0]
            ) / (2 * h)
        # covariances map as J C J^T, so the information as J^-T H J^-1
        cov_b = jac @ np.linalg.inv(info[g]) @ jac.T
        np.testing.assert_allclose(np.linalg.inv(info_b[g]), cov_b, rtol=1e-6, atol=1e-12)
    # the default mount leaves the arrays as they are (the same objects)
    same = to_base_motion(motions, info, (0.0, 0.0, 0.0))
    assert same[0] is motions and same[1] is info


def test_bad_mounts_are_refused() -> None:
    for bad in ((0.1, 0.0), (0.0, math.nan, 0.0), (0.0, 0.0, 4.0), "front"):
        with pytest.raises(ValueError, match="mount"):
            BeamGeometry(-math.pi, 0.1, 10, 8.0, bad)  # type: ignore[arg-type]


def test_a_mounted_lidar_measures_the_bases_motion() -> None:
    """The same robot path seen by a LIDAR at the centre and by one off it and turned:
    with the mount given, the matched motions are the same base motions; without it,
    they are the LIDAR's (off by the mount)."""
    pytest.importorskip("mujoco")
    from chronoception.perception.scan_change import scan_features
    from chronoception.worlds import RobotWorld, RobotWorldConfig

    mount = (0.12, 0.06, 2.0)
    cfg = RobotWorldConfig(n_beams=180, n_moving_obstacles=0)
    centred, mounted = RobotWorld(cfg), RobotWorld(replace(cfg, lidar_mount=mount))
    runs = []
    for world in (centred, mounted):
        world.reset(3)
        _, frames, commands = world.advance_with_commands(20.0)
        runs.append((frames[::4], commands[::4]))  # gaps of 0.2 s
    angles = centred.beam_angles
    at_centre = BeamGeometry.from_angles(angles, range_max=cfg.range_max_m)
    given_mount = replace(at_centre, mount=mount)
    ref = scan_features(*runs[0], at_centre).motion
    seen = scan_features(*runs[1], given_mount).motion
    ignored = scan_features(*runs[1], at_centre).motion
    moving = np.abs(runs[0][1][:-1, 0]) > 0.1
    assert moving.sum() > 50
    err = np.abs(seen - ref)[moving]
    assert np.median(err[:, :2]) < 0.003 and np.median(err[:, 2]) < 0.003  # m, rad
    off = np.abs(ignored - ref)[moving]
    assert np.median(off[:, :2]) > 10 * np.median(err[:, :2])


def test_cli_calibrate_takes_the_mount(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mujoco")
    import json

    from chronoception.cli import main
    from chronoception.perception import Calibration

    log = tmp_path / "run.npz"
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--world", "robot", "-w", "n_beams=60", "--duration", "30",
              "--seed", "1", "--out", str(log)])  # fmt: skip
    assert exc.value.code == 0
    out = tmp_path / "cal.json"
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", str(log), "--out", str(out), "--kernel", "ou",
              "--lidar-mount", "0.1,-0.05,3.1"])  # fmt: skip
    assert exc.value.code == 0
    cal = Calibration.from_json(out.read_text())
    assert cal.scan_change is not None
    assert cal.scan_change.geometry.mount == (0.1, -0.05, 3.1)
    assert json.loads(out.read_text())["scan_change"]["geometry"]["mount"] == [0.1, -0.05, 3.1]
    capsys.readouterr()
    for bad in ("0.1,0", "a,b,c", "0,0,4"):
        with pytest.raises(SystemExit) as exc:
            main(["calibrate", str(log), "--out", str(tmp_path / "x.json"), "--lidar-mount", bad])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--lidar-mount" in err[0]
        assert not (tmp_path / "x.json").exists()


def test_api_mount_needs_the_scan_change_model() -> None:
    from chronoception.perception import calibrate

    frames = np.random.default_rng(0).normal(size=(200, 4))
    with pytest.raises(ValueError, match="lidar_mount"):
        calibrate(frames, np.arange(200) / 20.0, lidar_mount=(0.1, 0.0, 0.0))


def test_a_bag_says_where_its_lidar_sits(tmp_path: Path) -> None:
    """write_rosbag(lidar_mount=) writes /tf_static; read_rosbag composes the chain from
    the scans' frame to base_link; none, or a tilted LIDAR, is None."""
    pytest.importorskip("rosbags")
    from chronoception.io import read_rosbag, write_rosbag

    frames = np.random.default_rng(0).uniform(0.5, 5.0, (12, 8))
    t = np.arange(12) / 10.0 + 3.0
    for storage in ("mcap", "sqlite3"):
        bag = tmp_path / f"mounted-{storage}"
        write_rosbag(bag, frames, t, storage=storage, lidar_mount=(0.12, -0.03, 2.5))  # type: ignore[arg-type]
        assert read_rosbag(bag).lidar_mount == pytest.approx((0.12, -0.03, 2.5), abs=1e-12)
    write_rosbag(tmp_path / "plain", frames, t)
    assert read_rosbag(tmp_path / "plain").lidar_mount is None
    with pytest.raises(ValueError, match="base_frame and frame_id"):
        write_rosbag(tmp_path / "x", frames, t, frame_id="base_link", lidar_mount=(0, 0, 0))
    with pytest.raises(ValueError, match="lidar_mount"):
        write_rosbag(tmp_path / "y", frames, t, lidar_mount=(0.0, 0.0, 4.0))
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_a_chain_of_static_transforms_is_composed(tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from chronoception.io import read_rosbag
    from chronoception.io.rosbag.reading import _rotation

    ts = get_typestore(Stores.ROS2_HUMBLE)
    msg = ts.types
    header = msg["std_msgs/msg/Header"]
    stamp = msg["builtin_interfaces/msg/Time"](sec=1, nanosec=0)

    def transform(parent: str, child: str, xyz: tuple[float, ...], q: tuple[float, ...]) -> Any:
        return msg["geometry_msgs/msg/TransformStamped"](
            header=header(stamp=stamp, frame_id=parent),
            child_frame_id=child,
            transform=msg["geometry_msgs/msg/Transform"](
                translation=msg["geometry_msgs/msg/Vector3"](*xyz),
                rotation=msg["geometry_msgs/msg/Quaternion"](*q),
            ),
        )

    def bag(name: str, chain: list[Any]) -> Path:
        path = tmp_path / name
        with Writer(path, version=8) as writer:
            scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
            tf = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
            writer.write(
                tf,
                10**9,
                ts.serialize_cdr(msg["tf2_msgs/msg/TFMessage"](chain), "tf2_msgs/msg/TFMessage"),
            )
            for k in range(4):
                laser = msg["sensor_msgs/msg/LaserScan"](
                    header=header(stamp=msg["builtin_interfaces/msg/Time"](sec=1 + k, nanosec=0), frame_id="laser"),
                    angle_min=-1.0, angle_max=1.0, angle_increment=0.5, time_increment=0.0,
                    scan_time=0.0, range_min=0.1, range_max=10.0,
                    ranges=np.full(5, 2.0, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32),
                )  # fmt: skip
                writer.write(
                    scan, (1 + k) * 10**9, ts.serialize_cdr(laser, "sensor_msgs/msg/LaserScan")
                )
        return path

    half = math.sqrt(0.5)
    # base_link -> plate (0.2 forward, turned 90 deg) -> laser (0.1 along the plate's x, up 0.3)
    chain = [
        transform("base_link", "plate", (0.2, 0.0, 0.1), (0.0, 0.0, half, half)),
        transform("plate", "laser", (0.1, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)),
    ]
    got = read_rosbag(bag("chain", chain)).lidar_mount
    assert got == pytest.approx((0.2, 0.1, math.pi / 2), abs=1e-12)
    # an upside-down LIDAR (rolled by pi) is not modelled: None
    flipped = [transform("base_link", "laser", (0.1, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0))]
    assert read_rosbag(bag("flipped", flipped)).lidar_mount is None
    # a chain that never reaches the base: None
    lost = [transform("odom", "laser", (0.1, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0))]
    assert read_rosbag(bag("lost", lost)).lidar_mount is None
    np.testing.assert_allclose(_rotation(0, 0, half, half) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


@pytest.mark.parametrize(("written", "read"), [("run.mcap", "run"), ("run.npz", "run.npz")])
def test_cli_calibrate_reads_the_mount_from_the_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], written: str, read: str
) -> None:
    pytest.importorskip("mujoco")
    if written.endswith(".mcap"):
        pytest.importorskip("rosbags")
    from chronoception.cli import main
    from chronoception.perception import Calibration

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--world", "robot", "-w", "n_beams=60", "-w",
              "lidar_mount=0.1,0.05,1.5", "--duration", "30", "--seed", "2",
              "--out", str(tmp_path / written)])  # fmt: skip
    assert exc.value.code == 0
    out = tmp_path / "cal.json"
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", str(tmp_path / read), "--out", str(out), "--kernel", "ou"])
    assert exc.value.code == 0
    cal = Calibration.from_json(out.read_text())
    assert cal.scan_change is not None
    assert cal.scan_change.geometry.mount == pytest.approx((0.1, 0.05, 1.5), abs=1e-12)


def test_one_check_of_a_mount_everywhere() -> None:
    from chronoception.io.logs import SensorLog
    from chronoception.lidar_mount import as_lidar_mount

    assert as_lidar_mount([np.float64(0.1), np.int64(0), 1]) == (0.1, 0.0, 1.0)
    for bad in ((0.1, 0.0), (True, 0.0, 0.0), ("0", 0, 0), (0, 0, math.nan), 5, None):
        with pytest.raises(ValueError, match="'lidar_mount' must be"):
            as_lidar_mount(bad)
    # the same words from the log, the beams and the world
    with pytest.raises(ValueError, match="'lidar_mount' must be"):
        SensorLog(np.zeros((2, 3)), None, ("a", "b", "c"), lidar_mount=(0, 0, 9))
    with pytest.raises(ValueError, match="'mount' must be"):
        BeamGeometry(-math.pi, 0.1, 10, 8.0, (0, 0, 9))  # type: ignore[arg-type]


def test_an_npz_log_keeps_the_mount(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from chronoception.cli import main
    from chronoception.io.logs import LogError, read_log, write_log

    frames = np.arange(12.0).reshape(4, 3)
    write_log(tmp_path / "a.npz", frames, lidar=(-1.0, 1.0, 8.0), lidar_mount=(0.2, -0.1, 3.0))
    log = read_log(tmp_path / "a.npz")
    assert log.lidar_mount == (0.2, -0.1, 3.0) and log.lidar == (-1.0, 1.0, 8.0)
    write_log(tmp_path / "b.npz", frames)
    assert read_log(tmp_path / "b.npz").lidar_mount is None
    for ext in (".csv", ".parquet"):
        with pytest.raises(ValueError, match=r"do not keep the LIDAR's mount \(lidar_mount=\)"):
            write_log(tmp_path / f"c{ext}", frames, lidar_mount=(0.2, 0.0, 0.0))
        assert not (tmp_path / f"c{ext}").exists()
    np.savez(tmp_path / "d.npz", frames=frames, lidar_mount=np.zeros(2))
    with pytest.raises(LogError, match=r"array 'lidar_mount' has shape \(2,\); expected \[3\]"):
        read_log(tmp_path / "d.npz")
    np.savez(tmp_path / "e.npz", frames=frames, lidar_mount=np.array([0.0, 0.0, 7.0]))
    with pytest.raises(LogError, match="'lidar_mount' must be"):
        read_log(tmp_path / "e.npz")
    # a CSV log cannot keep it, so simulate says what to pass to calibrate
    pytest.importorskip("mujoco")
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--world", "robot", "-w", "n_beams=20", "-w",
              "lidar_mount=0.1,0.05,1.5", "--duration", "2", "--seed", "2",
              "--out", str(tmp_path / "run.csv")])  # fmt: skip
    assert exc.value.code == 0
    assert "calibrate --lidar-mount): 0.1,0.05,1.5" in capsys.readouterr().out

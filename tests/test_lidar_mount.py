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


def _transform(parent: str, child: str, xyz: tuple[float, ...], q: tuple[float, ...]) -> Any:
    """A ``geometry_msgs/msg/TransformStamped``: ``child`` in ``parent``, ``q`` (x, y, z, w)."""
    from rosbags.typesys import Stores, get_typestore

    msg = get_typestore(Stores.ROS2_HUMBLE).types
    return msg["geometry_msgs/msg/TransformStamped"](
        header=msg["std_msgs/msg/Header"](
            stamp=msg["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id=parent
        ),
        child_frame_id=child,
        transform=msg["geometry_msgs/msg/Transform"](
            translation=msg["geometry_msgs/msg/Vector3"](*xyz),
            rotation=msg["geometry_msgs/msg/Quaternion"](*q),
        ),
    )


def _tf_bag(
    path: Path,
    chain: list[Any],
    ranges: np.ndarray | None = None,
    angles: tuple[float, float] = (-1.0, 1.0),
    range_max: float = 10.0,
    commands: np.ndarray | None = None,
    storage: str = "sqlite3",
) -> Path:
    """A bag built with rosbags itself: ``chain`` on /tf_static, and scans [N, M] of
    frame ``laser`` (by default four of five beams at 2 m) 1 s apart from 1 s, their
    beams from ``angles[0]`` to ``angles[1]``; with ``commands`` [N, 2], one Twist on
    /cmd_vel at each scan's stamp (as write_rosbag writes them); ``storage`` "sqlite3"
    or "mcap"."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    msg = ts.types
    scans = np.full((4, 5), 2.0, dtype=np.float32) if ranges is None else ranges
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as writer:
        scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        tf = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        writer.write(
            tf,
            10**9,
            ts.serialize_cdr(msg["tf2_msgs/msg/TFMessage"](chain), "tf2_msgs/msg/TFMessage"),
        )
        twist = None
        if commands is not None:
            twist = writer.add_connection("/cmd_vel", "geometry_msgs/msg/Twist", typestore=ts)
        vector = msg["geometry_msgs/msg/Vector3"]
        step = (angles[1] - angles[0]) / (scans.shape[1] - 1)
        for k, row in enumerate(scans):
            ns = (1 + k) * 10**9
            if twist is not None and commands is not None:
                command = msg["geometry_msgs/msg/Twist"](
                    linear=vector(float(commands[k, 0]), 0.0, 0.0),
                    angular=vector(0.0, 0.0, float(commands[k, 1])),
                )
                writer.write(twist, ns, ts.serialize_cdr(command, "geometry_msgs/msg/Twist"))
            laser = msg["sensor_msgs/msg/LaserScan"](
                header=msg["std_msgs/msg/Header"](
                    stamp=msg["builtin_interfaces/msg/Time"](sec=1 + k, nanosec=0),
                    frame_id="laser",
                ),
                angle_min=angles[0], angle_max=angles[1], angle_increment=step,
                time_increment=0.0, scan_time=0.0, range_min=0.0, range_max=range_max,
                ranges=np.ascontiguousarray(row, dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32),
            )  # fmt: skip
            writer.write(scan, ns, ts.serialize_cdr(laser, "sensor_msgs/msg/LaserScan"))
    return path


def _quaternion_product(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, ...]:
    """The Hamilton product ``a b`` of two quaternions (x, y, z, w): rotate by b, then a."""
    (ax, ay, az, aw), (bx, by, bz, bw) = a, b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def _yaw(psi: float) -> tuple[float, ...]:
    return (0.0, 0.0, math.sin(0.5 * psi), math.cos(0.5 * psi))


def _roll(phi: float) -> tuple[float, ...]:
    return (math.sin(0.5 * phi), 0.0, 0.0, math.cos(0.5 * phi))


ROLL_PI = (1.0, 0.0, 0.0, 0.0)  # upside down: z down, y to the right


def test_a_chain_of_static_transforms_is_composed(tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    from chronoception.io import read_rosbag
    from chronoception.io.rosbag.mount import _rotation

    half = math.sqrt(0.5)
    # base_link -> plate (0.2 forward, turned 90 deg) -> laser (0.1 along the plate's x, up 0.3)
    chain = [
        _transform("base_link", "plate", (0.2, 0.0, 0.1), (0.0, 0.0, half, half)),
        _transform("plate", "laser", (0.1, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)),
    ]
    got = read_rosbag(_tf_bag(tmp_path / "chain", chain)).lidar_mount
    assert got == pytest.approx((0.2, 0.1, math.pi / 2), abs=1e-12)
    # upside down (rolled by pi): its mount, and its scans mirrored (see below)
    flipped = [_transform("base_link", "laser", (0.1, 0.0, 0.3), ROLL_PI)]
    got = read_rosbag(_tf_bag(tmp_path / "flipped", flipped)).lidar_mount
    assert got == pytest.approx((0.1, 0.0, 0.0), abs=1e-12)
    # tilted by 45 degrees, or by 135 (45 from upside down): not modelled, None
    for degrees in (45, -45, 135, -135):
        tilted = [_transform("base_link", "laser", (0.1, 0.0, 0.3), _roll(math.radians(degrees)))]
        assert read_rosbag(_tf_bag(tmp_path / f"tilt{degrees}", tilted)).lidar_mount is None
    # a chain that never reaches the base: None
    lost = [_transform("odom", "laser", (0.1, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0))]
    assert read_rosbag(_tf_bag(tmp_path / "lost", lost)).lidar_mount is None
    np.testing.assert_allclose(_rotation(0, 0, half, half) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_the_mount_is_found_from_the_scans_as_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first scan's frame_id, which the mount's chain starts from, is the one the
    scans were read with: every LaserScan is decoded once."""
    pytest.importorskip("rosbags")
    from chronoception.io import read_rosbag
    from chronoception.io.rosbag import reading
    from chronoception.io.rosbag.messages import LASER_SCAN

    decoded: list[str] = []
    decode = reading._decode

    def counted(typestore: Any, raw: bytes, msgtype: str, *rest: Any) -> Any:
        decoded.append(msgtype)
        return decode(typestore, raw, msgtype, *rest)

    monkeypatch.setattr(reading, "_decode", counted)
    chain = [_transform("base_link", "laser", (0.1, 0.0, 0.3), _yaw(0.5))]
    log = read_rosbag(_tf_bag(tmp_path / "once", chain))
    assert log.lidar_mount == pytest.approx((0.1, 0.0, 0.5), abs=1e-12)
    assert decoded.count(LASER_SCAN) == log.frames.shape[0] == 4


def test_no_mirror_without_a_mount(tmp_path: Path) -> None:
    """An upside-down LIDAR's scans are mirrored only with its mount: not when its
    angles are not finite (which way they turn is not known: no mount either), nor when
    a cut-off .mcap is salvaged (its tf is not read)."""
    pytest.importorskip("rosbags")
    pytest.importorskip("mcap")
    from chronoception.io import read_rosbag
    from chronoception.io.rosbag import TruncatedBagWarning

    flipped = [_transform("base_link", "laser", (0.1, 0.0, 0.3), ROLL_PI)]
    ranges = (1.0 + np.arange(20, dtype=np.float32) / 8).reshape(4, 5)
    log = read_rosbag(_tf_bag(tmp_path / "nan", flipped, ranges, (math.nan, math.nan)))
    assert log.lidar_mount is None and log.lidar is None
    assert np.array_equal(log.frames, ranges)
    # the same with finite angles: mirrored, and its mount
    log = read_rosbag(_tf_bag(tmp_path / "whole", flipped, ranges, (-1.0, 0.5), storage="mcap"))
    assert np.array_equal(log.frames, ranges[:, ::-1]) and log.lidar == (-0.5, 1.0, 10.0)
    assert log.lidar_mount == pytest.approx((0.1, 0.0, 0.0), abs=1e-12)
    storage_file = tmp_path / "whole" / "whole.mcap"
    storage_file.write_bytes(storage_file.read_bytes()[:-8])  # its closing magic cut off
    with pytest.warns(TruncatedBagWarning, match="0 of the 4 that metadata.yaml lists"):
        log = read_rosbag(tmp_path / "whole")
    assert log.lidar_mount is None and log.lidar == (-1.0, 0.5, 10.0)  # as recorded
    assert np.array_equal(log.frames, ranges)


def _rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


RX_PI = np.diag([1.0, -1.0, -1.0])


@settings(max_examples=200, deadline=None)
@given(psi=st.floats(-math.pi, math.pi), a=st.floats(-2 * math.pi, 2 * math.pi))
def test_an_upside_down_lidar_sees_the_mirror_image(psi: float, a: float) -> None:
    """With R = Rz(psi) Rx(pi), the beam at the LIDAR's angle a points at the base's
    psi - a; _floor_mount gives yaw psi and says upside down; so does the quaternion."""
    from chronoception.io.rosbag.mount import _floor_mount, _rotation

    rotation = _rz(psi) @ RX_PI
    beam = rotation @ [math.cos(a), math.sin(a), 0.0]
    np.testing.assert_allclose(beam, [math.cos(psi - a), math.sin(psi - a), 0.0], atol=1e-12)
    got = _floor_mount(rotation, np.array([0.1, -0.2, 0.3]))
    assert got is not None
    mount, upside_down = got
    assert upside_down and mount[:2] == (0.1, -0.2)
    assert math.cos(mount[2] - psi) == pytest.approx(1.0, abs=1e-12)
    q = _quaternion_product(_yaw(psi), ROLL_PI)
    np.testing.assert_allclose(_rotation(*q), rotation, atol=1e-12)


def test_every_flip_is_a_yaw_and_a_roll_by_pi() -> None:
    """A rotation by pi about any axis in the floor (z down) is Rz(psi) Rx(pi), with psi
    read off its first column as upright; within about 25 degrees of upright or upside
    down the mount is read, beyond both it is None."""
    from chronoception.io.rosbag.mount import _floor_mount, _rotation

    zero = np.zeros(3)
    for b in np.linspace(-math.pi, math.pi, 17):
        # pi about (cos b, sin b, 0): the quaternion (cos b, sin b, 0, 0)
        rotation = _rotation(math.cos(b), math.sin(b), 0.0, 0.0)
        np.testing.assert_allclose(rotation, _rz(2 * b) @ RX_PI, atol=1e-12)
        got = _floor_mount(rotation, zero)
        assert got is not None and got[1]
        assert math.cos(got[0][2] - 2 * b) == pytest.approx(1.0, abs=1e-12)
    pitched = _floor_mount(_rotation(0.0, 1.0, 0.0, 0.0), zero)  # a pitch of pi: yaw pi
    assert pitched is not None and pitched[1] and abs(pitched[0][2]) == pytest.approx(math.pi)
    for degrees, expected in [
        (0, False),
        (25, False),
        (26, None),
        (45, None),
        (90, None),
        (135, None),
        (154, None),
        (155, True),
        (180, True),
    ]:
        for sign in (1, -1):
            got = _floor_mount(_rotation(*_roll(sign * math.radians(degrees))), zero)
            assert (None if got is None else got[1]) is expected, degrees
            if got is not None:
                # tilted a little about x, the yaw stays 0 (upright) or 0 (upside down)
                assert got[0][2] == pytest.approx(0.0, abs=1e-12)


def _upside_down_scans(
    frames: np.ndarray, angles: np.ndarray, psi: float, laser_angles: np.ndarray
) -> np.ndarray:
    """What a LIDAR upside down (Rz(psi) Rx(pi) on the base) records at ``laser_angles``
    (its own, [M]) where an upright one at yaw psi recorded ``frames`` [N, M] at
    ``angles`` (evenly spaced over the full circle): each of its beams is the upright
    beam pointing the same way on the base, found by the geometry, not by the mirror."""
    step = angles[1] - angles[0]
    index = np.empty(angles.size, dtype=np.int64)
    for j, b in enumerate(laser_angles):
        d = _rz(psi) @ RX_PI @ [math.cos(b), math.sin(b), 0.0]
        turned = (math.atan2(d[1], d[0]) - psi - angles[0]) % (2 * math.pi) / step
        index[j] = round(turned) % angles.size
        assert abs(turned - round(turned)) < 1e-9
    return frames[:, index]


def test_an_upside_down_lidar_reads_as_the_upright_one(tmp_path: Path) -> None:
    """A simulated mounted robot's scans, written as an upright LIDAR's bag and as an
    upside-down LIDAR (counter-clockwise or clockwise, its tf a roll of pi after the
    yaw, on one link or two) would record them, read back as the same log: the same
    frames, lidar, mount and commands; read as before (not mirrored), the scans turn
    against the commands."""
    pytest.importorskip("mujoco")
    pytest.importorskip("rosbags")
    from chronoception.io import read_rosbag, write_rosbag
    from chronoception.perception.scan_change import scan_features
    from chronoception.worlds import RobotWorld, RobotWorldConfig

    x, y, psi = 0.12, 0.06, 2.0
    world = RobotWorld(RobotWorldConfig(n_beams=90, n_moving_obstacles=0, lidar_mount=(x, y, psi)))
    world.reset(3)
    _, frames, commands = world.advance_with_commands(12.0)
    frames, commands = frames[::4][:-1], commands[::4][:-1]  # 0.2 s apart (stamped 1 s apart)
    angles = world.beam_angles  # counter-clockwise, 0 to 2 pi - step
    lo, hi = float(angles[0]), float(angles[-1])
    t = 1.0 + np.arange(frames.shape[0])
    write_rosbag(
        tmp_path / "upright",
        frames,
        t,
        angle_min=lo,
        angle_max=hi,
        range_max=world.range_max,
        commands=commands,
        lidar_mount=(x, y, psi),
    )
    upright = read_rosbag(tmp_path / "upright")
    assert upright.lidar_mount == pytest.approx((x, y, psi), abs=1e-12)

    yaw_only = [_transform("base_link", "laser", (x, y, 0.3), _yaw(psi))]
    one_link = [
        _transform("base_link", "laser", (x, y, 0.3), _quaternion_product(_yaw(psi), ROLL_PI))
    ]
    two_links = [
        _transform("base_link", "plate", (x, y, 0.3), _yaw(psi)),
        _transform("plate", "laser", (0.0, 0.0, -0.05), ROLL_PI),
    ]
    # the flip on the first link, a yaw after it: Rx(pi) Rz(-psi) = Rz(psi) Rx(pi)
    first = [
        _transform("base_link", "plate", (x - 0.02, y + 0.01, 0.3), ROLL_PI),
        _transform("plate", "laser", (0.02, 0.01, 0.0), _yaw(-psi)),  # y: -0.01 on the base
    ]
    # a LIDAR's own angles: upside down, counter-clockwise from -hi to -lo (its scans
    # the upright's reversed) or clockwise from -lo to -hi (in the upright's order)
    ccw = _upside_down_scans(frames, angles, psi, np.linspace(-hi, -lo, angles.size))
    cw = _upside_down_scans(frames, angles, psi, np.linspace(-lo, -hi, angles.size))
    assert np.array_equal(ccw, frames[:, ::-1]) and np.array_equal(cw, frames)
    cases = {
        "cw-upright": (yaw_only, frames[:, ::-1], (hi, lo)),
        "ccw-flipped": (one_link, ccw, (-hi, -lo)),
        "cw-flipped": (one_link, cw, (-lo, -hi)),
        "ccw-flipped-two": (two_links, ccw, (-hi, -lo)),
        "cw-flipped-two": (two_links, cw, (-lo, -hi)),
        "ccw-flipped-first": (first, ccw, (-hi, -lo)),
    }
    for name, (chain, ranges, sweep) in cases.items():
        path = _tf_bag(
            tmp_path / name, chain, ranges.astype(np.float32), sweep, world.range_max, commands
        )
        log = read_rosbag(path)
        assert np.array_equal(log.frames, upright.frames), name  # float32 either way
        assert log.lidar == upright.lidar, name  # -(-a) is a, in float32 as in float64
        # the quaternions to matrices and their product: a few ulp of atan2's inputs
        assert log.lidar_mount == pytest.approx(upright.lidar_mount, abs=1e-12), name
        assert log.commands is not None and np.array_equal(log.commands, upright.commands)

    # why it matters: the scan matcher's turns follow the commands on the read log, and
    # go against them when the mirrored scans are read as an upright LIDAR's (as before)
    from chronoception.perception.scan_matching import BeamGeometry

    assert upright.lidar is not None and upright.lidar_mount is not None
    geometry = BeamGeometry.from_angles(angles, world.range_max, upright.lidar_mount)
    turns = scan_features(upright.frames, commands, geometry).motion[:, 2]
    mirrored = BeamGeometry.from_angles(-angles[::-1], world.range_max, (x, y, psi))
    against = scan_features(ccw, commands, mirrored).motion[:, 2]
    commanded = 0.1 * (commands[:-1, 1] + commands[1:, 1])  # mean rate over 0.2 s
    assert np.corrcoef(commanded, turns)[0, 1] > 0.95  # 0.987 measured
    assert np.corrcoef(commanded, against)[0, 1] < -0.95
    # each turn the other way (to 6e-4 rad measured: the matcher starts on the commanded arc)
    assert np.abs(against + turns).max() < 0.005 < np.abs(turns).max()


@pytest.mark.parametrize(
    ("written", "read"),
    [("run.mcap", "run"), ("run.npz", "run.npz"), ("run.parquet", "run.parquet")],
)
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


@pytest.mark.parametrize("ext", [".npz", ".parquet"])
def test_a_log_keeps_the_beams_and_the_mount(tmp_path: Path, ext: str) -> None:
    """.npz (arrays) and .parquet (schema metadata) logs keep ``lidar`` and
    ``lidar_mount`` through write_log / read_log, with and without commands."""
    from chronoception.io.logs import read_log, write_log

    frames = np.arange(12.0).reshape(4, 3)
    times = np.arange(4.0)
    commands = np.column_stack([np.full(4, 0.3), np.linspace(-1, 1, 4)])
    lidar, mount = (-1.0, 1.0, 8.0), (0.2, -0.1, 3.0)
    write_log(tmp_path / f"a{ext}", frames, times, lidar=lidar, lidar_mount=mount)
    log = read_log(tmp_path / f"a{ext}")
    assert log.lidar_mount == mount and log.lidar == lidar and log.commands is None
    write_log(
        tmp_path / f"b{ext}", frames, times, commands=commands, lidar=lidar, lidar_mount=mount
    )
    log = read_log(tmp_path / f"b{ext}")
    assert log.lidar_mount == mount and log.lidar == lidar
    np.testing.assert_array_equal(log.commands, commands)
    np.testing.assert_array_equal(log.frames, frames)
    write_log(tmp_path / f"c{ext}", frames)
    log = read_log(tmp_path / f"c{ext}")
    assert log.lidar_mount is None and log.lidar is None


def test_a_bad_stored_mount_is_one_line(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from chronoception.io.logs import LogError, read_log, write_log

    frames = np.arange(12.0).reshape(4, 3)
    with pytest.raises(ValueError, match=r"do not keep the LIDAR's mount \(lidar_mount=\)"):
        write_log(tmp_path / "c.csv", frames, lidar_mount=(0.2, 0.0, 0.0))
    assert not (tmp_path / "c.csv").exists()
    np.savez(tmp_path / "d.npz", frames=frames, lidar_mount=np.zeros(2))
    with pytest.raises(LogError, match=r"array 'lidar_mount' has shape \(2,\); expected \[3\]"):
        read_log(tmp_path / "d.npz")
    np.savez(tmp_path / "e.npz", frames=frames, lidar_mount=np.array([0.0, 0.0, 7.0]))
    with pytest.raises(LogError, match="'lidar_mount' must be"):
        read_log(tmp_path / "e.npz")
    table = pa.table({"s0": [1.0, 2.0, 3.0]})
    for raw, match in (
        ("[0.1, 0.2]", "expected a JSON list of 3 numbers"),
        ("not json", "expected a JSON list of 3 numbers"),
        ('[0, 0, "x"]', "expected a JSON list of 3 numbers"),
        ("[0, 0, 7]", "'lidar_mount' must be"),
    ):
        pq.write_table(
            table.replace_schema_metadata({"chronoception.lidar_mount": raw}),
            tmp_path / "f.parquet",
        )
        with pytest.raises(LogError, match=match) as info:
            read_log(tmp_path / "f.parquet")
        assert "\n" not in str(info.value) and str(info.value).startswith(
            str(tmp_path / "f.parquet")
        )


def test_simulate_says_what_a_csv_log_cannot_keep(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("mujoco")
    from chronoception.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--world", "robot", "-w", "n_beams=20", "-w",
              "lidar_mount=0.1,0.05,1.5", "--duration", "2", "--seed", "2",
              "--out", str(tmp_path / "run.csv")])  # fmt: skip
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "calibrate --lidar-mount): 0.1,0.05,1.5" in out and "calibrate --lidar)" in out

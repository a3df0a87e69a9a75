"""The simulated robot world: protocol, exact tiling, determinism, LIDAR and motion."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from chronoception.perception import calibrate, estimate_elapsed_time, nearest_frames
from chronoception.worlds.base import World
from chronoception.worlds.robot import (
    MAX_TURN_RATE_RAD_S,
    RobotWorld,
    RobotWorldConfig,
    benchmark_robot,
)

#: a light world for the tests: fewer beams where the count does not matter
SMALL = RobotWorldConfig(n_beams=60)


@pytest.fixture(scope="module")
def minute() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """60 s of the default world (365 beams at 20 Hz), with the robot's pose at every scan."""
    world = RobotWorld()
    world.reset(7)
    times, frames, poses = [], [], []
    t, y = world.advance(0.0)
    times.append(t)
    frames.append(y)
    poses.append(world.robot_pose)
    for _ in range(1200):
        t, y = world.advance(0.05)
        times.append(t)
        frames.append(y)
        poses.append(world.robot_pose)
    return np.concatenate(times), np.concatenate(frames), np.array(poses)


# ----------------------------------------------------------------------------- protocol
def test_protocol_conformance() -> None:
    world = RobotWorld()
    assert isinstance(world, World)
    assert world.n_sensors == 365
    assert world.rate_hz == 20.0
    assert world.beam_angles.shape == (365,)
    np.testing.assert_allclose(np.diff(world.beam_angles), 2 * math.pi / 365)
    assert world.beam_angles[0] == 0.0 and world.beam_angles[-1] < 2 * math.pi
    assert world.range_max == 12.0
    t, y = world.advance(1.0)
    assert t.dtype == np.float64 and y.dtype == np.float64
    assert t.shape == (21,) and y.shape == (21, 365)
    np.testing.assert_array_equal(t, np.arange(21) / 20.0)


def test_advance_tiles_time_exactly() -> None:
    world = RobotWorld(SMALL)
    world.reset(3)
    t1, y1 = world.advance(0.3)
    t2, y2 = world.advance(0.3)
    world.reset(3)
    t, y = world.advance(0.6)
    np.testing.assert_array_equal(np.concatenate([t1, t2]), t)
    np.testing.assert_array_equal(np.concatenate([y1, y2]), y)  # bit-identical
    np.testing.assert_array_equal(t, np.arange(13) / 20.0)
    # ragged steps (not multiples of the scan period, some empty) tile the same way
    world.reset(3)
    pieces = [world.advance(d) for d in (0.0, 0.01, 0.07, 0.0, 0.22, 0.3)]
    assert sum(p[0].size for p in pieces) == 13
    np.testing.assert_array_equal(np.concatenate([p[1] for p in pieces]), y)


def test_advance_rejects_bad_durations() -> None:
    world = RobotWorld(SMALL)
    for bad in (-0.1, math.inf, math.nan):
        with pytest.raises(ValueError, match="duration_s"):
            world.advance(bad)


def test_deterministic_for_a_seed() -> None:
    a, b = RobotWorld(SMALL), RobotWorld(SMALL)
    a.reset(11)
    b.reset(11)
    np.testing.assert_array_equal(a.advance(5.0)[1], b.advance(5.0)[1])
    a.reset(np.random.default_rng(5))
    b.reset(np.random.default_rng(5))
    np.testing.assert_array_equal(a.advance(2.0)[1], b.advance(2.0)[1])
    a.reset(11)
    b.reset(12)
    assert not np.array_equal(a.advance(2.0)[1], b.advance(2.0)[1])


def test_layout_fixed_by_layout_seed_or_drawn_per_episode() -> None:
    world = RobotWorld(SMALL)
    layout = world.static_obstacles
    assert len(layout) == SMALL.n_static_obstacles
    world.reset(1)
    assert world.static_obstacles == layout
    other = RobotWorld(replace(SMALL, layout_seed=5))
    assert other.static_obstacles != layout
    free = RobotWorld(replace(SMALL, layout_seed=None))
    free.reset(1)
    first = free.static_obstacles
    free.reset(2)
    assert free.static_obstacles != first
    free.reset(1)
    assert free.static_obstacles == first
    assert 'name="robot"' in free.mjcf and "static_0" in free.mjcf


# ----------------------------------------------------------------------------- LIDAR
def _box_ranges(x: float, y: float, angles: np.ndarray, half_w: float, half_d: float) -> np.ndarray:
    """Distance from (x, y) along each angle to the walls of the box [-half_w, half_w] x [-half_d, half_d]."""
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half_w - x) / c, np.where(c < 0, (-half_w - x) / c, np.inf))
        ty = np.where(s > 0, (half_d - y) / s, np.where(s < 0, (-half_d - y) / s, np.inf))
    return np.minimum(tx, ty)


def test_ranges_match_geometry_in_an_empty_room() -> None:
    cfg = RobotWorldConfig(
        n_static_obstacles=0, n_moving_obstacles=0, noise_sd_m=0.0, n_beams=90, range_max_m=20.0
    )
    world = RobotWorld(cfg)
    world.reset(2)
    for _ in range(5):
        _, y = world.advance(1.0)
        x, yy, heading = world.robot_pose  # the state of the last scan
        expected = _box_ranges(x, yy, heading + world.beam_angles, 4.0, 3.0)
        np.testing.assert_allclose(y[-1], expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("mount", [(0.15, 0.0, 0.0), (-0.05, 0.12, 0.0), (0.1, -0.1, 2.0)])
def test_a_mounted_lidar_ranges_from_where_it_sits(mount: tuple[float, float, float]) -> None:
    """Off the centre and turned (``lidar_mount``), the beams start at the LIDAR and
    point along its own frame; the same seed at the centre gives the robot the same
    path, and the scans of the default mount are those of the robot's centre."""
    cfg = RobotWorldConfig(
        n_static_obstacles=0, n_moving_obstacles=0, noise_sd_m=0.0, n_beams=90, range_max_m=20.0
    )
    mounted, centred = RobotWorld(replace(cfg, lidar_mount=mount)), RobotWorld(cfg)
    mounted.reset(2)
    centred.reset(2)
    mx, my, yaw = mount
    for _ in range(5):
        _, y = mounted.advance(1.0)
        _, y0 = centred.advance(1.0)
        x, yy, heading = mounted.robot_pose
        np.testing.assert_array_equal(mounted.robot_pose, centred.robot_pose)
        lx = x + math.cos(heading) * mx - math.sin(heading) * my
        ly = yy + math.sin(heading) * mx + math.cos(heading) * my
        expected = _box_ranges(lx, ly, heading + yaw + mounted.beam_angles, 4.0, 3.0)
        np.testing.assert_allclose(y[-1], expected, rtol=0, atol=1e-9)
        assert not np.allclose(y[-1], y0[-1], atol=1e-3)
        centre = _box_ranges(x, yy, heading + centred.beam_angles, 4.0, 3.0)
        np.testing.assert_allclose(y0[-1], centre, rtol=0, atol=1e-9)


def test_a_lidar_sees_its_field_of_view_only() -> None:
    """All round (the default) the beams are 2 pi k / M, the same bits as before the
    field of view existed; over less, from -fov / 2 to +fov / 2, and the ranges are
    those of the full circle's beams in the same directions."""
    from chronoception.worlds.robot.world import beam_angles

    assert np.array_equal(
        RobotWorld(RobotWorldConfig()).beam_angles, 2.0 * math.pi * np.arange(365) / 365
    )
    half = beam_angles(181, math.pi)
    assert half[0] == -math.pi / 2 and half[-1] == math.pi / 2
    np.testing.assert_allclose(np.diff(half), math.pi / 180, rtol=1e-12)
    cfg = RobotWorldConfig(
        n_static_obstacles=0, n_moving_obstacles=0, noise_sd_m=0.0, n_beams=360, range_max_m=20.0
    )
    full = RobotWorld(cfg)
    front = RobotWorld(replace(cfg, n_beams=181, lidar_fov_rad=math.pi))
    full.reset(4)
    front.reset(4)
    _, y_full = full.advance(2.0)
    _, y_front = front.advance(2.0)
    np.testing.assert_array_equal(full.robot_pose, front.robot_pose)
    # beams k = -90..90 degrees of the full circle (index k mod 360) are the front's
    same = np.arange(-90, 91) % 360
    np.testing.assert_allclose(y_front, y_full[:, same], rtol=0, atol=1e-9)


def test_robot_body_excluded_from_rays(minute: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    _, y, _ = minute
    # the base has radius 0.2 m around the LIDAR: unless excluded every beam would read 0.2
    assert np.median(y) > 1.0
    assert np.min(y) > 0.2 - 0.05


def test_range_limits_respected(minute: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    _, y, _ = minute
    assert np.all(np.isfinite(y))
    assert np.all((y >= 0.12) & (y <= 12.0))
    cfg = replace(SMALL, range_min_m=1.0, range_max_m=1.5, noise_sd_m=0.2)
    world = RobotWorld(cfg)
    world.reset(0)
    _, y = world.advance(5.0)
    assert np.all((y >= 1.0) & (y <= 1.5))
    assert np.any(y == 1.0) and np.any(y == 1.5)


def test_misses_reported_as_range_max_or_nan() -> None:
    cfg = replace(SMALL, range_max_m=1.5)
    world_max = RobotWorld(cfg)
    world_nan = RobotWorld(replace(cfg, miss="nan"))
    world_max.reset(4)
    world_nan.reset(4)
    _, y_max = world_max.advance(5.0)
    _, y_nan = world_nan.advance(5.0)
    missed = np.isnan(y_nan)
    assert 0.2 < missed.mean() < 1.0  # short range: most of the room is out of reach
    assert np.all(y_max[missed] == 1.5)
    np.testing.assert_array_equal(y_max[~missed], y_nan[~missed])  # same scene, same noise
    assert np.all(y_nan[~missed] <= 1.5)


# ----------------------------------------------------------------------------- motion
def test_the_world_moves(minute: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    _, y, poses = minute
    travelled = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    # the robot drives at its speed, slowing down only near obstacles
    assert travelled > 0.8 * RobotWorldConfig().robot_speed_m_s * 60.0
    # scans far apart in time differ much more than consecutive ones
    near = np.mean(np.abs(y[1:] - y[:-1]))
    far = np.mean(np.abs(y[200:] - y[:-200]))
    assert far > 5 * near


def test_moving_obstacles_move_and_static_ones_do_not() -> None:
    world = RobotWorld(replace(SMALL, robot_speed_m_s=0.0, noise_sd_m=0.0))
    world.reset(9)
    pose, movers = world.robot_pose, world.obstacle_positions
    _, y = world.advance(10.0)
    np.testing.assert_array_equal(world.robot_pose, pose)  # a parked robot...
    assert np.all(np.hypot(*(world.obstacle_positions - movers).T) > 0.1)
    assert np.max(np.abs(y[-1] - y[0])) > 0.5  # ...still sees the world change


def test_motion_is_smooth_and_stays_in_the_room(
    minute: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    _, _, poses = minute
    speed = RobotWorldConfig().robot_speed_m_s
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert np.all(step <= speed / 20.0 + 1e-12)  # never faster than its speed
    turn = np.angle(np.exp(1j * np.diff(poses[:, 2])))
    assert np.all(np.abs(turn) <= MAX_TURN_RATE_RAD_S / 20.0 + 1e-9)
    # no jitter: velocity changes little from scan to scan
    velocity = np.diff(poses[:, :2], axis=0)
    assert np.max(np.hypot(*np.diff(velocity, axis=0).T)) < 0.5 * speed / 20.0
    r = 0.2
    assert np.all(np.abs(poses[:, 0]) <= 4.0 - r + 1e-9)
    assert np.all(np.abs(poses[:, 1]) <= 3.0 - r + 1e-9)


def test_beams_are_temporally_correlated(
    minute: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    _, y, _ = minute
    z = y - y.mean(axis=0)
    energy = np.sum(z * z, axis=0)
    lag1 = np.sum(z[1:] * z[:-1], axis=0) / energy  # 50 ms apart
    lag20 = np.sum(z[20:] * z[:-20], axis=0) / energy  # 1 s apart
    # the default world moves briskly (0.6 m/s, obstacles 0.8 m/s): scans 50 ms apart
    # are still strongly correlated, and the correlation decays over a second
    assert np.median(lag1) > 0.8
    assert np.mean(lag1 > 0.7) > 0.9
    assert np.median(lag20) < 0.6 * np.median(lag1)


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"robot_speed_m_s": -0.1}, "robot_speed_m_s"),
        ({"obstacle_speed_m_s": -1.0}, "obstacle_speed_m_s"),
        ({"n_beams": 0}, "n_beams"),
        ({"n_beams": 2.5}, "n_beams"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"rate_hz": -20.0}, "rate_hz"),
        ({"rate_hz": math.inf}, "rate_hz"),
        ({"range_max_m": 0.1}, "range_max_m"),
        ({"range_min_m": -0.1}, "range_min_m"),
        ({"noise_sd_m": -0.01}, "noise_sd_m"),
        ({"miss": "zero"}, "miss"),
        ({"n_static_obstacles": -1}, "n_static_obstacles"),
        ({"n_moving_obstacles": 1.5}, "n_moving_obstacles"),
        ({"room_size_m": (8.0, 0.0)}, "room_size_m"),
        ({"room_size_m": (1.0, 1.0)}, "too small"),
        ({"n_static_obstacles": 40}, "too small"),
        ({"n_moving_obstacles": 60}, "too small"),
        ({"static_obstacle_size_m": (0.5, 0.2)}, "static_obstacle_size_m"),
        ({"static_obstacle_size_m": (0.2, 2.5)}, "too small"),
        ({"robot_radius_m": 0.0}, "robot_radius_m"),
        ({"steering_time_s": 0.0}, "steering_time_s"),
        ({"robot_turn_rate_rad_s": 3.0}, "robot_turn_rate_rad_s"),
        ({"robot_turn_rate_rad_s": float("nan")}, "robot_turn_rate_rad_s"),
        ({"layout_seed": -3}, "layout_seed"),
        ({"robot_behaviour": "dance"}, "robot_behaviour"),
        ({"stop_and_go_mean_s": (4.0, 0.0)}, "stop_and_go_mean_s"),
        ({"wall_distance_m": 0.0}, "wall_distance_m"),
        ({"actuation_scale": -1.0}, "actuation_scale"),
        ({"dropout_prob": 1.0}, "dropout_prob"),
        ({"dropout_prob": -0.1}, "dropout_prob"),
        ({"lidar_mount": (0.1, 0.0)}, "lidar_mount"),
        ({"lidar_mount": (0.1, float("nan"), 0.0)}, "lidar_mount"),
        ({"lidar_mount": (0.15, 0.15, 0.0)}, "on the robot"),
        ({"lidar_mount": (0.0, 0.0, 3.5)}, "yaw"),
        ({"lidar_fov_rad": 0.0}, "lidar_fov_rad"),
        ({"lidar_fov_rad": 6.3}, "lidar_fov_rad"),
        ({"lidar_fov_rad": float("nan")}, "lidar_fov_rad"),
        ({"lidar_fov_rad": True}, "lidar_fov_rad"),
        ({"lidar_fov_rad": 3.0, "n_beams": 1}, "n_beams >= 2"),
    ],
)
def test_bad_config_raises(changes: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RobotWorldConfig(**changes)  # type: ignore[arg-type]


def test_config_must_be_a_config() -> None:
    with pytest.raises(TypeError, match="RobotWorldConfig"):
        RobotWorld({"n_beams": 10})  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- speed, perception
def test_benchmark_reports_speed() -> None:
    out = benchmark_robot(duration_s=10.0)
    assert out["n_scans"] == 201 and out["n_beams"] == 365
    assert out["wall_s"] > 0 and out["scans_per_s"] > 0 and out["raycast_scans_per_s"] > 0
    # the requirement is 60 s of scans (1,200) in < 5 s wall: 240 scans/s
    assert out["scans_per_s"] > 240


def test_elapsed_time_from_robot_scans() -> None:
    """Calibrate on one run, estimate a 10 s interval on another from 60 frames of 16 beams."""
    world = RobotWorld()
    world.reset(0)
    t, y = world.advance(90.0)
    cal = calibrate(y[:, ::24], t, n_terms=1)
    world.reset(1)
    _, test = world.advance(60.0)
    n_rec = 201  # 10 s at 20 Hz
    maps = []
    for start in range(0, test.shape[0] - n_rec + 1, 200):
        window = test[start : start + n_rec, ::24]
        maps.append(estimate_elapsed_time(window[nearest_frames(n_rec, 60)], cal).map)
    assert 5.0 < np.median(maps) < 20.0


@pytest.mark.parametrize(
    ("config", "seed"),
    [
        (RobotWorldConfig(n_beams=8), 0),
        (RobotWorldConfig(n_beams=8, layout_seed=None, n_moving_obstacles=6), 3),
        (RobotWorldConfig(n_beams=8, robot_turn_rate_rad_s=0.4), 2),  # a steady turn
        (RobotWorldConfig(n_beams=8, robot_speed_m_s=0.0, robot_turn_rate_rad_s=-0.7), 4),
        # a cramped, fast room: agents touch things and are pushed out
        (
            RobotWorldConfig(
                n_beams=8,
                room_size_m=(4.0, 4.0),
                n_static_obstacles=1,
                n_moving_obstacles=3,
                robot_speed_m_s=5.0,
                obstacle_speed_m_s=5.0,
                steering_sd_rad_s=3.0,
            ),
            1,
        ),
    ],
)
def test_compiled_motion_equals_the_numpy_reference(config: RobotWorldConfig, seed: int) -> None:
    from chronoception.testing import robot_motion_reference
    from chronoception.worlds.robot import _motion_steps

    world = RobotWorld(config)
    world.reset(seed)
    world.advance(2.0)  # leave the start poses
    noise = np.random.default_rng(seed).standard_normal((300, world._pos.shape[0]))
    ref = robot_motion_reference(world, noise)
    pos, heading = world._pos.copy(), world._heading.copy()
    omega_ou, omega = world._omega_ou.copy(), world._omega.copy()
    clear, normal = world._clear.copy(), world._normal.copy()
    contacts = _motion_steps(
        pos, heading, omega_ou, omega, noise, world._static_xy, world._circle_r,
        world._radius, world._speed, world._turn_bias, world._avoid_m, *world._half, world._dt,
        world._ou_phi, world._ou_innov, clear, normal, 0, np.ones(2, dtype=np.int64),
        np.zeros(0), np.zeros(2), 0.4, 1.0, np.zeros(2),
    )  # fmt: skip
    np.testing.assert_allclose(pos, ref.pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (heading - ref.heading))), 0.0, atol=1e-9)
    np.testing.assert_allclose(omega_ou, ref.omega_ou, rtol=0, atol=1e-12)
    np.testing.assert_allclose(omega, ref.omega, rtol=0, atol=1e-9)
    assert contacts == ref.contacts
    if config.robot_speed_m_s == 5.0:
        assert contacts > 0  # the contact branch was exercised


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_geometry_leaves_out_only_what_is_beyond_the_avoidance_distance(seed: int) -> None:
    """Circles beyond an agent's avoidance distance along an axis get clearance +inf;
    the others are the full computation's, bit for bit, and the overlap verdict too."""
    from chronoception.worlds.robot.motion import _geometry_into

    world = RobotWorld(RobotWorldConfig(n_beams=8, n_moving_obstacles=5, layout_seed=seed))
    world.reset(seed)
    half_w, half_d = world._half
    n_agents, n_circles = world._clear.shape
    cut = full = 0
    for _ in range(40):
        world.advance(0.5)
        args = (world._pos, world._static_xy, world._circle_r, world._radius)
        clear, normal = np.empty((n_agents, n_circles)), np.empty((n_agents, n_circles, 2))
        every = np.ones(n_agents, dtype=np.bool_)
        overlap = _geometry_into(*args, world._avoid_m, half_w, half_d, clear, normal, every)
        # an infinite avoidance distance leaves nothing out: the full computation
        ref_clear, ref_normal = np.empty_like(clear), np.empty_like(normal)
        nothing_cut = np.full(n_agents, np.inf)
        ref_overlap = _geometry_into(
            *args, nothing_cut, half_w, half_d, ref_clear, ref_normal, every
        )
        assert overlap == ref_overlap
        kept = np.isfinite(clear) | ~np.isfinite(ref_clear)
        np.testing.assert_array_equal(clear[kept], ref_clear[kept])
        np.testing.assert_array_equal(normal[kept], ref_normal[kept])
        left_out = ~kept
        avoid = np.broadcast_to(world._avoid_m[:, None], clear.shape)
        assert (ref_clear[left_out] >= avoid[left_out]).all()
        cut += int(left_out.sum())
        full += int(np.isfinite(ref_clear).sum())
    assert 0 < cut < full  # both branches were exercised


def test_a_standing_robot_turns_in_place_at_its_turn_rate() -> None:
    world = RobotWorld(replace(SMALL, robot_speed_m_s=0.0, robot_turn_rate_rad_s=0.5))
    world.reset(5)
    start = world.robot_pose
    world.advance(4.0)
    end = world.robot_pose
    np.testing.assert_array_equal(end[:2], start[:2])  # it stays where it is...
    turned = np.angle(np.exp(1j * (end[2] - start[2])))
    assert turned == pytest.approx(np.angle(np.exp(2j)), abs=1e-9)  # ...and turns 0.5 rad/s


def test_record_runs_is_reset_warm_up_record_per_seed() -> None:
    from chronoception.worlds import record_runs

    world = RobotWorld(SMALL)
    runs = record_runs(world, [3, 4], duration_s=1.0, warmup_s=0.5)
    for seed, (t, frames) in zip([3, 4], runs, strict=True):
        world.reset(seed)
        world.advance(0.5)
        t_ref, frames_ref = world.advance(1.0)
        np.testing.assert_array_equal(t, t_ref)
        np.testing.assert_array_equal(frames, frames_ref)
        assert t[0] > 0.5  # the warm-up's scans are dropped


# ----------------------------------------------------------------------------- behaviours, commands
def _poses_and_commands(
    config: RobotWorldConfig, seed: int, seconds: float, warmup_s: float = 2.0
) -> tuple[np.ndarray, np.ndarray]:
    """The robot's pose and the recorded commands at every scan (one scan per advance)."""
    world = RobotWorld(config)
    world.reset(seed)
    world.advance(warmup_s)
    poses, commands = [], []
    for _ in range(round(seconds * config.rate_hz)):
        _, _, c = world.advance_with_commands(1.0 / config.rate_hz)
        poses.append(world.robot_pose)
        commands.append(c[-1])
    return np.array(poses), np.array(commands)


def test_advance_with_commands_records_the_same_scans_as_advance() -> None:
    a, b = RobotWorld(SMALL), RobotWorld(SMALL)
    a.reset(4)
    b.reset(4)
    t, y = a.advance(3.0)
    t2, y2, commands = b.advance_with_commands(3.0)
    np.testing.assert_array_equal(t, t2)
    np.testing.assert_array_equal(y, y2)
    assert commands.shape == (t.size, 2)
    np.testing.assert_array_equal(commands[0], 0.0)  # before the first control step
    assert np.all(commands[1:, 0] > 0)  # the wandering robot drives...
    assert np.all(np.abs(commands[:, 1]) <= MAX_TURN_RATE_RAD_S)  # ...and steers


@pytest.mark.parametrize("scale", [1.0, 0.8])
def test_commands_are_the_set_points_the_base_executes(scale: float) -> None:
    # one control step per scan: each scan-to-scan move is exactly the command's
    # (times the actuation scale), an arc of the unicycle
    cfg = replace(SMALL, control_rate_hz=20.0, actuation_scale=scale, n_moving_obstacles=0)
    poses, commands = _poses_and_commands(cfg, 2, 20.0)
    dt = 1.0 / cfg.rate_hz
    turned = np.angle(np.exp(1j * np.diff(poses[:, 2])))
    moved = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    np.testing.assert_allclose(turned, scale * commands[1:, 1] * dt, atol=1e-9)
    np.testing.assert_allclose(moved, scale * commands[1:, 0] * dt, atol=1e-9)


def test_turning_robot_stays_put_and_its_turn_rate_varies() -> None:
    cfg = replace(SMALL, robot_behaviour="turn", robot_turn_rate_rad_s=0.6)
    poses, commands = _poses_and_commands(cfg, 3, 60.0)
    np.testing.assert_array_equal(poses[:, :2], np.broadcast_to(poses[0, :2], (len(poses), 2)))
    np.testing.assert_array_equal(commands[:, 0], 0.0)
    # turn rate 0.6 rad/s plus the random steering (sd 0.5 rad/s, 0.5 s correlation time):
    # the mean over 60 s is within ~4 standard errors of 0.6
    assert commands[:, 1].mean() == pytest.approx(0.6, abs=0.15)
    assert 0.3 < commands[:, 1].std() < 0.7


def test_stop_and_go_robot_stands_still_for_stretches() -> None:
    cfg = replace(SMALL, robot_behaviour="stop-and-go", stop_and_go_mean_s=(3.0, 2.0))
    poses, commands = _poses_and_commands(cfg, 5, 300.0)
    standing = (commands[:, 0] == 0.0) & (commands[:, 1] == 0.0)
    # stationary share of standing 2 / (3 + 2); ~60 stretches of each: sd of the share ~0.04
    assert standing.mean() == pytest.approx(0.4, abs=0.12)
    stretches = np.count_nonzero(np.diff(standing.astype(int)) == 1)
    assert 30 < stretches < 100
    still = standing[1:] & standing[:-1]  # standing through a whole scan interval
    np.testing.assert_array_equal(np.diff(poses, axis=0)[still], 0.0)
    assert np.all(commands[~standing, 0] > 0)


def test_wall_follower_keeps_close_to_the_walls() -> None:
    def wall_clearance(behaviour: str) -> np.ndarray:
        cfg = replace(SMALL, robot_behaviour=behaviour, room_size_m=(12.0, 9.0), layout_seed=3)
        poses, _ = _poses_and_commands(cfg, 1, 120.0, warmup_s=20.0)
        half_w, half_d = 6.0, 4.5
        x, y = poses[:, 0], poses[:, 1]
        return np.min([half_w - x, half_w + x, half_d - y, half_d + y], axis=0) - 0.2

    follow, wander = wall_clearance("wall-follow"), wall_clearance("wander")
    assert np.median(follow) < 0.8  # 0.4 m from its edge, give or take the steering
    assert np.median(wander) > 2 * np.median(follow)


def test_dropouts_are_missing_beams_at_the_configured_rate() -> None:
    world = RobotWorld(replace(SMALL, dropout_prob=0.1))
    world.reset(0)
    _, y = world.advance(10.0)
    share = np.isnan(y).mean()  # 201 x 60 beams: sd of the share ~0.002
    assert share == pytest.approx(0.1, abs=0.01)
    world = RobotWorld(SMALL)
    world.reset(0)
    assert not np.isnan(world.advance(10.0)[1]).any()

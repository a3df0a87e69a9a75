"""Scan matching and commanded motion: known motions in a ray-cast room are recovered."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from chronoception.perception.motion import as_commands, command_arc, gap_commands
from chronoception.perception.scan_matching import (
    BeamGeometry,
    match_prepared_sequence,
    match_scan_sequence,
    match_scans,
    prepare_scans,
)

#: a 6 x 4 m room (walls as segments) with two round pillars (centre x, y, radius)
WALLS = np.array(
    [[-3.0, -2.0, 3.0, -2.0], [3.0, -2.0, 3.0, 2.0], [3.0, 2.0, -3.0, 2.0], [-3.0, 2.0, -3.0, -2.0]]
)
PILLARS = [(1.2, 0.6, 0.3), (-1.5, -0.8, 0.25)]


def ray_cast(
    pose: tuple[float, float, float],
    angles: np.ndarray,
    circles: list[tuple[float, float, float]] = PILLARS,
    noise_m: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Ranges from ``pose`` (x, y, heading) along ``angles`` (robot frame) to the walls and
    circles: the nearest hit of each ray (written here from the geometry, independently
    of the world and of the matcher)."""
    x, y, th = pose
    d = np.stack([np.cos(th + angles), np.sin(th + angles)], axis=1)  # [M, 2]
    best = np.full(angles.size, np.inf)
    for x0, y0, x1, y1 in WALLS:
        e = np.array([x1 - x0, y1 - y0])
        # x + t d = p0 + s e  ->  solve for t, s
        det = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        rx, ry = x0 - x, y0 - y
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rx * (-e[1]) - ry * (-e[0])) / det
            s = (d[:, 0] * ry - d[:, 1] * rx) / det
        hit = (t > 0) & (s >= 0) & (s <= 1)
        best = np.where(hit & (t < best), t, best)
    for cx, cy, r in circles:
        fx, fy = x - cx, y - cy
        b = d[:, 0] * fx + d[:, 1] * fy
        c = fx * fx + fy * fy - r * r
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        hit = (disc >= 0) & (t > 0)
        best = np.where(hit & (t < best), t, best)
    if noise_m > 0:
        gen = rng if rng is not None else np.random.default_rng(0)
        best = best + noise_m * gen.standard_normal(best.size)
    return best


def relative(a: tuple[float, float, float], b: tuple[float, float, float]) -> np.ndarray:
    """Pose of b in a's frame: (t_x, t_y, dtheta)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], 2 * math.pi)])


ANGLES = 2 * math.pi * np.arange(360) / 360
GEOMETRY = BeamGeometry.from_angles(ANGLES)


@pytest.mark.parametrize(
    "step",
    [(0.05, 0.01, 0.02), (0.25, -0.05, 0.15), (0.0, 0.0, 0.4), (-0.1, 0.08, -0.1)],
)
def test_a_known_motion_is_recovered(step: tuple[float, float, float]) -> None:
    rng = np.random.default_rng(1)
    a = (-0.4, 0.2, 0.3)
    # the second pose, given in a's frame
    c, s = math.cos(a[2]), math.sin(a[2])
    b = (a[0] + c * step[0] - s * step[1], a[1] + s * step[0] + c * step[1], a[2] + step[2])
    r_a = ray_cast(a, ANGLES, noise_m=0.01, rng=rng)
    r_b = ray_cast(b, ANGLES, noise_m=0.01, rng=rng)
    start = np.array(step) * 0.7  # a start off by 30 % (as a command over a wrong gap)
    out = match_scans(r_a, r_b, GEOMETRY, start)
    truth = relative(a, b)
    # 360 points with 1 cm noise: millimetres and a fraction of a milliradian
    np.testing.assert_allclose(out.motion[:2], truth[:2], atol=3e-3)
    assert out.motion[2] == pytest.approx(truth[2], abs=1.5e-3)
    assert out.n_valid == 360 and out.n_associated > 330
    assert np.nanmedian(np.abs(out.residuals)) < 0.012
    info = out.information
    assert np.all(np.linalg.eigvalsh(info) > 0)  # walls in every direction: all of it seen


def test_moving_things_do_not_move_the_match_and_count_as_changed() -> None:
    a, b = (0.0, 0.0, 0.0), (0.1, 0.0, 0.05)
    person = [(0.0, 1.0, 0.25)]
    walked = [(0.4, 1.0, 0.25)]  # it walked 0.4 m between the scans
    r_a = ray_cast(a, ANGLES, PILLARS + person)
    r_b = ray_cast(b, ANGLES, PILLARS + walked)
    still = match_scans(ray_cast(a, ANGLES), ray_cast(b, ANGLES), GEOMETRY, [0.08, 0, 0.04])
    out = match_scans(r_a, r_b, GEOMETRY, [0.08, 0.0, 0.04])
    np.testing.assert_allclose(out.motion, relative(a, b), atol=2e-3)
    big = np.abs(np.nan_to_num(out.residuals, nan=1.0)) > 0.2
    big_still = np.abs(np.nan_to_num(still.residuals, nan=1.0)) > 0.2
    assert big.sum() > big_still.sum() + 5


def test_sequence_starts_on_the_commanded_arcs() -> None:
    # a robot driving 0.5 m/s and turning 0.4 rad/s, a scan every 0.4 s: 0.2 m, 0.16 rad
    v, w, gap = 0.5, 0.4, 0.4
    poses = [(-1.0, -0.5, 0.2)]
    for _ in range(6):
        x, y, th = poses[-1]
        m = command_arc(v, w, gap)
        c, s = math.cos(th), math.sin(th)
        poses.append((x + c * m[0] - s * m[1], y + s * m[0] + c * m[1], th + m[2]))
    frames = np.stack([ray_cast(p, ANGLES) for p in poses])
    commands = np.tile([v, w], (len(poses), 1))
    vv, ww = gap_commands(as_commands(commands, len(poses)))
    match = match_scan_sequence(frames, GEOMETRY, vv, ww)
    motions, info, counts, costs = match.motions, match.information, match.counts, match.costs
    assert np.all(match.residual_var < 1e-4)  # noise-free: millimetres (pillars, corners)
    truth = np.stack([relative(p, q) for p, q in itertools.pairwise(poses)])
    np.testing.assert_allclose(motions, truth, atol=2e-3)
    assert counts.shape == (6, 4) and np.all(counts[:, 1] == 360)
    assert np.all(counts[:, 0] > 320) and np.all(costs >= 0)
    assert info.shape == (6, 3, 3)


def test_a_sector_lidar_does_not_wrap() -> None:
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    geo = BeamGeometry.from_angles(angles, range_max=10.0)
    assert not geo.full_circle and GEOMETRY.full_circle
    a, b = (0.0, 0.0, 0.0), (0.15, 0.02, 0.03)
    out = match_scans(ray_cast(a, angles), ray_cast(b, angles), geo, [0.1, 0.0, 0.0])
    np.testing.assert_allclose(out.motion, relative(a, b), atol=2e-3)


def test_misses_and_missing_readings_are_not_points() -> None:
    r = ray_cast((0.0, 0.0, 0.0), ANGLES)
    r2 = r.copy()
    r2[:40] = np.nan
    geo = BeamGeometry.from_angles(ANGLES, range_max=3.0)  # the far corners are misses
    out = match_scans(r, r2, geo)
    assert out.n_valid == np.count_nonzero(r2[~np.isnan(r2)] < 3.0)
    np.testing.assert_allclose(out.motion, 0.0, atol=1e-6)


def test_geometry_and_inputs_are_validated() -> None:
    with pytest.raises(ValueError, match="evenly spaced"):
        BeamGeometry.from_angles([0.0, 0.1, 0.3, 0.4])
    with pytest.raises(ValueError, match="at least 3"):
        BeamGeometry.from_angles([0.0, 0.1])
    with pytest.raises(ValueError, match="full circle"):
        BeamGeometry(0.0, 0.1, 100)
    with pytest.raises(ValueError, match="one range per beam"):
        match_scans(np.ones(10), np.ones(10), GEOMETRY)
    with pytest.raises(ValueError, match="inf"):
        match_scans(np.full(360, np.inf), np.ones(360), GEOMETRY)
    with pytest.raises(ValueError, match="one value per gap"):
        match_scan_sequence(np.ones((3, 360)), GEOMETRY, [0.0], [0.0])


def test_command_arc_is_the_integrated_unicycle() -> None:
    v, w, gap = 0.7, -1.3, 0.9
    n = 200_000
    dt = gap / n
    th = w * dt * (np.arange(n) + 0.5)  # midpoint rule
    expected = np.array([np.sum(v * dt * np.cos(th)), np.sum(v * dt * np.sin(th)), w * gap])
    np.testing.assert_allclose(command_arc(v, w, gap), expected, atol=1e-9)
    np.testing.assert_allclose(command_arc(0.5, 0.0, 2.0), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(command_arc(0.0, 0.5, 2.0), [0.0, 0.0, 1.0])
    assert command_arc([0.1, 0.2], 0.3, [[1.0], [2.0]]).shape == (2, 2, 3)


def test_commands_are_validated() -> None:
    assert as_commands([[0.1, 0.2], [0.3, 0.4]], 2).shape == (2, 2)
    with pytest.raises(ValueError, match="one"):
        as_commands(np.zeros((3, 2)), 4)
    with pytest.raises(ValueError, match="finite"):
        as_commands([[0.1, np.nan]], 1)
    with pytest.raises(TypeError, match="numeric"):
        as_commands([["a", "b"]], 1)
    v, w = gap_commands(np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 1.0]]))
    np.testing.assert_allclose(v, [0.5, 1.0])
    np.testing.assert_allclose(w, [0.5, 0.5])


def _drive(rng: np.random.Generator, angles: np.ndarray, range_max: float) -> tuple:
    """A robot driving and turning through the room past a walking person, with range
    noise, dropouts, misses, a standing stretch and uneven gaps (so that every start of
    the chain is tried somewhere): frames [N, M] and commands [N, 2]."""
    gaps = np.array([0.1, 0.1, 0.3, 0.05, 0.1, 0.1, 0.6, 0.1, 0.1, 0.1, 0.1, 0.2, 0.1, 0.1])
    commands = np.zeros((gaps.size + 1, 2))
    commands[:, 0] = rng.uniform(0.2, 0.6, gaps.size + 1)
    commands[:, 1] = rng.uniform(-0.8, 0.8, gaps.size + 1)
    commands[8:11] = 0.0  # it stands
    poses = [(-1.0, -0.4, 0.3)]
    for k, gap in enumerate(gaps):
        x, y, th = poses[-1]
        v, w = 0.5 * (commands[k] + commands[k + 1])
        m = command_arc(0.95 * v, 1.05 * w, gap)  # the motion is not quite the command
        c, s = math.cos(th), math.sin(th)
        poses.append((x + c * m[0] - s * m[1], y + s * m[0] + c * m[1], th + m[2]))
    frames = []
    for k, p in enumerate(poses):
        person = [(-0.5 + 0.1 * k, 1.2, 0.2)]
        r = ray_cast(p, angles, PILLARS + person, noise_m=0.01, rng=rng)
        r[rng.random(r.size) < 0.03] = np.nan
        frames.append(np.minimum(r, range_max + 1.0))  # some beyond range: misses
    return np.stack(frames), commands


def _reference_sequence(frames: np.ndarray, geo: BeamGeometry, v: np.ndarray, w: np.ndarray):
    from _reference_scan_matching import _match_sequence

    g = frames.shape[0] - 1
    out = (np.zeros((g, 3)), np.zeros((g, 3, 3)), np.zeros((g, 4), dtype=np.int64))
    out += (np.zeros(g), np.zeros(g))
    _match_sequence(
        np.ascontiguousarray(frames), geo.angles, geo.angle_min, geo.increment,
        geo.full_circle, geo.range_max, v, w, np.array([0.03, 0.1, 0.3, 1.0]),
        np.array([0.0, 0.05]), 0.05, 20, 0.2, *out,
    )  # fmt: skip
    return out


@pytest.mark.parametrize("sector", [False, True])
def test_the_matcher_is_its_reference_bit_for_bit(sector: bool) -> None:
    # the compiled matcher as it was before its bracket table, last-pass-only costs and
    # reused refinement pass (tests/_reference_scan_matching.py): the same numbers exactly
    rng = np.random.default_rng(5)
    angles = np.linspace(-2.0, 2.0, 241) if sector else ANGLES
    geo = BeamGeometry.from_angles(angles, range_max=4.0)
    frames, commands = _drive(rng, angles, geo.range_max)
    v, w = gap_commands(commands)
    got = match_scan_sequence(frames, geo, v, w, rotation_offsets_rad=(0.0, 0.05))
    want = _reference_sequence(frames, geo, v, w)
    fields = (got.motions, got.information, got.counts, got.costs, got.residual_var)
    for name, a, b in zip(
        "motions information counts costs var".split(), fields, want, strict=True
    ):
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert np.any(got.counts[:, 3] > 0) and np.all(np.isfinite(got.motions))


def test_prepared_scans_shared_by_windows_match_as_their_frames_do() -> None:
    rng = np.random.default_rng(6)
    frames, commands = _drive(rng, ANGLES, 4.0)
    geo = BeamGeometry.from_angles(ANGLES, range_max=4.0)
    windows = [np.arange(0, 8), np.arange(4, 15, 2), np.array([1, 2, 3, 9, 12, 14])]
    needed = np.zeros(frames.shape[0], dtype=bool)
    needed[np.concatenate(windows)] = True
    frames[~needed] = np.inf  # scans not prepared are never read (nor checked)
    prepared = prepare_scans(frames, geo, needed)
    for idx in windows:
        v, w = gap_commands(commands[idx])
        got = match_prepared_sequence(prepared, idx, v, w)
        want = match_scan_sequence(frames[idx], geo, v, w)
        for a, b in zip(
            (got.motions, got.information, got.counts, got.costs, got.residual_var),
            (want.motions, want.information, want.counts, want.costs, want.residual_var),
            strict=True,
        ):
            np.testing.assert_array_equal(a, b)
    v, w = gap_commands(commands[:3])
    with pytest.raises(ValueError, match="not prepared"):
        match_prepared_sequence(prepared, np.array([0, 11, 13]), v, w)
    with pytest.raises(ValueError, match="scan numbers"):
        match_prepared_sequence(prepared, np.array([0, 1, 99]), v, w)
    with pytest.raises(ValueError, match="one flag per scan"):
        prepare_scans(frames, geo, needed[:-1])
    with pytest.raises(ValueError, match="inf"):
        prepare_scans(frames, geo)

"""The benchmark's worlds (the suite, the held-out worlds, the transfers) and its data:
recordings of each world and the windows cut from them."""

from __future__ import annotations

import hashlib
import io as _io
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ...arrays import FloatArray
from ...io import atomic_write_bytes
from ...perception import (
    nearest_frames,
)
from ...worlds import OUWorld, OUWorldConfig, RobotWorld, RobotWorldConfig
from ...worlds.robot.config import FULL_CIRCLE_RAD

__all__ = [
    "DEFAULT_SUITE",
    "DEFAULT_TRANSFERS",
    "FOV_SUITE",
    "HELDOUT_SETS",
    "HELDOUT_SUITE",
    "HELDOUT_SUITE_2",
    "HELDOUT_SUITE_3",
    "HELDOUT_SUITE_4",
    "HELDOUT_SUITE_5",
    "HELDOUT_TRANSFERS",
    "HELDOUT_WORLDS",
    "MOUNTED_SUITE",
    "Recording",
    "Variant",
    "Window",
    "cut_windows",
    "record_variant",
]


# ----------------------------------------------------------------------------- worlds
@dataclass(frozen=True)
class Variant:
    """One world of the suite: a name, what it stands for, and its configuration."""

    name: str
    description: str
    world: RobotWorldConfig | OUWorldConfig


def _robot(**changes: Any) -> RobotWorldConfig:
    return replace(RobotWorldConfig(), **changes)


#: The suite.  The default robot world and eleven variants of it that differ in one or
#: two things users' robots differ in, and the OU world.  Fixed before any estimator was
#: run on it (``docs``: never tune the world to the method).
DEFAULT_SUITE: tuple[Variant, ...] = (
    Variant("default", "the default robot world: one furnished 8 x 6 m room", _robot()),
    Variant(
        "layouts",
        "the default room kind, a new furniture layout in every run",
        _robot(layout_seed=None),
    ),
    Variant(
        "large-room",
        "a 14 x 10 m room, 16 pieces of furniture, 5 moving obstacles, new layouts",
        _robot(
            room_size_m=(14.0, 10.0), n_static_obstacles=16, n_moving_obstacles=5, layout_seed=None
        ),
    ),
    Variant(
        "cluttered",
        "the 8 x 6 m room with 18 small pieces of furniture (0.1-0.3 m), new layouts",
        _robot(n_static_obstacles=18, static_obstacle_size_m=(0.1, 0.3), layout_seed=None),
    ),
    Variant(
        "crowd",
        "6 moving obstacles at 1.2 m/s (the default: 3 at 0.8 m/s)",
        _robot(n_moving_obstacles=6, obstacle_speed_m_s=1.2),
    ),
    Variant("static", "no moving obstacles: only the robot moves", _robot(n_moving_obstacles=0)),
    Variant(
        "turn",
        "the robot turns in place (0.6 rad/s plus its random steering)",
        _robot(robot_behaviour="turn", robot_turn_rate_rad_s=0.6),
    ),
    Variant(
        "stop-and-go",
        "the robot wanders and stands still (drives 4 s, stands 2 s on average)",
        _robot(robot_behaviour="stop-and-go"),
    ),
    Variant(
        "wall-follow",
        "the robot follows the walls 0.4 m from them",
        _robot(robot_behaviour="wall-follow"),
    ),
    Variant(
        "slow",
        "the robot at 0.5x speed (0.3 m/s), obstacles as default",
        _robot(robot_speed_m_s=0.3),
    ),
    Variant(
        "fast", "the robot at 2x speed (1.2 m/s), obstacles as default", _robot(robot_speed_m_s=1.2)
    ),
    Variant(
        "noisy",
        "range noise 5 cm (default 1 cm) and 10 % of the beams drop out on each scan",
        _robot(noise_sd_m=0.05, dropout_prob=0.1),
    ),
    Variant(
        "ou",
        "the synthetic OU world: 15 independent OU sensors (the paper's model)",
        OUWorldConfig(),
    ),
)

#: Robots whose LIDAR does not sit at the base's centre facing forward (``lidar_mount``),
#: each calibrated on itself with its mount given, as a robot's tf (a bag's /tf_static)
#: gives it: matched rows, no transfers (another robot is not a held-out world of the
#: default one).  Defined (2026-12-24, 12:40 UTC) before any estimator ran on them; run
#: first with the mount ignored (the model then had none: mean error within 3.1 %, but
#: CV at 30 s 0.011 / 0.032 / 0.049 and coverage 0.97 / 0.83 / 0.80), which is what
#: made the model take the mount; nothing was tuned on them.
MOUNTED_SUITE: tuple[Variant, ...] = (
    Variant(
        "mount-forward",
        "the LIDAR 15 cm ahead of the axle (a turn moves it sideways)",
        _robot(lidar_mount=(0.15, 0.0, 0.0)),
    ),
    Variant(
        "mount-lateral",
        "the LIDAR 12 cm to the left (a turn moves it along the track)",
        _robot(lidar_mount=(0.0, 0.12, 0.0)),
    ),
    Variant(
        "mount-rear",
        "the LIDAR 10 cm behind the axle, facing backwards",
        _robot(lidar_mount=(-0.1, 0.0, math.pi)),
    ),
)

#: Robots whose LIDAR does not see all round (``lidar_fov_rad``; beams 1 degree apart,
#: centred ahead, as a SICK LMS's 180 degrees or a Hokuyo's 270), each calibrated on
#: itself: matched rows, no transfers, as the mounted robots.  Defined (2026-12-24, 15:18
#: UTC) before any estimator ran on them; nothing was tuned on them.
FOV_SUITE: tuple[Variant, ...] = (
    Variant(
        "fov-270",
        "a 270-degree LIDAR, 271 beams (nothing seen behind the robot)",
        _robot(lidar_fov_rad=1.5 * math.pi, n_beams=271),
    ),
    Variant(
        "fov-180",
        "a 180-degree LIDAR, 181 beams (the front half only)",
        _robot(lidar_fov_rad=math.pi, n_beams=181),
    ),
)

#: Held-out pairs (calibration variant, test variant): a robot calibrated once in the
#: default world, then used where the world or its behaviour differ.  default -> slow /
#: fast is the robot's speed at 0.5x / 2x its calibration speed, obstacles unchanged.
DEFAULT_TRANSFERS: tuple[tuple[str, str], ...] = tuple(
    ("default", v.name) for v in DEFAULT_SUITE if v.name not in ("default", "ou")
)


#: Held-out worlds, tested only from the default calibration and never calibrated on.
#: Defined (2026-12-15, 15:30 UTC) after the scan-change model's settings were chosen and
#: before it or any other estimator was run on them: none of these worlds informed a
#: setting.  Each differs from the default in one or two things users' robots differ
#: in that the suite above does not vary.
HELDOUT_SUITE: tuple[Variant, ...] = (
    Variant(
        "small-room",
        "a 5 x 4 m room with 3 pieces of furniture and 2 moving obstacles, new layouts",
        _robot(
            room_size_m=(5.0, 4.0), n_static_obstacles=3, n_moving_obstacles=2, layout_seed=None
        ),
    ),
    Variant("scan-10hz", "the LIDAR scans at 10 Hz (the default: 20 Hz)", _robot(rate_hz=10.0)),
    Variant(
        "worn-wheels",
        "the base executes 90 % of its commanded speeds (worn wheels; commands unchanged)",
        _robot(actuation_scale=0.9),
    ),
    Variant(
        "busy-wall-follow",
        "wall-following among 6 moving obstacles at 1.2 m/s",
        _robot(robot_behaviour="wall-follow", n_moving_obstacles=6, obstacle_speed_m_s=1.2),
    ),
    Variant(
        "circling",
        "the robot wanders with a steady 0.4 rad/s turn added (it drives in loops)",
        _robot(robot_turn_rate_rad_s=0.4),
    ),
    Variant(
        "jerky-steering",
        "steering noise 1.0 rad/s with a 0.2 s correlation time (default 0.5 rad/s, 0.5 s)",
        _robot(steering_sd_rad_s=1.0, steering_time_s=0.2),
    ),
    Variant(
        "large-stop-and-go",
        "stop-and-go (drives 6 s, stands 3 s) at 0.4 m/s in a 14 x 10 m room, new layouts",
        _robot(
            robot_behaviour="stop-and-go",
            stop_and_go_mean_s=(6.0, 3.0),
            robot_speed_m_s=0.4,
            room_size_m=(14.0, 10.0),
            n_static_obstacles=16,
            layout_seed=None,
        ),
    ),
    Variant(
        "dusty-lidar",
        "range noise 3 cm and 30 % of the beams drop out on each scan",
        _robot(noise_sd_m=0.03, dropout_prob=0.3),
    ),
)

#: A second set of held-out worlds, defined (2026-12-15, 17:45 UTC) after the interval
#: rule v4 was chosen by looking at the first set's results and before any estimator was
#: run on these: the first set informed a setting, this one has not.  Tested only from
#: the default calibration.
HELDOUT_SUITE_2: tuple[Variant, ...] = (
    Variant(
        "corridor",
        "a 12 x 3 m corridor-like room with 4 pieces of furniture and 2 moving obstacles, new layouts",
        _robot(
            room_size_m=(12.0, 3.0), n_static_obstacles=4, n_moving_obstacles=2, layout_seed=None
        ),
    ),
    Variant(
        "big-furniture",
        "4 large pieces of furniture (0.5-0.9 m), new layouts",
        _robot(n_static_obstacles=4, static_obstacle_size_m=(0.5, 0.9), layout_seed=None),
    ),
    Variant(
        "slow-obstacles",
        "the 3 moving obstacles at 0.3 m/s (the default: 0.8 m/s)",
        _robot(obstacle_speed_m_s=0.3),
    ),
    Variant(
        "smooth-steering",
        "steering noise 0.25 rad/s with a 1.0 s correlation time (default 0.5 rad/s, 0.5 s)",
        _robot(steering_sd_rad_s=0.25, steering_time_s=1.0),
    ),
    Variant(
        "brisk-circling",
        "the robot at 0.9 m/s with a steady 0.2 rad/s turn added",
        _robot(robot_speed_m_s=0.9, robot_turn_rate_rad_s=0.2),
    ),
    Variant(
        "scan-15hz-noisy",
        "the LIDAR scans at 15 Hz with 2 cm range noise",
        _robot(rate_hz=15.0, noise_sd_m=0.02),
    ),
    Variant(
        "wall-follow-far",
        "the robot follows the walls 0.8 m from them",
        _robot(robot_behaviour="wall-follow", wall_distance_m=0.8),
    ),
)

#: A third set, defined (2026-12-24, 02:00 UTC) before any estimator ran on it, to test
#: an interval rule (a check of the scans beside the movement, with narrowing inside
#: both) against v4; neither that rule nor v4 was changed by its results.  It found one
#: failure of every rule, ``short-range`` (misses reported as the 5 m maximum read as
#: points, -5 % at 2-5 s), which chose the fix that reads frames with their own
#: LIDAR's limit (``range_max``): for that world it is no longer a clean test.
HELDOUT_SUITE_3: tuple[Variant, ...] = (
    Variant(
        "big-obstacles",
        "the 3 moving obstacles 0.4 m in radius (default 0.25 m)",
        _robot(moving_obstacle_radius_m=0.4),
    ),
    Variant("short-range", "a short-range LIDAR: 5 m (default 12 m)", _robot(range_max_m=5.0)),
    Variant("nan-misses", "readings beyond the range are NaN, not the maximum", _robot(miss="nan")),
    Variant(
        "fast-obstacles",
        "the 3 moving obstacles at 1.6 m/s (default 0.8)",
        _robot(obstacle_speed_m_s=1.6),
    ),
    Variant(
        "quick-steering",
        "steering noise 0.5 rad/s with a 0.25 s correlation time (default 0.5 s)",
        _robot(steering_time_s=0.25),
    ),
    Variant(
        "slow-circling",
        "the robot at 0.45 m/s with a steady 0.3 rad/s turn added",
        _robot(robot_speed_m_s=0.45, robot_turn_rate_rad_s=0.3),
    ),
    Variant(
        "bigger-robot", "a robot 0.35 m in radius (default 0.2 m)", _robot(robot_radius_m=0.35)
    ),
    Variant(
        "noisy-large-room",
        "a 14 x 10 m room (16 pieces, 5 obstacles, new layouts), 2 cm noise, 5 % dropouts",
        _robot(
            room_size_m=(14.0, 10.0),
            n_static_obstacles=16,
            n_moving_obstacles=5,
            layout_seed=None,
            noise_sd_m=0.02,
            dropout_prob=0.05,
        ),
    ),
)

#: A fourth set, defined (2026-12-24, 05:20 UTC) before any estimator ran on it, to test
#: an interval rule (kappa growing with a window's posterior sd beyond the calibration's,
#: narrowing inside the movement range) against v4; neither was changed by its results,
#: and that rule was not kept.
HELDOUT_SUITE_4: tuple[Variant, ...] = (
    Variant(
        "noisy-cluttered",
        "1.5 cm beam noise and 2 % dropouts, 12 pieces of furniture",
        _robot(noise_sd_m=0.015, dropout_prob=0.02, n_static_obstacles=12),
    ),
    Variant(
        "brisk-crowd",
        "the robot at 0.9 m/s among 6 moving obstacles",
        _robot(robot_speed_m_s=0.9, n_moving_obstacles=6),
    ),
    Variant(
        "wide-room-few",
        "a 12 x 9 m room with 4 pieces of furniture (new layouts)",
        _robot(room_size_m=(12.0, 9.0), n_static_obstacles=4, layout_seed=None),
    ),
    Variant(
        "slow-steering",
        "steering noise with a 1.5 s correlation time (default 0.5 s)",
        _robot(steering_time_s=1.5),
    ),
    Variant(
        "dusty-fast",
        "5 % dropouts, the robot at 0.8 m/s",
        _robot(dropout_prob=0.05, robot_speed_m_s=0.8),
    ),
    Variant(
        "wall-follow-slow",
        "wall-following at 0.4 m/s",
        _robot(robot_behaviour="wall-follow", robot_speed_m_s=0.4),
    ),
    Variant(
        "small-robot-obstacles",
        "a robot 0.12 m in radius, moving obstacles 0.15 m",
        _robot(robot_radius_m=0.12, moving_obstacle_radius_m=0.15),
    ),
)

#: A fifth set, defined (2026-12-24, 06:27 UTC) before any estimator ran on it, to test
#: a change of the scan-change model (a covariance term in the commands' change between
#: frames, v7) against v4; neither was changed by its results, and v7 was not kept.
HELDOUT_SUITE_5: tuple[Variant, ...] = (
    Variant(
        "steering-035",
        "steering noise 0.7 rad/s with a 0.35 s correlation time",
        _robot(steering_sd_rad_s=0.7, steering_time_s=0.35),
    ),
    Variant(
        "crowded-corridor",
        "a 10 x 3 m corridor with 4 moving obstacles (new layouts)",
        _robot(
            room_size_m=(10.0, 3.0), n_static_obstacles=3, n_moving_obstacles=4, layout_seed=None
        ),
    ),
    Variant(
        "fast-wall-follow",
        "wall-following at 0.9 m/s",
        _robot(robot_behaviour="wall-follow", robot_speed_m_s=0.9),
    ),
    Variant(
        "noisy-slow",
        "3 cm noise, the robot at 0.4 m/s",
        _robot(noise_sd_m=0.03, robot_speed_m_s=0.4),
    ),
    Variant(
        "medium-room-clutter",
        "a 10 x 8 m room with 14 pieces (new layouts)",
        _robot(room_size_m=(10.0, 8.0), n_static_obstacles=14, layout_seed=None),
    ),
    Variant(
        "circling-06",
        "a steady 0.6 rad/s turn added at the default speed",
        _robot(robot_turn_rate_rad_s=0.6),
    ),
)

#: The held-out sets in the order they were defined: a new set is one more tuple here.
HELDOUT_SETS: tuple[tuple[Variant, ...], ...] = (
    HELDOUT_SUITE,
    HELDOUT_SUITE_2,
    HELDOUT_SUITE_3,
    HELDOUT_SUITE_4,
    HELDOUT_SUITE_5,
)
#: Every held-out world, set by set.
HELDOUT_WORLDS: tuple[Variant, ...] = tuple(v for one in HELDOUT_SETS for v in one)
#: Every held-out world is tested from the default calibration only.
HELDOUT_TRANSFERS: tuple[tuple[str, str], ...] = tuple(("default", v.name) for v in HELDOUT_WORLDS)


# ----------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Recording:
    """One recorded run: timestamps [n] (s), frames [n, M], and for the robot its velocity
    commands [n, 2] (``COMMAND_NAMES``), the beam angles [M] (rad, the LIDAR's frame), the
    LIDAR's range limit (m; readings there are misses) and where the LIDAR sits on the
    base (``RobotWorldConfig.lidar_mount``: what a robot's tf says)."""

    timestamps: FloatArray
    frames: FloatArray
    commands: FloatArray | None = None
    beam_angles: FloatArray | None = None
    range_max: float = math.inf
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Window:
    """What an estimator sees of one test interval.

    ``frames`` [N, M] are the N real frames nearest an even grid of the window and
    ``commands`` [N, 2] the robot's commands at those frames (None without commands).
    ``true_s`` is the time between the first and the last of them.  ``n_recorded``,
    the number of frames the window holds, is a clock: only the counting baseline reads it.
    """

    frames: FloatArray
    commands: FloatArray | None
    beam_angles: FloatArray | None
    true_s: float
    run: int
    n_recorded: int
    range_max: float = math.inf
    key: tuple[str, float, int] = ("", 0.0, 0)
    """(test variant, interval, index): the same window whatever the calibration, so that
    estimators may keep what they compute from it once."""


def _seed(seed: int, name: str, role: int, index: int) -> int:
    """A 32-bit seed for recording ``index`` of ``role`` (0 calibration, 1 test) of a variant."""
    ss = np.random.SeedSequence([seed, zlib.crc32(name.encode()), role, index])
    return int(ss.generate_state(1)[0])


#: config fields added after the cache's keys were fixed, and their defaults: a world at
#: the default is keyed as before the field existed, so earlier recordings stay valid
_KEYED_SINCE = {"lidar_mount": (0.0, 0.0, 0.0), "lidar_fov_rad": FULL_CIRCLE_RAD}


def _world_key(variant: Variant) -> str:
    text = repr(variant.world)
    for name, default in _KEYED_SINCE.items():
        if getattr(variant.world, name, None) == default:
            text = text.replace(f", {name}={default!r}", "", 1)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _lidar_mount(world: RobotWorldConfig | OUWorldConfig) -> tuple[float, float, float]:
    if isinstance(world, RobotWorldConfig):
        x, y, yaw = (float(v) for v in world.lidar_mount)
        return (x, y, yaw)
    return (0.0, 0.0, 0.0)


def _range_max(world: RobotWorldConfig | OUWorldConfig) -> float:
    return float(world.range_max_m) if isinstance(world, RobotWorldConfig) else math.inf


def record_variant(
    variant: Variant,
    seeds: Sequence[int],
    duration_s: float,
    warmup_s: float,
    cache_dir: Path | None = None,
) -> list[Recording]:
    """One recording per seed (reset, warm-up dropped, ``duration_s`` recorded).

    With ``cache_dir`` the recordings are read from / written to
    ``cache_dir/recordings`` (npz, float64: a cached recording is the same bits).
    """
    world_cfg = variant.world
    out: list[Recording] = []
    robot: RobotWorld | None = None
    synthetic: OUWorld | None = None
    for seed in seeds:
        path = None
        if cache_dir is not None:
            key = f"{variant.name}-{_world_key(variant)}-{seed}-{duration_s:g}-{warmup_s:g}.npz"
            path = Path(cache_dir) / "recordings" / key
            if path.exists():
                with np.load(path) as data:
                    out.append(
                        Recording(
                            data["t"],
                            data["frames"],
                            data["commands"] if "commands" in data else None,
                            data["beam_angles"] if "beam_angles" in data else None,
                            _range_max(world_cfg),
                            _lidar_mount(world_cfg),
                        )
                    )
                continue
        if isinstance(world_cfg, RobotWorldConfig):
            robot = robot or RobotWorld(world_cfg)
            ((t, frames, commands),) = robot.record_with_commands([seed], duration_s, warmup_s)
            rec = Recording(
                t, frames, commands, robot.beam_angles.copy(), robot.range_max,
                _lidar_mount(world_cfg),
            )  # fmt: skip
        else:
            synthetic = synthetic or world_cfg.build()
            synthetic.reset(seed)
            if warmup_s > 0:
                synthetic.advance(warmup_s)
            t, frames = synthetic.advance(duration_s)
            rec = Recording(t, frames)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            arrays: dict[str, FloatArray] = {"t": rec.timestamps, "frames": rec.frames}
            if rec.commands is not None:
                arrays["commands"] = rec.commands
            if rec.beam_angles is not None:
                arrays["beam_angles"] = rec.beam_angles
            buf = _io.BytesIO()
            np.savez(buf, **arrays)  # type: ignore[arg-type]
            atomic_write_bytes(path, buf.getvalue())
        out.append(rec)
    return out


def cut_windows(
    runs: Sequence[Recording], tau_s: float, count: int, n_frames: int, name: str = ""
) -> list[Window]:
    """``count`` windows of ``tau_s`` seconds spread evenly over the runs (the same number
    from each, up to one), starting and ending on recorded frames, each reduced to the
    ``n_frames`` real frames nearest an even grid."""
    per_run = [count // len(runs) + (i < count % len(runs)) for i in range(len(runs))]
    out: list[Window] = []
    for r, (rec, k) in enumerate(zip(runs, per_run, strict=True)):
        t = rec.timestamps
        dt = float(np.median(np.diff(t)))
        span = round(tau_s / dt)  # frames gaps in the window
        last_start = t.size - 1 - span
        if last_start < 0:
            raise ValueError(f"test recordings of {t[-1] - t[0]:g} s are too short for {tau_s:g} s")
        for lo in (int(v) for v in np.rint(np.linspace(0, last_start, k))):
            hi = lo + span + 1
            idx = lo + nearest_frames(hi - lo, n_frames)
            out.append(
                Window(
                    frames=rec.frames[idx],
                    commands=None if rec.commands is None else rec.commands[idx],
                    beam_angles=rec.beam_angles,
                    true_s=float(t[idx[-1]] - t[idx[0]]),
                    run=r,
                    n_recorded=hi - lo,
                    range_max=rec.range_max,
                    key=(name, float(tau_s), len(out)),
                )
            )
    return out

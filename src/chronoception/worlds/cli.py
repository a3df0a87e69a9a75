"""``chronoception simulate``: record a sensor log from a simulated world.

Registered by ``chronoception.cli`` beside the other stage commands. The worlds'
registry gives the help (the default world and every registered one); a world is
built, and its module imported, when the command runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from ..cli_options import CLIError, component_option, output_file, seed_option

__all__ = ["simulate_command"]


def _world_names() -> tuple[str, str]:
    """(the default world, help listing every registered world)."""
    from ..learning.config import TrainingConfig
    from . import WORLDS

    return WORLDS.default_name(TrainingConfig, "world"), f"World: {WORLDS.describe()}."


_DEFAULT_WORLD, _WORLD_HELP = _world_names()


def simulate_command(
    out: Annotated[
        Path,
        output_file(
            "Log to write: .csv, .npz, .parquet, or .mcap/.db3 for a ROS 2 bag "
            "(run.mcap -> bag directory run/ with run/run.mcap)."
        ),
    ],
    world: Annotated[str, typer.Option("--world", help=_WORLD_HELP)] = _DEFAULT_WORLD,
    world_option: Annotated[
        list[str] | None,
        component_option(
            "world",
            "-w",
            "ou: n_sensors=6, rate_hz=20, kernel_spec=ou2:rates=0.5/3,scales=1/0.5,noise=0.3; "
            "robot: n_beams=24, robot_speed_m_s=0.3; any world: sensor_step=K (every K-th "
            "sensor)",
        ),
    ] = None,
    duration: Annotated[float, typer.Option(help="Recording length in seconds.")] = 60.0,
    seed: Annotated[int, seed_option("Random seed.")] = 0,
) -> None:
    """Record a sensor log (with timestamps) from a simulated world."""
    from ..io import write_log, write_rosbag
    from ..registry import parse_assignments
    from . import WORLDS, make_world_config

    if not (duration > 0 and np.isfinite(duration)):
        raise CLIError(f"--duration must be > 0, got {duration}")
    name = WORLDS.canonical(world)
    values = parse_assignments(world_option or [], "--world-option")
    w = make_world_config(name, values, text=True).build()
    suffix = out.suffix.lower()
    w.reset(seed)
    t, frames, commands = _record(w, duration)
    if t.size < 2:
        raise CLIError("the recording has fewer than two scans; increase --duration or rate_hz")
    out.parent.mkdir(parents=True, exist_ok=True)
    scan, mount = _laser_scan(w), _lidar_mount_of(w)
    if suffix in (".mcap", ".db3"):
        target = out.with_suffix("")
        write_rosbag(
            target,
            frames,
            t,
            angle_min=scan[0] if scan else -np.pi,
            angle_max=scan[1] if scan else np.pi,
            range_min=scan[2] if scan else float(np.nanmin(frames)),
            range_max=scan[3] if scan else float(np.nanmax(frames)),
            storage="mcap" if suffix == ".mcap" else "sqlite3",
            commands=commands,
            lidar_mount=mount,
        )
        where = f"ROS 2 bag {target}/ ({target / (target.name + suffix)})"
    else:
        keeps = suffix in (".npz", ".parquet")  # a CSV has nowhere to put the LIDAR's
        lidar = (scan[0], scan[1], scan[3]) if scan and keeps else None
        names = [f"s{i}" for i in range(w.n_sensors)]
        kept_mount = mount if keeps else None
        write_log(out, frames, t, names, commands=commands, lidar=lidar, lidar_mount=kept_mount)
        where = str(out)
    extra = " and the robot's velocity commands" if commands is not None else ""
    typer.echo(
        f"wrote {where}: {t.size} frames x {w.n_sensors} sensors over {t[-1]:.3g} s{extra} "
        f"({name} world, seed {seed})"
    )
    if commands is not None and scan is not None and suffix == ".csv":
        typer.echo(
            f"  the LIDAR's beams (for calibrate --lidar): "
            f"{scan[0]!r},{scan[1]!r},{scan[3]!r}"  # shortest text that reads back exactly
        )
        if mount is not None:
            typer.echo(
                "  where the LIDAR sits (for calibrate --lidar-mount): "
                f"{mount[0]!r},{mount[1]!r},{mount[2]!r}"
            )


def _record(world: Any, duration: float) -> tuple[Any, Any, Any]:
    """(timestamps, frames, commands or None): a robot's commands come with its scans."""
    from . import RobotWorld, SensorSubsetWorld

    inner, kept = (
        (world.world, world.sensors) if isinstance(world, SensorSubsetWorld) else (world, None)
    )
    if not isinstance(inner, RobotWorld):
        t, frames = world.advance(duration)
        return t, frames, None
    t, frames, commands = inner.advance_with_commands(duration)
    return t, (frames if kept is None else frames[:, list(kept)]), commands


def _laser_scan(world: Any) -> tuple[float, float, float, float] | None:
    """(angle_min, angle_max, range_min, range_max) of a LIDAR world's beams read, if any."""
    from . import RobotWorld, SensorSubsetWorld

    inner, kept = (
        (world.world, world.sensors) if isinstance(world, SensorSubsetWorld) else (world, None)
    )
    if not isinstance(inner, RobotWorld):
        return None
    angles = inner.beam_angles if kept is None else inner.beam_angles[kept]
    return float(angles[0]), float(angles[-1]), float(inner.range_min), float(inner.range_max)


def _lidar_mount_of(world: Any) -> tuple[float, float, float] | None:
    """A robot world's ``lidar_mount`` when it is not at the centre facing forward (a
    bag then says where the LIDAR sits, in /tf_static, and an .npz or .parquet log
    beside its beams), else None."""
    from . import RobotWorld, SensorSubsetWorld

    inner = world.world if isinstance(world, SensorSubsetWorld) else world
    if not isinstance(inner, RobotWorld):
        return None
    x, y, yaw = (float(v) for v in inner.config.lidar_mount)
    return None if (x, y, yaw) == (0.0, 0.0, 0.0) else (x, y, yaw)

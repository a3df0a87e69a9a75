"""The world protocol (anything that records sensor frames as time passes), the world
config protocol (a dataclass whose ``build()`` makes a world), the :data:`WORLDS` registry
and the generic sensor subset (read every k-th sensor of any world)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np

from ..arrays import FloatArray, Int64Array
from ..registry import ConfigField, Registry, config_fields

__all__ = [
    "WORLDS",
    "FixedRateWorld",
    "SensorSubsetConfig",
    "SensorSubsetWorld",
    "World",
    "WorldConfig",
    "make_world_config",
    "record_runs",
    "record_runs_with",
    "world_fields",
]


@runtime_checkable
class World(Protocol):
    """A source of sensor frames recorded at a fixed rate.

    ``advance(duration_s)`` moves the world forward and returns the timestamps
    [n] (seconds since ``reset``) and frames [n, M] of the scans taken in that
    time; calls continue one process, so consecutive calls tile time.
    """

    @property
    def n_sensors(self) -> int: ...

    @property
    def rate_hz(self) -> float: ...

    def reset(self, seed: int | np.random.Generator | None = None) -> None: ...

    def advance(self, duration_s: float) -> tuple[FloatArray, FloatArray]: ...


@runtime_checkable
class WorldConfig(Protocol):
    """A world's parameters (a frozen dataclass, every field with a default); ``build()``
    makes a new, not yet reset, :class:`World`. Register it in :data:`WORLDS` and every
    command, the sweep options and the trainer can use it by name."""

    def build(self) -> World: ...


class FixedRateWorld:
    """What the built-in worlds share: M sensors scanned at ``rate_hz``, scan k taken at
    t = k / rate_hz since the last reset. A subclass sets ``_n_sensors`` and ``_rate_hz``,
    calls :meth:`_restart_clock` in ``reset`` and :meth:`_scans_until` in ``advance``."""

    _n_sensors: int
    _rate_hz: float

    @property
    def n_sensors(self) -> int:
        """M, the number of sensors (a robot's LIDAR beams)."""
        return self._n_sensors

    @property
    def rate_hz(self) -> float:
        """Scan rate (Hz)."""
        return self._rate_hz

    def _restart_clock(self) -> None:
        self._state_time = 0.0  # the world's time since reset (s)
        self._next_index = 0  # index of the next scan, taken at next_index / rate_hz

    def _scans_until(self, end: float) -> Int64Array:
        """Indices k of the scans from the next one to time ``end``, now taken: k / rate
        <= end (small tolerance for rounding). The caller sets ``_state_time = end``."""
        last = math.floor(end * self._rate_hz + 1e-9)
        idx = np.arange(self._next_index, last + 1)
        self._next_index = last + 1
        return idx


#: Every world the commands and sweeps know by name: ``WORLDS.names()``, ``WORLDS["ou"]``.
WORLDS: Registry[WorldConfig] = Registry("world")


class SensorSubsetWorld:
    """A world that reports only some of another world's sensors (e.g. LIDAR beams).

    Parameters
    ----------
    world : World
        The full world (its dynamics and randomness are unchanged).
    sensors : sequence of int
        Indices of the sensors kept, in order.
    """

    def __init__(self, world: World, sensors: tuple[int, ...]) -> None:
        if not sensors:
            raise ValueError("'sensors' must name at least one sensor")
        if min(sensors) < 0 or max(sensors) >= world.n_sensors:
            raise ValueError(
                f"'sensors' must be indices in [0, {world.n_sensors}), got {min(sensors)}.."
                f"{max(sensors)}"
            )
        self.world = world
        self.sensors = np.asarray(sensors, dtype=np.intp)

    @property
    def n_sensors(self) -> int:
        """Number of sensors kept."""
        return int(self.sensors.size)

    @property
    def rate_hz(self) -> float:
        """The full world's frame rate (Hz)."""
        return self.world.rate_hz

    def reset(self, seed: int | np.random.Generator | None = None) -> None:
        """Reset the full world."""
        self.world.reset(seed)

    def advance(self, duration_s: float) -> tuple[FloatArray, FloatArray]:
        """Advance the full world; frames of the kept sensors only."""
        timestamps, frames = self.world.advance(duration_s)
        return timestamps, np.ascontiguousarray(frames[:, self.sensors])


@dataclass(frozen=True)
class SensorSubsetConfig:
    """Any world read through every ``sensor_step``-th of its sensors (0, k, 2k, ...).

    The generic sensor subset: the robot reading 25 of its 365 LIDAR beams is
    ``SensorSubsetConfig(RobotWorldConfig(), sensor_step=15)`` (paper appendix: "of
    those 365 usually only around 15 were needed"). Commands and sweeps set it for any
    world as the world option ``sensor_step``.
    """

    world: WorldConfig
    """The full world."""
    sensor_step: int = 1
    """Read sensors 0, k, 2k, ... of the full world (1: every sensor)."""

    def __post_init__(self) -> None:
        if not isinstance(self.world, WorldConfig):
            raise ValueError(
                f"world must be a world config (with build()), got {type(self.world).__name__}"
            )
        step = self.sensor_step
        if not (isinstance(step, int) and not isinstance(step, bool) and step >= 1):
            raise ValueError(f"sensor_step must be an integer >= 1, got {step!r}")

    def build(self) -> SensorSubsetWorld:
        """The full world (new, not yet reset) reporting every ``sensor_step``-th sensor."""
        world = self.world.build()
        if self.sensor_step > world.n_sensors:
            raise ValueError(
                f"sensor_step must be in [1, {world.n_sensors}] (the world's sensors), "
                f"got {self.sensor_step}"
            )
        return SensorSubsetWorld(world, tuple(range(0, world.n_sensors, self.sensor_step)))


def world_fields(name: str) -> tuple[ConfigField, ...]:
    """The options of world ``name``: its config's fields, then ``sensor_step``."""
    return (*WORLDS[name].fields, *config_fields(SensorSubsetConfig))


def make_world_config(
    name: str, values: Mapping[str, Any] | None = None, *, text: bool = False
) -> WorldConfig:
    """World ``name``'s config with ``values`` set (strings parsed if ``text``); the option
    ``sensor_step`` > 1 wraps it in a :class:`SensorSubsetConfig`. One-line ``ValueError``
    for an unknown name, option or value."""
    options = dict(values or {})
    entry = WORLDS[name]
    step = options.pop("sensor_step", None)
    world = WORLDS.make(entry.name, options, text=text)
    if step is None:
        return world
    (field,) = config_fields(SensorSubsetConfig)
    where = f"world {entry.name!r}: sensor_step"
    step = field.parse(step, where) if text else field.check(step, where)
    if step == 1:
        return world
    subset = SensorSubsetConfig(world, sensor_step=int(step))  # type: ignore[arg-type]
    subset.build()  # sensor_step must fit the world's sensors: fail now, not in a worker
    return subset


def record_runs(
    world: World,
    seeds: Iterable[int | np.random.Generator],
    duration_s: float,
    warmup_s: float = 0.0,
) -> list[tuple[FloatArray, FloatArray]]:
    """One recording (timestamps, frames) of ``duration_s`` per seed, each after a reset
    with that seed and ``warmup_s`` seconds dropped (a world just reset, e.g. a robot and
    obstacles placed at random, need not yet look like one that has been running)."""
    return record_runs_with(world.advance, world, seeds, duration_s, warmup_s)


_Recording = TypeVar("_Recording")


def record_runs_with(
    record: Callable[[float], _Recording],
    world: World,
    seeds: Iterable[int | np.random.Generator],
    duration_s: float,
    warmup_s: float = 0.0,
) -> list[_Recording]:
    """:func:`record_runs` with ``record(duration_s)`` (a method of ``world``, e.g. one that
    also returns the robot's commands) making each recording instead of ``world.advance``."""
    runs = []
    for seed in seeds:
        world.reset(seed)
        if warmup_s > 0:
            world.advance(warmup_s)
        runs.append(record(duration_s))
    return runs

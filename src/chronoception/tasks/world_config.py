"""Configuration of the world whose sensor frames the task delivers.

Two specs, both frozen dataclasses with ``build()`` (a new, not yet reset,
:class:`~chronoception.worlds.World`), ``n_sensors`` and ``rate_hz``:

* :class:`SyntheticWorld` -- exact draws of the OU model (the paper's assumption, eq. (4));
* :class:`RobotWorldSpec` -- the MuJoCo robot with its 365-beam LIDAR, of which a subset
  of beams is read (paper appendix: "of those 365 usually only around 15 were needed").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from chronoception.perception import OUKernel
from chronoception.worlds import RobotWorld, RobotWorldConfig, SyntheticOUWorld, World

__all__ = ["BeamSubsetWorld", "RobotWorldSpec", "SyntheticWorld", "WorldSpec"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SyntheticWorld:
    """The synthetic OU world (paper assumption, eq. (4)); defaults: paper's tab:hypEst."""

    rate: float = 0.65
    """OU rate lambda [1/s] (paper appendix: 0.65)."""
    noise: float = 0.2
    """Observation noise sd sigma (paper appendix: 0.2)."""
    scale: float = 1.0
    """OU amplitude a (the paper fixes 1 on standardised data)."""
    n_sensors: int = 15
    """M: sensors read (paper: ~15 of 365 LIDAR beams were enough)."""
    rate_hz: float = 20.0
    """Scan rate [Hz] (a typical 2-D LIDAR's 10-40 Hz). A k-step interval then holds
    6k + 1 real frames (7 to 49), all used by the GP timer's N = 60. Higher rates give
    more frames and a sharper estimate but cost more world time per step."""

    name: ClassVar[str] = "ou"

    def __post_init__(self) -> None:
        for label, value in (("rate", self.rate), ("scale", self.scale), ("rate_hz", self.rate_hz)):
            if not value > 0.0:
                raise ValueError(f"world {label} must be > 0, got {value}")
        if not self.noise >= 0.0:
            raise ValueError(f"world noise must be >= 0, got {self.noise}")
        if self.n_sensors < 1:
            raise ValueError(f"world n_sensors must be >= 1, got {self.n_sensors}")

    @property
    def kernel(self) -> OUKernel:
        """The true OU kernel of every sensor."""
        return OUKernel(rate=self.rate, noise=self.noise, scale=self.scale)

    def build(self) -> SyntheticOUWorld:
        """A new (not yet reset) world."""
        return SyntheticOUWorld(kernel=self.kernel, n_sensors=self.n_sensors, rate_hz=self.rate_hz)


class BeamSubsetWorld:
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
class RobotWorldSpec:
    """The simulated robot (MuJoCo, 2-D LIDAR), reading every ``beam_step``-th beam.

    The room's furniture is fixed by ``config.layout_seed`` (default 0), so every agent
    senses the same room from its own start pose and motion (seeded at reset): one
    calibration recorded in that room serves every agent (GP timing with a shared
    :class:`~chronoception.perception.Calibration`).
    """

    config: RobotWorldConfig = field(default_factory=RobotWorldConfig)
    """The robot world (default: 8 x 6 m room, 365 beams at 20 Hz, 3 moving obstacles)."""
    beam_step: int = 15
    """Read beams 0, beam_step, 2 beam_step, ... (15: 25 of the paper's 365 beams, about
    the "15 needed" of the paper's appendix after calibration screening)."""

    name: ClassVar[str] = "robot"

    def __post_init__(self) -> None:
        if not isinstance(self.config, RobotWorldConfig):
            raise ValueError(f"config must be a RobotWorldConfig, got {type(self.config).__name__}")
        if not (isinstance(self.beam_step, int) and 1 <= self.beam_step <= self.config.n_beams):
            raise ValueError(
                f"beam_step must be an integer in [1, {self.config.n_beams}], got {self.beam_step!r}"
            )

    @property
    def beams(self) -> tuple[int, ...]:
        """Indices of the beams read."""
        return tuple(range(0, self.config.n_beams, self.beam_step))

    @property
    def n_sensors(self) -> int:
        """M: beams read."""
        return len(self.beams)

    @property
    def rate_hz(self) -> float:
        """LIDAR scan rate (Hz)."""
        return float(self.config.rate_hz)

    def build(self) -> BeamSubsetWorld:
        """A new (not yet reset) robot world reporting the chosen beams."""
        return BeamSubsetWorld(RobotWorld(self.config), self.beams)


#: Any world spec the trainer accepts.
WorldSpec = SyntheticWorld | RobotWorldSpec

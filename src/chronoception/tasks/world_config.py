"""Configuration of the world whose sensor frames the task delivers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from chronoception.perception import OUKernel
from chronoception.worlds import SyntheticOUWorld

__all__ = ["SyntheticWorld"]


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

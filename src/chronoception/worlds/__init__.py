"""Worlds: where sensor frames come from (synthetic OU world; robot and replayed logs later)."""

from .base import World
from .synthetic import SyntheticOUWorld, sample_ou_frames

__all__ = ["SyntheticOUWorld", "World", "sample_ou_frames"]

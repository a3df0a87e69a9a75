"""The Gymnasium ids of the interval-timing variants, and their registration.

Three variants, each saying what it tests (README, "Gymnasium environments"):

* ``chronoception/IntervalTiming-v0`` -- the paper's task unchanged (0.3 s steps, one cue
  per step): solved by counting steps, kept for reproduction;
* ``chronoception/IntervalTimingHiddenClock-v0`` -- the hidden clock: the interval passes
  in one step and the second tone shows the same number of frames whatever its duration,
  so only the sensed world (the paper's OU model) tells the time;
* ``chronoception/IntervalTimingHiddenClockRobot-v0`` -- the same on the simulated robot.

This module is light: it imports Gymnasium only to register, so ``import chronoception``
stays quick. Gymnasium 1.0 removed the ``gymnasium.envs`` entry-point plugins (its
release notes, "Removing the plugin system"), so a package cannot register itself on
``import gymnasium`` alone. Instead ``import chronoception`` registers every variant at
once if Gymnasium is already imported, or else the moment it is
(:func:`register_when_gymnasium_is_imported`); ``gym.make("chronoception:<id>")`` imports
the package for you; ``import chronoception.tasks`` registers explicitly.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

__all__ = [
    "ENV_ID",
    "ENV_SPECS",
    "HIDDEN_CLOCK_ENV_ID",
    "HIDDEN_CLOCK_ROBOT_ENV_ID",
    "PAPER_ENV_ID",
    "EnvVariant",
    "register_envs",
    "register_when_gymnasium_is_imported",
]

PAPER_ENV_ID = "chronoception/IntervalTiming-v0"
HIDDEN_CLOCK_ENV_ID = "chronoception/IntervalTimingHiddenClock-v0"
HIDDEN_CLOCK_ROBOT_ENV_ID = "chronoception/IntervalTimingHiddenClockRobot-v0"
#: the paper's variant under its first name (``chronoception.tasks.ENV_ID``)
ENV_ID = PAPER_ENV_ID

#: the paper's safety truncation (``TaskConfig.max_episode_steps``), on every spec
MAX_EPISODE_STEPS = 100

#: the learning agents' robot of ``chronoception reproduce --world robot`` (it stands and
#: scans its room by turning in place, reading 9 of its 365 beams); see
#: ``experiments.time_estimation.task_robot_world`` (a test keeps the two equal)
REPRODUCE_ROBOT_OPTIONS: dict[str, Any] = {
    "robot_speed_m_s": 0.0,
    "robot_turn_rate_rad_s": 0.5,
    "sensor_step": 45,
}


@dataclass(frozen=True)
class EnvVariant:
    """One registered variant: its id, entry points, keyword arguments and purpose."""

    id: str
    entry_point: str
    vector_entry_point: str
    description: str
    kwargs: dict[str, Any] = field(default_factory=dict)


ENV_SPECS: tuple[EnvVariant, ...] = (
    EnvVariant(
        PAPER_ENV_ID,
        "chronoception.tasks.env:IntervalTimingEnv",
        "chronoception.tasks.vector:make_interval_timing_vector_env",
        "the paper's task unchanged: intervals of 1-8 steps of 0.3 s, a cue every step "
        "(a step counter solves it)",
    ),
    EnvVariant(
        HIDDEN_CLOCK_ENV_ID,
        "chronoception.tasks.env:HiddenClockIntervalTimingEnv",
        "chronoception.tasks.vector:make_hidden_clock_vector_env",
        "the hidden clock on the paper's OU world: the interval is one step and the second "
        "tone shows N frames whatever its duration (a step counter is at chance)",
    ),
    EnvVariant(
        HIDDEN_CLOCK_ROBOT_ENV_ID,
        "chronoception.tasks.env:HiddenClockRobotIntervalTimingEnv",
        "chronoception.tasks.vector:make_hidden_clock_robot_vector_env",
        "the hidden clock on the simulated robot (reproduce's: turning in place, 9 beams)",
    ),
)


def register_envs(ids: Sequence[str] | None = None) -> None:
    """Register the variants (all, or ``ids``) with Gymnasium; already registered ones are
    left as they are."""
    import gymnasium as gym

    for variant in ENV_SPECS:
        if (ids is not None and variant.id not in ids) or variant.id in gym.registry:
            continue
        gym.register(
            id=variant.id,
            entry_point=variant.entry_point,
            vector_entry_point=variant.vector_entry_point,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs=dict(variant.kwargs),
        )


class _RegisterAfterImport(importlib.abc.Loader):
    """Runs Gymnasium's own loader, then registers the variants."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self._loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        register_envs()

    def __getattr__(self, name: str) -> Any:  # get_resource_reader, is_package, ...
        return getattr(self._loader, name)


class _GymnasiumImportHook(importlib.abc.MetaPathFinder):
    """Finds ``gymnasium`` once, through the other finders, and wraps its loader."""

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname != "gymnasium":
            return None
        _remove_hook()
        spec = importlib.util.find_spec(fullname)
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisterAfterImport(spec.loader)
        return spec


def _remove_hook() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _GymnasiumImportHook)]


def register_when_gymnasium_is_imported() -> None:
    """Register the variants now if Gymnasium is imported, else as soon as it is.

    Called by ``import chronoception``: it costs one entry in ``sys.meta_path`` until
    Gymnasium is imported (then the entry removes itself) and never imports Gymnasium.
    """
    if "gymnasium" in sys.modules:
        register_envs()
    elif not any(isinstance(f, _GymnasiumImportHook) for f in sys.meta_path):
        sys.meta_path.insert(0, _GymnasiumImportHook())

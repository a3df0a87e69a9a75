"""Vector entry points of the registered variants (``gym.make_vec(id, num_envs)``).

Each sub-environment builds its own world from the keyword arguments (deep-copied per
sub-environment, so nothing is shared between them) and is wrapped in the spec's
``TimeLimit``; sub-environment ``i`` of ``reset(seed=s)`` is seeded ``s + i``, as in
Gymnasium's own vector environments. The result is a ``SyncVectorEnv``, so its
observations equal ``gym.make_vec(id, num_envs, vectorization_mode="sync")`` and
``"async"`` for the same seeds (tested).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import gymnasium as gym
from gymnasium.vector import SyncVectorEnv
from gymnasium.wrappers import TimeLimit

from chronoception.tasks.env import (
    HiddenClockIntervalTimingEnv,
    HiddenClockRobotIntervalTimingEnv,
    IntervalTimingEnv,
    world_config_of,
)

__all__ = [
    "make_hidden_clock_robot_vector_env",
    "make_hidden_clock_vector_env",
    "make_interval_timing_vector_env",
]


def _vector_env(
    env_class: type[IntervalTimingEnv] | type[HiddenClockIntervalTimingEnv],
    num_envs: int,
    max_episode_steps: int | None,
    kwargs: dict[str, Any],
) -> SyncVectorEnv:
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    # a bad world (a built World object, an unknown name) fails here, before any copy
    world_config_of(kwargs.get("world"), kwargs.get("world_options"), env_class._default_world)

    def make_one() -> gym.Env[Any, Any]:
        env: gym.Env[Any, Any] = env_class(**copy.deepcopy(kwargs))
        if max_episode_steps is not None:
            env = TimeLimit(env, max_episode_steps)
        return env

    makers: list[Callable[[], gym.Env[Any, Any]]] = [make_one] * num_envs
    return SyncVectorEnv(makers)


def make_interval_timing_vector_env(
    num_envs: int = 1, max_episode_steps: int | None = None, **kwargs: Any
) -> SyncVectorEnv:
    """``num_envs`` copies of :class:`~chronoception.tasks.env.IntervalTimingEnv`."""
    return _vector_env(IntervalTimingEnv, num_envs, max_episode_steps, kwargs)


def make_hidden_clock_vector_env(
    num_envs: int = 1, max_episode_steps: int | None = None, **kwargs: Any
) -> SyncVectorEnv:
    """``num_envs`` copies of :class:`~chronoception.tasks.env.HiddenClockIntervalTimingEnv`."""
    return _vector_env(HiddenClockIntervalTimingEnv, num_envs, max_episode_steps, kwargs)


def make_hidden_clock_robot_vector_env(
    num_envs: int = 1, max_episode_steps: int | None = None, **kwargs: Any
) -> SyncVectorEnv:
    """``num_envs`` copies of :class:`~chronoception.tasks.env.HiddenClockRobotIntervalTimingEnv`."""
    return _vector_env(HiddenClockRobotIntervalTimingEnv, num_envs, max_episode_steps, kwargs)

"""Observation wrappers for off-the-shelf agents (flat ``Box`` observations), and the oracle.

* :class:`CueObservation` -- the cue alone, one-hot (3 floats): what a memoryless or
  recurrent policy "on the cues alone" sees;
* :class:`CueStackObservation` -- the last ``k`` cues, one-hot, newest last (3k floats,
  zeros before the episode's first cue): a step counter for any feed-forward policy;
* :class:`FlatObservation` -- the cue, one-hot, and every frame slot flattened, plus the
  fraction of real frames: everything the environment shows, for MLP policies;
* :class:`OracleIntervalObservation` -- adds ``"interval_s"``, the *true* interval, to
  the observation at the second tone (0 elsewhere): the ideal clock, a deliberate cheat
  that bounds what timing can give.

:data:`OBSERVATIONS` names the first three for the command line (``"cue"``,
``"cue-stack"``, ``"cue-stack:K"``, ``"flat"``; :func:`observation_wrapper`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from chronoception.tasks.interval_timing import CUE_NAMES, Phase

from ..arrays import Float32Array

__all__ = [
    "OBSERVATIONS",
    "CueObservation",
    "CueStackObservation",
    "FlatObservation",
    "OracleIntervalObservation",
    "observation_wrapper",
]

_N_CUES = len(CUE_NAMES)


def _one_hot(cue: Any) -> Float32Array:
    out = np.zeros(_N_CUES, dtype=np.float32)
    out[int(cue)] = 1.0
    return out


class CueObservation(gym.ObservationWrapper[Float32Array, Any, dict[str, Any]]):
    """The cue alone, one-hot: ``Box(0, 1, (3,), float32)``."""

    def __init__(self, env: gym.Env[dict[str, Any], Any]) -> None:
        super().__init__(env)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(_N_CUES,), dtype=np.float32)

    def observation(self, observation: dict[str, Any]) -> Float32Array:
        return _one_hot(observation["cue"])


class CueStackObservation(gym.Wrapper[Any, Any, Any, Any]):
    """The last ``k`` cues, one-hot, oldest first: ``Box(0, 1, (3 k,), float32)``."""

    def __init__(self, env: gym.Env[dict[str, Any], Any], k: int = 10) -> None:
        if not isinstance(k, int) or isinstance(k, bool) or k < 1:
            raise ValueError(f"the cue stack's k must be a positive integer, got {k!r}")
        super().__init__(env)
        self.k = k
        self._stack: deque[Float32Array] = deque(maxlen=k)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(_N_CUES * k,), dtype=np.float32)

    def _stacked(self) -> Float32Array:
        pad = [np.zeros(_N_CUES, dtype=np.float32)] * (self.k - len(self._stack))
        return np.concatenate([*pad, *self._stack]).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Float32Array, dict[str, Any]]:
        observation, info = self.env.reset(seed=seed, options=options)
        self._stack.clear()
        self._stack.append(_one_hot(observation["cue"]))
        return self._stacked(), info

    def step(self, action: Any) -> tuple[Float32Array, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        self._stack.append(_one_hot(observation["cue"]))
        return self._stacked(), float(reward), terminated, truncated, info


class FlatObservation(gym.ObservationWrapper[Float32Array, Any, dict[str, Any]]):
    """Cue one-hot, ``n_frames / max_frames`` and the frame slots flattened (float32)."""

    def __init__(self, env: gym.Env[dict[str, Any], Any]) -> None:
        super().__init__(env)
        frames = cast(spaces.Box, cast(spaces.Dict, env.observation_space)["frames"])
        self._max_frames = int(frames.shape[0])
        size = _N_CUES + 1 + int(np.prod(frames.shape))
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)

    def observation(self, observation: dict[str, Any]) -> Float32Array:
        frames = np.nan_to_num(np.asarray(observation["frames"], dtype=np.float32).ravel())
        fill = np.float32(int(observation["n_frames"]) / self._max_frames)
        return np.concatenate([_one_hot(observation["cue"]), [fill], frames]).astype(np.float32)


class OracleIntervalObservation(gym.ObservationWrapper[dict[str, Any], Any, dict[str, Any]]):
    """Adds ``"interval_s"``: the true interval at the second tone, 0 elsewhere (a cheat)."""

    def __init__(self, env: gym.Env[dict[str, Any], Any]) -> None:
        super().__init__(env)
        base = cast(spaces.Dict, env.observation_space)
        self.observation_space = spaces.Dict(
            {
                **dict(base.spaces),
                "interval_s": spaces.Box(0.0, np.inf, shape=(1,), dtype=np.float64),
            }
        )

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        unwrapped: Any = self.env.unwrapped
        at_tone2 = int(unwrapped.phase_oracle) == int(Phase.TONE2)
        value = float(unwrapped.interval_oracle_s) if at_tone2 else 0.0
        return {**observation, "interval_s": np.array([value])}


def _cue_stack(spec: str) -> Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]]:
    _, _, k = spec.partition(":")
    try:
        size = int(k) if k else 10
    except ValueError:
        raise ValueError(
            f"cue-stack takes an integer size, e.g. cue-stack:10; got {spec!r}"
        ) from None
    return lambda env: CueStackObservation(env, size)


#: observation wrappers by name (``"cue-stack:K"`` sets the stack's size; default 10)
OBSERVATIONS: dict[str, str] = {
    "dict": "the environment's own Dict observation (cue, frames, n_frames)",
    "cue": "the cue alone, one-hot",
    "cue-stack": "the last K cues, one-hot (cue-stack:K, default 10): a step counter",
    "flat": "cue one-hot, fraction of real frames, every frame slot flattened",
}


def observation_wrapper(spec: str) -> Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]]:
    """The wrapper named ``spec`` (a key of :data:`OBSERVATIONS`, ``cue-stack:K``)."""
    name = spec.partition(":")[0]
    if name == "dict" and spec == "dict":
        return lambda env: env
    if name == "cue" and spec == "cue":
        return CueObservation
    if name == "cue-stack":
        return _cue_stack(spec)
    if name == "flat" and spec == "flat":
        return FlatObservation
    raise ValueError(f"unknown observation {spec!r}; known: {', '.join(OBSERVATIONS)}")

"""Gymnasium environment of the interval-discrimination task.

Observation (a ``Dict`` space):

* ``"cue"``: ``Discrete(3)`` - Init (0), Tone (1) or Interval (2). Both tones are the
  same cue; the interval is never observed.
* ``"frames"``: ``Box(-inf, inf, (max_frames_per_step, M), float64)`` - the sensor
  frames the world recorded during the last step (rows ``n_frames:`` are zero padding).
* ``"n_frames"``: ``Discrete(max_frames_per_step + 1)`` - how many rows are real.

Actions: ``Discrete(4)`` - Start (0), Wait (1), Short (2), Long (3). Rewards and endings
follow :func:`~chronoception.tasks.interval_timing.transition`. ``info`` carries
``"phase"`` and ``"points"`` on every step, and at the end ``"interval_s"`` and
``"choice"`` (for scoring; an agent that reads them is cheating).

Importing this module registers the environment with Gymnasium as :data:`ENV_ID`
(``from chronoception.tasks import ENV_ID`` imports it; so does Gymnasium's
``gym.make("chronoception.tasks.env:chronoception/IntervalTiming-v0")``).

Seeding: ``reset(seed=s)`` seeds the episode draws and (through a child generator of
``np_random``) the world; later resets continue both, and the world keeps running from
episode to episode, as a robot's would.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from chronoception.tasks.interval_timing import (
    ACTION_NAMES,
    CUE_NAMES,
    PHASE_NAMES,
    Phase,
    TaskConfig,
    cue_of_phase,
    sample_interval,
    transition,
)
from chronoception.worlds import OUWorldConfig, World

__all__ = ["ENV_ID", "IntervalTimingEnv"]

#: The Gymnasium id of :class:`IntervalTimingEnv` (registered when this module is imported).
ENV_ID = "chronoception/IntervalTiming-v0"

Observation = dict[str, Any]


class IntervalTimingEnv(gym.Env[Observation, np.int64]):
    """The mouse interval-discrimination task (Soares et al. 2016) with sensor frames.

    Parameters
    ----------
    task
        Task parameters (defaults: the paper's).
    world
        Where frames come from; default: ``OUWorldConfig().build()``.
    render_mode
        ``None`` or ``"ansi"`` (a one-line text description of the last step).
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 3}  # noqa: RUF012

    def __init__(
        self,
        task: TaskConfig | None = None,
        world: World | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.task = task if task is not None else TaskConfig()
        self.world: World = world if world is not None else OUWorldConfig().build()
        self.render_mode = render_mode
        # Scans fall at k / rate_hz: a step of step_s seconds holds at most this many.
        self.max_frames_per_step = math.floor(self.task.step_s * self.world.rate_hz) + 1
        self.action_space = spaces.Discrete(len(ACTION_NAMES))
        self.observation_space = spaces.Dict(
            {
                "cue": spaces.Discrete(len(CUE_NAMES)),
                "frames": spaces.Box(
                    -np.inf,
                    np.inf,
                    shape=(self.max_frames_per_step, self.world.n_sensors),
                    dtype=np.float64,
                ),
                "n_frames": spaces.Discrete(self.max_frames_per_step + 1),
            }
        )
        self._world_seeded = False
        self._phase = int(Phase.INIT)
        self._counter = 0
        self._interval_steps = 0
        self._long_ok = False
        self._short_ok = False
        self._steps = 0
        self._last: str = ""

    def _observation(self, frames: NDArray[np.float64]) -> Observation:
        n = frames.shape[0]
        if n > self.max_frames_per_step:
            raise RuntimeError(
                f"the world returned {n} frames in one step, more than the "
                f"{self.max_frames_per_step} its rate_hz allows"
            )
        padded = np.zeros((self.max_frames_per_step, self.world.n_sensors))
        padded[:n] = frames
        return {
            "cue": np.int64(cue_of_phase(self._phase)),
            "frames": padded,
            "n_frames": np.int64(n),
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Start an episode in Init with a new interval (no frames yet)."""
        super().reset(seed=seed)
        if seed is not None or not self._world_seeded:
            self.world.reset(seed=self.np_random.spawn(1)[0])
            self._world_seeded = True
        u_category, u_within = self.np_random.random(2)
        interval, long_ok, short_ok = sample_interval(u_category, u_within, self.task)
        self._interval_steps = int(interval)
        self._long_ok, self._short_ok = bool(long_ok), bool(short_ok)
        self._phase, self._counter, self._steps = int(Phase.INIT), 0, 0
        self._last = "reset"
        empty = np.zeros((0, self.world.n_sensors))
        return self._observation(empty), {"phase": PHASE_NAMES[self._phase], "points": 0}

    def step(self, action: np.int64 | int) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """Advance one task step (``task.step_s`` seconds of the world)."""
        if not self.action_space.contains(np.int64(action)):
            raise ValueError(f"action must be 0..3 (Start, Wait, Short, Long), got {action!r}")
        _, frames = self.world.advance(self.task.step_s)
        out = transition(
            self._phase,
            self._counter,
            self._interval_steps,
            self._long_ok,
            self._short_ok,
            int(action),
            self.task,
        )
        previous = PHASE_NAMES[self._phase]
        self._phase, self._counter = int(out.phase), int(out.counter)
        self._steps += 1
        terminated = bool(out.terminated)
        truncated = not terminated and self._steps >= self.task.max_episode_steps
        info: dict[str, Any] = {"phase": PHASE_NAMES[self._phase], "points": int(out.points)}
        if terminated or truncated:
            info["interval_s"] = self._interval_steps * self.task.step_s
            info["choice"] = {2: "short", 3: "long"}.get(int(out.choice), "")
        self._last = (
            f"{previous} --{ACTION_NAMES[int(action)]}--> {info['phase']} "
            f"r={float(out.reward):+g} points={int(out.points)}"
        )
        return self._observation(frames), float(out.reward), terminated, truncated, info

    def render(self) -> str | None:
        """The last transition as text (``render_mode="ansi"``)."""
        return self._last if self.render_mode == "ansi" else None


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="chronoception.tasks.env:IntervalTimingEnv")

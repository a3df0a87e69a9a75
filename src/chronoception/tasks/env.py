"""Gymnasium environments of the interval-discrimination task: the paper's and the hidden clock.

Both share the observation and action spaces (so one agent runs on either):

* observation, a ``Dict`` space:

  * ``"cue"``: ``Discrete(3)`` - Init (0), Tone (1) or Interval (2). Both tones are the
    same cue; the interval is never observed.
  * ``"frames"``: ``Box(-inf, inf, (max_frames, M), float64)`` - sensor frames of the
    world (rows ``n_frames:`` are zero padding).
  * ``"n_frames"``: ``Discrete(max_frames + 1)`` - how many rows are real.

* actions: ``Discrete(4)`` - Start (0), Wait (1), Short (2), Long (3); rewards and endings
  follow :func:`~chronoception.tasks.interval_timing.transition` (the paper's table).

:class:`IntervalTimingEnv` is the paper's task: every step lasts ``task.step_s`` (0.3 s),
an interval is 1-8 such steps, each observation carries the frames of its step (exactly
``step_s * rate_hz`` = 6 at 0.3 s and 20 Hz: the scan at the reset instant is taken at
reset, not given to the first step). The number of steps *is* the interval, so any agent
with memory solves it by counting.

:class:`HiddenClockIntervalTimingEnv` hides that clock
(:class:`~chronoception.tasks.interval_timing.HiddenClockConfig`): after Start, one Wait
lasts the whole interval and the second tone's observation carries N real frames of it
(nearest an even grid, as the GP timer picks them); every other observation has none. All
trials have the same steps and the same N, so only the frames tell the duration.

``info``: ``"points"`` (paper tab:points) on every step and ``"choice"`` ("short",
"long" or "") at the end. With ``reveal_state=True`` also ``"phase"`` (init, tone1,
interval, tone2) and ``"interval_s"`` (the true interval) on every step: **the hidden
state, an oracle**; an agent that reads it is cheating. The paper's variant reveals it by
default (as it always has); the hidden-clock variant does not.

Options: ``reset(options={"interval_s": x})`` presents interval ``x`` (a probe trial),
rewarded by the task's categories (``boundary_s``, ``boundary_interval``); the paper's
variant takes whole steps (multiples of ``step_s``), the hidden clock any interval with
at least N real frames.

Worlds: ``world`` is a name of :data:`~chronoception.worlds.WORLDS` (with
``world_options``, e.g. ``{"n_sensors": 5}`` or ``{"sensor_step": 15}``) or a world
config such as ``OUWorldConfig(...)``; each environment builds its own world from it.
World *objects* are refused: ``gym.make`` and the vector environments copy keyword
arguments shallowly, so one world object would be shared by every sub-environment.

Registration: ``import chronoception`` registers every variant
(:mod:`chronoception.environments`); so does Gymnasium's
``gym.make("chronoception:chronoception/IntervalTiming-v0")``.

Seeding: ``reset(seed=s)`` seeds the episode draws and (through a child generator of
``np_random``) the world; later resets continue both, and the world keeps running from
episode to episode, as a robot's would.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from fractions import Fraction
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from chronoception.environments import REPRODUCE_ROBOT_OPTIONS
from chronoception.perception import nearest_frames
from chronoception.tasks.interval_timing import (
    ACTION_NAMES,
    CUE_NAMES,
    PHASE_NAMES,
    Action,
    HiddenClockConfig,
    Phase,
    TaskConfig,
    cue_of_phase,
    frames_in_interval,
    interval_categories,
    sample_interval,
    sample_interval_s,
    transition,
)
from chronoception.tasks.render import render_rgb
from chronoception.worlds import OUWorldConfig, World, WorldConfig, make_world_config

from ..arrays import FloatArray

__all__ = [
    "HIDDEN_CLOCK_ROBOT_WORLD",
    "HIDDEN_CLOCK_WORLD",
    "HiddenClockIntervalTimingEnv",
    "HiddenClockRobotIntervalTimingEnv",
    "IntervalTimingEnv",
    "world_config_of",
]

Observation = dict[str, Any]

#: the hidden-clock variant's world: the OU world of ``chronoception reproduce`` (the
#: paper's kernel, M = 5 independent sensors; ``ReproduceConfig.ou_sensors``)
HIDDEN_CLOCK_WORLD: WorldConfig = OUWorldConfig(n_sensors=5)

#: the robot variant's world: the learning agents' robot of ``reproduce --world robot``
#: (:data:`~chronoception.environments.REPRODUCE_ROBOT_OPTIONS`)
HIDDEN_CLOCK_ROBOT_WORLD = make_world_config("robot", REPRODUCE_ROBOT_OPTIONS)

_OPTIONS = ("interval_s",)

# transition() is pure and its inputs here are a few small integers and flags, so one
# env's steps reuse the same few dozen results (numpy on 0-d arrays costs ~0.1 ms a call)
_transition = functools.lru_cache(maxsize=4096)(transition)


def world_config_of(
    world: str | WorldConfig | None,
    world_options: Mapping[str, Any] | None = None,
    default: WorldConfig | None = None,
) -> WorldConfig:
    """The world config an environment builds its world from.

    ``world`` is a registered name (with ``world_options``), a world config, or None
    (``default``). World objects raise a ``TypeError`` saying why.
    """
    if isinstance(world, str):
        return make_world_config(world, world_options)
    if world_options:
        raise ValueError(
            "world_options go with a world name (world='ou', world_options={...}); "
            "for a world config set its fields instead"
        )
    if world is None:
        return default if default is not None else OUWorldConfig()
    if isinstance(world, World) and not hasattr(world, "build"):
        raise TypeError(
            f"world must be a world name or config (e.g. OUWorldConfig()), not a built "
            f"{type(world).__name__}: gymnasium copies keyword arguments shallowly, so a world "
            "object would be shared by every sub-env of a vector env"
        )
    if not isinstance(world, WorldConfig):
        raise TypeError(
            f"world must be a world name or config (e.g. 'robot', OUWorldConfig()), got "
            f"{type(world).__name__}"
        )
    return world


def _as_action(action: Any) -> int:
    """The action as an int in 0..3, or a one-line ValueError (a policy that returns
    None, a float such as 1.5 or a string is told so, not given a NumPy traceback)."""
    a = np.asarray(action)
    if a.size == 1 and a.dtype.kind in "iu" and 0 <= int(a.reshape(())) < len(Action):
        return int(a.reshape(()))
    raise ValueError(f"action must be an integer 0..3 (Start, Wait, Short, Long), got {action!r}")


def _task_config(task: TaskConfig | None) -> TaskConfig:
    """``task``, or the default TaskConfig for None; anything else is a TypeError."""
    if task is not None and not isinstance(task, TaskConfig):
        raise TypeError(f"task must be a TaskConfig, got {type(task).__name__}")
    return task if task is not None else TaskConfig()


class _IntervalTimingBase(gym.Env[Observation, np.int64]):
    """What both variants share: spaces, world, seeding, info, probes and rendering."""

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}  # noqa: RUF012
    _default_world: ClassVar[WorldConfig | None] = None

    def __init__(
        self,
        task: TaskConfig | None,
        world: str | WorldConfig | None,
        world_options: Mapping[str, Any] | None,
        reveal_state: bool,
        render_mode: str | None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None, 'ansi' or 'rgb_array', got {render_mode!r}"
            )
        self.task = _task_config(task)
        self.world_config = world_config_of(world, world_options, self._default_world)
        self.world: World = self.world_config.build()
        self.reveal_state = bool(reveal_state)
        self.render_mode = render_mode
        self.max_frames = self._max_frames()
        self.action_space = spaces.Discrete(len(ACTION_NAMES))
        self.observation_space = spaces.Dict(
            {
                "cue": spaces.Discrete(len(CUE_NAMES)),
                "frames": spaces.Box(
                    -np.inf, np.inf, shape=(self.max_frames, self.world.n_sensors), dtype=np.float64
                ),
                "n_frames": spaces.Discrete(self.max_frames + 1),
            }
        )
        self._world_seeded = False
        self._clock = Fraction(0)  # world time since its reset: exact sum of the durations
        self._world_now = 0.0  # the world's own clock, as it computes it (now + duration)
        self._last_frame = np.zeros((0, self.world.n_sensors))
        self._phase = int(Phase.INIT)
        self._counter = 0
        self._interval_s = 0.0
        self._long_ok = False
        self._short_ok = False
        self._steps = 0
        self._last_text = ""
        self._phases: list[int] = []
        self._frames = np.zeros((0, self.world.n_sensors))

    @property
    def phase_oracle(self) -> int:
        """The hidden :class:`~chronoception.tasks.interval_timing.Phase` (an oracle: not
        for agents, see ``reveal_state``)."""
        return self._phase

    @property
    def interval_oracle_s(self) -> float:
        """The episode's true interval in seconds (an oracle: not for agents)."""
        return self._interval_s

    # -- what the variants define
    def _max_frames(self) -> int:
        raise NotImplementedError

    def _draw_interval(self) -> tuple[float, bool, bool]:
        raise NotImplementedError

    def _probe(self, interval_s: float) -> float:
        """``interval_s`` checked (one-line ValueError) and as presented."""
        raise NotImplementedError

    def _step_world(self, action: int) -> tuple[FloatArray, int]:
        """Advance the world for this step: (frames observed, interval in task steps)."""
        raise NotImplementedError

    def _advance(self, duration_s: float) -> FloatArray:
        """Advance the world ``duration_s`` and return the scans of that time.

        Worlds add durations to a float clock, whose rounding drifts: after ~2000 s of
        0.3 s steps a scan on a step boundary falls into the next step (7 frames, then
        5). So the env keeps the exact time (a ``Fraction``) and asks each time for the
        difference to it, which puts the world's clock on the correctly rounded time.
        """
        self._clock += Fraction(duration_s)
        step = max(0.0, float(self._clock) - self._world_now)
        _, frames = self.world.advance(step)
        self._world_now = self._world_now + step
        return frames

    # -- Gymnasium API
    def _observation(self, frames: FloatArray) -> Observation:
        n = frames.shape[0]
        if n > self.max_frames:
            raise RuntimeError(
                f"the world returned {n} frames in one step, more than the {self.max_frames} "
                "its rate_hz allows"
            )
        padded = np.zeros((self.max_frames, self.world.n_sensors))
        padded[:n] = frames
        self._frames = frames
        return {
            "cue": np.int64(cue_of_phase(self._phase)),
            "frames": padded,
            "n_frames": np.int64(n),
        }

    def _info(self, points: int) -> dict[str, Any]:
        info: dict[str, Any] = {"points": points}
        if self.reveal_state:
            info["phase"] = PHASE_NAMES[self._phase]
            info["interval_s"] = self._interval_s
        return info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Start an episode in Init with a new interval (no frames yet).

        ``options={"interval_s": x}`` presents interval ``x`` (a probe trial); the
        episode's random draws are made either way, so a probe does not shift later ones.
        """
        super().reset(seed=seed)
        unknown = sorted(set(options or {}) - set(_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: {list(_OPTIONS)}")
        if seed is not None or not self._world_seeded:
            self.world.reset(seed=self.np_random.spawn(1)[0])
            self._clock, self._world_now = Fraction(0), 0.0
            # the scan at the reset instant: the frame "before" the first step, so that
            # every step carries the scans of its own duration only
            first = self._advance(0.0)
            self._last_frame = first[-1:]
            self._world_seeded = True
        interval, long_ok, short_ok = self._draw_interval()
        if options is not None and "interval_s" in options:
            interval = self._probe(options["interval_s"])
            lo, sh = interval_categories(
                interval, self.task.boundary_s, self.task.boundary_interval
            )
            long_ok, short_ok = bool(lo), bool(sh)
        self._interval_s, self._long_ok, self._short_ok = interval, long_ok, short_ok
        self._phase, self._counter, self._steps = int(Phase.INIT), 0, 0
        self._phases = [self._phase]
        self._last_text = "reset"
        return self._observation(np.zeros((0, self.world.n_sensors))), self._info(0)

    def step(self, action: np.int64 | int) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """Advance one task step (the world runs on whatever the agent does)."""
        action = _as_action(action)
        frames, interval_steps = self._step_world(action)
        out = _transition(
            self._phase,
            self._counter,
            interval_steps,
            self._long_ok,
            self._short_ok,
            int(action),
            self.task,
        )
        previous = PHASE_NAMES[self._phase]
        self._phase, self._counter = int(out.phase), int(out.counter)
        self._steps += 1
        self._phases.append(self._phase)
        terminated = bool(out.terminated)
        truncated = not terminated and self._steps >= self.task.max_episode_steps
        info = self._info(int(out.points))
        if terminated or truncated:
            info["choice"] = {2: "short", 3: "long"}.get(int(out.choice), "")
        self._last_text = (
            f"{previous} --{ACTION_NAMES[int(action)]}--> {PHASE_NAMES[self._phase]} "
            f"r={float(out.reward):+g} points={int(out.points)}"
        )
        return self._observation(frames), float(out.reward), terminated, truncated, info

    def render(self) -> str | NDArray[np.uint8] | None:
        """``"ansi"``: the last transition as text; ``"rgb_array"``: an image of the
        episode's phases (top: the hidden phase; middle: the cue the agent sees) and of the
        last observation's frames (sensors x frames)."""
        if self.render_mode == "ansi":
            return self._last_text
        if self.render_mode == "rgb_array":
            return render_rgb(self._phases, self._frames, self.max_frames)
        return None


class IntervalTimingEnv(_IntervalTimingBase):
    """The mouse interval-discrimination task (Soares et al. 2016) as in the paper.

    Parameters
    ----------
    task
        Task parameters (defaults: the paper's).
    world
        A world name of ``WORLDS`` or a world config (default ``OUWorldConfig()``).
    world_options
        Fields of the named world's config (``sensor_step`` for any world).
    reveal_state
        Put the hidden phase and the interval in ``info`` on every step (default True, as
        this variant always has; an oracle, see the module docstring).
    render_mode
        ``None``, ``"ansi"`` or ``"rgb_array"``.
    """

    def __init__(
        self,
        task: TaskConfig | None = None,
        world: str | WorldConfig | None = None,
        world_options: Mapping[str, Any] | None = None,
        reveal_state: bool = True,
        render_mode: str | None = None,
    ) -> None:
        super().__init__(task, world, world_options, reveal_state, render_mode)

    def _max_frames(self) -> int:
        # scans fall at k / rate_hz and a step takes those in (t, t + step_s]
        return max(1, math.ceil(self.task.step_s * self.world.rate_hz - 1e-9))

    def _draw_interval(self) -> tuple[float, bool, bool]:
        u_category, u_within = self.np_random.random(2)
        steps, long_ok, short_ok = sample_interval(u_category, u_within, self.task)
        return int(steps) * self.task.step_s, bool(long_ok), bool(short_ok)

    def _probe(self, interval_s: float) -> float:
        x = _positive_seconds(interval_s)
        steps = round(x / self.task.step_s)
        if steps < 1 or abs(steps * self.task.step_s - x) > 1e-9:
            raise ValueError(
                f"the paper's variant presents whole steps of {self.task.step_s:g} s; "
                f"interval_s={x:g} is not one (use {ENV_HINT} for any interval)"
            )
        if steps + 2 > self.task.max_episode_steps:
            raise ValueError(
                f"interval_s={x:g} ({steps} steps) does not fit max_episode_steps="
                f"{self.task.max_episode_steps}"
            )
        return steps * self.task.step_s

    def _step_world(self, action: int) -> tuple[FloatArray, int]:
        frames = self._advance(self.task.step_s)
        if len(frames):
            self._last_frame = frames[-1:]
        return frames, round(self._interval_s / self.task.step_s)


ENV_HINT = "the hidden-clock variant chronoception/IntervalTimingHiddenClock-v0"


class HiddenClockIntervalTimingEnv(_IntervalTimingBase):
    """The interval task with the step clock hidden: only the sensed world tells the time.

    Parameters
    ----------
    task
        Task rules (boundary, rewards, idling limit, response window, ``step_s`` of the
        steps before and after the interval); its ``interval_steps`` are not used.
    hidden_clock
        Intervals and frames shown (default: the mice's eight intervals, N = every real
        frame of the shortest).
    world
        A world name or config (default :data:`HIDDEN_CLOCK_WORLD`, reproduce's OU world).
    world_options
        Fields of the named world's config.
    reveal_state
        Put the hidden phase and the interval in ``info`` (default False: nothing in the
        observation or ``info`` reveals the duration).
    render_mode
        ``None``, ``"ansi"`` or ``"rgb_array"``.
    """

    _default_world = HIDDEN_CLOCK_WORLD

    def __init__(
        self,
        task: TaskConfig | None = None,
        hidden_clock: HiddenClockConfig | None = None,
        world: str | WorldConfig | None = None,
        world_options: Mapping[str, Any] | None = None,
        reveal_state: bool = False,
        render_mode: str | None = None,
    ) -> None:
        if hidden_clock is not None and not isinstance(hidden_clock, HiddenClockConfig):
            raise TypeError(
                f"hidden_clock must be a HiddenClockConfig, got {type(hidden_clock).__name__}"
            )
        self.hidden_clock = hidden_clock if hidden_clock is not None else HiddenClockConfig()
        self.hidden_clock.check(_task_config(task))
        super().__init__(task, world, world_options, reveal_state, render_mode)

    @property
    def n_frames(self) -> int:
        """N: frames shown at the second tone."""
        return self.max_frames

    def _max_frames(self) -> int:
        return self.hidden_clock.frames_shown(self.world.rate_hz)

    def _draw_interval(self) -> tuple[float, bool, bool]:
        u_category, u_within = self.np_random.random(2)
        return sample_interval_s(float(u_category), float(u_within), self.hidden_clock, self.task)

    def _probe(self, interval_s: float) -> float:
        x = _positive_seconds(interval_s)
        available = frames_in_interval(x, self.world.rate_hz)
        if available < self.max_frames:
            raise ValueError(
                f"interval_s={x:g} holds {available} real frames at {self.world.rate_hz:g} Hz, "
                f"fewer than the {self.max_frames} every trial shows"
            )
        return x

    def _step_world(self, action: int) -> tuple[FloatArray, int]:
        into_interval = self._phase == Phase.TONE1 and action == int(Action.WAIT)
        duration = self._interval_s if into_interval else self.task.step_s
        frames = self._advance(duration)
        shown = np.zeros((0, self.world.n_sensors))
        if into_interval:
            # the frame at tone 1, then every scan of the interval: N nearest an even grid
            recorded = np.concatenate([self._last_frame, frames])
            if recorded.shape[0] < self.max_frames:
                raise RuntimeError(
                    f"the world recorded {recorded.shape[0]} frames in {duration:g} s, fewer "
                    f"than the {self.max_frames} shown"
                )
            shown = recorded[nearest_frames(recorded.shape[0], self.max_frames)]
        if len(frames):
            self._last_frame = frames[-1:]
        return shown, 1


class HiddenClockRobotIntervalTimingEnv(HiddenClockIntervalTimingEnv):
    """:class:`HiddenClockIntervalTimingEnv` whose default world is the robot
    (:data:`HIDDEN_CLOCK_ROBOT_WORLD`); any ``world`` (name or config) replaces it."""

    _default_world = HIDDEN_CLOCK_ROBOT_WORLD


def _positive_seconds(value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"interval_s must be a number of seconds, got {value!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"interval_s must be positive seconds, got {value!r}")
    return x

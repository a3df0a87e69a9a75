"""The interval-discrimination task of Soares, Atallah & Paton (2016), as in the paper.

Paper appendix, table "Setup of the time-dependent task" (tab:RLtask), rows = state,
columns = action, entries = next state, N = failure (negative reward, episode ends),
Y = reward (episode ends)::

                 Start      Wait          Short      Long
    0) Init      1) Tone    0) Init       N          N
    1) Tone      N          1) or 2)      N or Y     N or Y
    2) Interval  N          1) or 2)      N          N

Internally the task has four *phases*: ``INIT``, ``TONE1`` (the first tone),
``INTERVAL`` and ``TONE2`` (the second tone and its response window). The agent observes
the *cue* (Init, Tone or Interval), so both tones look alike (paper: S = {Init, Tone,
Interval}). An interval of ``k`` steps is ``k`` Waits from tone 1 to tone 2 (``k - 1``
Interval states in between; ``k = 1`` goes Tone -> Tone, the table's "1) or 2)").

Choices the paper leaves open (reasons in ``docs/time-to-action.md``):

* waiting in Init: the ``max_init_wait_steps``-th consecutive Wait in Init is a failure
  (``None`` = wait forever, as the table literally says);
* waiting after the second tone: the choice must come within ``response_window_steps``
  steps; Wait on the last step of the window is a failure;
* reward values ``reward_correct`` (Y) and ``reward_failure`` (N), 0 otherwise;
* the interval at the category boundary (1.5 s = 5 steps with the defaults) belongs to
  both categories and either answer is rewarded (``boundary_interval="both"``).

The transition function is pure and vectorised: the same code steps one agent (scalars),
K agents (arrays) and the Gymnasium environment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ACTION_NAMES",
    "CUE_NAMES",
    "PHASE_NAMES",
    "POINTS_DESCRIPTION",
    "Action",
    "Cue",
    "Phase",
    "TaskConfig",
    "Transition",
    "cue_of_phase",
    "sample_interval",
    "transition",
]

IntArray = NDArray[np.int64]


class Phase(IntEnum):
    """Internal task phase (both tones are observed as the same :class:`Cue` ``TONE``)."""

    INIT = 0
    TONE1 = 1
    INTERVAL = 2
    TONE2 = 3


class Cue(IntEnum):
    """What the agent observes (paper: S = {Init, Tone, Interval})."""

    INIT = 0
    TONE = 1
    INTERVAL = 2


class Action(IntEnum):
    """Paper: A = {Start, Wait, Short, Long}."""

    START = 0
    WAIT = 1
    SHORT = 2
    LONG = 3


PHASE_NAMES: tuple[str, ...] = ("init", "tone1", "interval", "tone2")
CUE_NAMES: tuple[str, ...] = ("init", "tone", "interval")
ACTION_NAMES: tuple[str, ...] = ("start", "wait", "short", "long")

#: Paper table tab:points. The score of an episode is the level it reached, which is
#: fixed by the phase it ended in (failing in phase p scores p), 4 for a correct choice.
POINTS_DESCRIPTION: dict[int, str] = {
    0: "Did not press the Start button.",
    1: "Pressed the Start button.",
    2: "Did Wait after hearing the first tone.",
    3: "Did Wait until hearing the second tone.",
    4: "Pressed the correct button according to the length of the interval.",
}

_CUE_OF_PHASE = np.array([Cue.INIT, Cue.TONE, Cue.INTERVAL, Cue.TONE], dtype=np.int64)
# Plain ints for the hot numpy code: numpy probes an IntEnum member for array
# attributes (__array__, ...) through the enum's __getattr__, far slower than an int.
_INIT, _TONE1, _INTERVAL, _TONE2 = (int(p) for p in Phase)
_START, _WAIT, _SHORT, _LONG = (int(a) for a in Action)


def _default_interval_steps() -> tuple[int, ...]:
    return (1, 2, 3, 4, 5, 6, 7, 8)


@dataclass(frozen=True)
class TaskConfig:
    """Parameters of the interval-discrimination task; defaults reproduce the paper."""

    step_s: float = 0.3
    """Duration of one task step in seconds (paper: 0.3 s, so 8 steps = 2.4 s)."""
    interval_steps: tuple[int, ...] = field(default_factory=_default_interval_steps)
    """Possible intervals in steps (paper: at most 8 steps -> 0.3 ... 2.4 s)."""
    boundary_s: float = 1.5
    """Category boundary: shorter is "short", longer is "long" (Soares et al.: 1.5 s)."""
    boundary_interval: Literal["both", "long", "short"] = "both"
    """Category of an interval exactly at the boundary: ``"both"`` puts it in both
    categories and rewards either answer; ``"long"``/``"short"`` assign it to one."""
    max_init_wait_steps: int | None = 3
    """The n-th consecutive Wait in Init fails the episode (N); ``None`` = never."""
    response_window_steps: int = 1
    """Steps from the second tone within which Short/Long must be pressed; 1 = at once."""
    reward_correct: float = 1.0
    """Reward of a correct choice (Y)."""
    reward_failure: float = -1.0
    """Reward of any failure (N): wrong button, premature press, idling timeout."""
    max_episode_steps: int = 100
    """Safety truncation for agents that never end an episode (only reachable with
    ``max_init_wait_steps=None``); truncated episodes score the phase they were in."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.step_s) and self.step_s > 0.0):
            raise ValueError(f"step_s must be a positive number of seconds, got {self.step_s}")
        steps = tuple(int(k) for k in self.interval_steps)
        if not steps or min(steps) < 1 or len(set(steps)) != len(steps):
            raise ValueError(
                "interval_steps must be distinct integers >= 1, e.g. (1, 2, ..., 8); "
                f"got {self.interval_steps}"
            )
        object.__setattr__(self, "interval_steps", tuple(sorted(steps)))
        if self.boundary_interval not in ("both", "long", "short"):
            raise ValueError(
                f"boundary_interval must be 'both', 'long' or 'short', got {self.boundary_interval!r}"
            )
        if not self.short_steps or not self.long_steps:
            raise ValueError(
                f"interval_steps {self.interval_steps} x step_s {self.step_s} s must contain "
                f"intervals on both sides of boundary_s = {self.boundary_s} s"
            )
        if self.max_init_wait_steps is not None and self.max_init_wait_steps < 1:
            raise ValueError(
                f"max_init_wait_steps must be >= 1 or None, got {self.max_init_wait_steps}"
            )
        if self.response_window_steps < 1:
            raise ValueError(
                f"response_window_steps must be >= 1, got {self.response_window_steps}"
            )
        if self.max_episode_steps < 2 + max(steps):
            raise ValueError(
                f"max_episode_steps = {self.max_episode_steps} cannot fit an episode with the "
                f"longest interval ({max(steps)} steps); use at least {2 + max(steps)}"
            )

    def _relation(self, steps: int) -> int:
        """-1 shorter than the boundary, 0 at it (within 1e-9 s), +1 longer."""
        delta = steps * self.step_s - self.boundary_s
        return 0 if abs(delta) < 1e-9 else (1 if delta > 0 else -1)

    @property
    def short_steps(self) -> tuple[int, ...]:
        """Intervals (steps) of the short category."""
        at_boundary_short = self.boundary_interval in ("both", "short")
        return tuple(
            k
            for k in self.interval_steps
            if self._relation(k) < 0 or (self._relation(k) == 0 and at_boundary_short)
        )

    @property
    def long_steps(self) -> tuple[int, ...]:
        """Intervals (steps) of the long category."""
        at_boundary_long = self.boundary_interval in ("both", "long")
        return tuple(
            k
            for k in self.interval_steps
            if self._relation(k) > 0 or (self._relation(k) == 0 and at_boundary_long)
        )

    @property
    def max_steps_in_episode(self) -> int:
        """Upper bound on an episode's length in steps."""
        idle = self.max_init_wait_steps if self.max_init_wait_steps is not None else math.inf
        bound = min(
            idle + 1 + max(self.interval_steps) + self.response_window_steps, self.max_episode_steps
        )
        return int(bound)


def cue_of_phase(phase: ArrayLike) -> IntArray:
    """Observed :class:`Cue` of each :class:`Phase` (tone 1 and tone 2 are both ``TONE``)."""
    return _CUE_OF_PHASE[np.asarray(phase, dtype=np.int64)]


def sample_interval(
    u_category: ArrayLike, u_within: ArrayLike, config: TaskConfig
) -> tuple[IntArray, NDArray[np.bool_], NDArray[np.bool_]]:
    """Interval of an episode from two uniforms in [0, 1).

    Paper appendix: short or long with probability 1/2 each, then uniform within the
    category. Taking the uniforms as arguments lets one agent and K agents draw them from
    their own streams in the same order.

    Returns
    -------
    interval_steps, long_correct, short_correct
        The interval in steps and which answers are rewarded (both at a ``"both"``
        boundary interval).
    """
    u_cat = np.asarray(u_category, dtype=np.float64)
    u_in = np.asarray(u_within, dtype=np.float64)
    short = np.asarray(config.short_steps, dtype=np.int64)
    long = np.asarray(config.long_steps, dtype=np.int64)
    is_long_draw = u_cat >= 0.5
    i_short = np.minimum((u_in * short.size).astype(np.int64), short.size - 1)
    i_long = np.minimum((u_in * long.size).astype(np.int64), long.size - 1)
    steps = np.where(is_long_draw, long[i_long], short[i_short])
    # Lookup tables indexed by steps: is the answer "long" / "short" rewarded?
    long_table = np.zeros(max(config.interval_steps) + 1, dtype=bool)
    short_table = np.zeros_like(long_table)
    long_table[long] = True
    short_table[short] = True
    return steps, long_table[steps], short_table[steps]


class Transition(NamedTuple):
    """Result of one task step (arrays of the broadcast shape of the inputs)."""

    phase: IntArray
    """Next phase (unchanged when terminated)."""
    counter: IntArray
    """Next phase counter: Init waits so far, steps since tone 1, or steps since tone 2."""
    reward: NDArray[np.float64]
    """r_t: reward_correct (Y), reward_failure (N) or 0."""
    terminated: NDArray[np.bool_]
    """Episode ended by Y or N."""
    points: IntArray
    """Score reached so far (paper tab:points); the final score when terminated."""
    choice: IntArray
    """Action.SHORT / Action.LONG when pressed in the response window, else -1."""
    reached_tone2: NDArray[np.bool_]
    """This step's Wait made the second tone sound (the agent now perceives the interval)."""


def transition(
    phase: ArrayLike,
    counter: ArrayLike,
    interval_steps: ArrayLike,
    long_correct: ArrayLike,
    short_correct: ArrayLike,
    action: ArrayLike,
    config: TaskConfig,
) -> Transition:
    """One step of the task table (tab:RLtask), vectorised over any shape.

    Parameters
    ----------
    phase, counter
        Current :class:`Phase` and its counter (see :class:`Transition`).
    interval_steps, long_correct, short_correct
        The episode's interval and rewarded answers, from :func:`sample_interval`.
    action
        The :class:`Action` taken.
    config
        Task parameters.
    """
    phase_a = np.asarray(phase, dtype=np.int64)
    counter_a = np.asarray(counter, dtype=np.int64)
    interval_a = np.asarray(interval_steps, dtype=np.int64)
    action_a = np.asarray(action, dtype=np.int64)
    long_ok = np.asarray(long_correct, dtype=bool)
    short_ok = np.asarray(short_correct, dtype=bool)

    wait = action_a == _WAIT
    start = action_a == _START
    press = (action_a == _SHORT) | (action_a == _LONG)
    in_init = phase_a == _INIT
    in_tone1 = phase_a == _TONE1
    in_interval = phase_a == _INTERVAL
    in_tone2 = phase_a == _TONE2

    # Init: Start -> Tone; Wait -> Init until the idling limit; Short/Long -> N.
    idle_next = counter_a + 1
    idle_timeout = (
        np.zeros_like(wait)
        if config.max_init_wait_steps is None
        else idle_next >= config.max_init_wait_steps
    )
    # Tone 1 and Interval: Wait -> Interval, or Tone when the interval is over; else N.
    since_tone1 = counter_a + 1
    waiting_in_interval = (in_tone1 | in_interval) & wait
    reached_tone2 = waiting_in_interval & (since_tone1 >= interval_a)
    # Tone 2: Short/Long -> Y if rewarded, else N; Wait -> window continues or N; Start -> N.
    correct = in_tone2 & (((action_a == _LONG) & long_ok) | ((action_a == _SHORT) & short_ok))
    window_over = counter_a + 1 >= config.response_window_steps

    failure = (
        (in_init & (press | (wait & idle_timeout)))
        | ((in_tone1 | in_interval) & ~wait)
        | (in_tone2 & ((press & ~correct) | start | (wait & window_over)))
    )
    terminated = failure | correct

    # Next phase and counter (kept as they are when the episode ends).
    continuing = ~terminated
    next_phase = np.where(
        in_init & start,
        _TONE1,
        np.where(waiting_in_interval, np.where(reached_tone2, _TONE2, _INTERVAL), phase_a),
    )
    next_phase = np.where(continuing, next_phase, phase_a).astype(np.int64)
    next_counter = np.where(
        in_init,
        np.where(start, 0, idle_next),
        np.where(
            waiting_in_interval,
            np.where(reached_tone2, 0, since_tone1),
            np.where(in_tone2, counter_a + 1, counter_a),
        ),
    )
    next_counter = np.where(continuing, next_counter, counter_a).astype(np.int64)

    # Points = the phase reached (Init 0, Tone 1, Interval 2, Tone 2 3), 4 when correct.
    points = np.where(correct, 4, np.where(terminated, phase_a, next_phase)).astype(np.int64)
    reward = np.where(correct, config.reward_correct, np.where(failure, config.reward_failure, 0.0))
    choice = np.where(in_tone2 & press, action_a, -1).astype(np.int64)
    return Transition(
        phase=next_phase,
        counter=next_counter,
        reward=reward.astype(np.float64),
        terminated=terminated,
        points=points,
        choice=choice,
        reached_tone2=reached_tone2 & continuing,
    )

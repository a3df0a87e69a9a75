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
K agents (arrays) and the Gymnasium environments.

The *hidden-clock* variant (:class:`HiddenClockConfig`) keeps the table but presents the
whole interval as one task step of its own duration (tone 1 -Wait-> tone 2, the table's
"1) or 2)" with k = 1), so the number of steps never tells the interval; intervals are
given in seconds (the mice's eight by default, or a continuous range) and categorised by
:func:`interval_categories`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import Int64Array

__all__ = [
    "ACTION_NAMES",
    "CUE_NAMES",
    "MOUSE_INTERVALS_S",
    "PHASE_NAMES",
    "POINTS_DESCRIPTION",
    "Action",
    "Cue",
    "HiddenClockConfig",
    "Phase",
    "TaskConfig",
    "Transition",
    "cue_of_phase",
    "frames_in_interval",
    "interval_categories",
    "sample_interval",
    "sample_interval_s",
    "transition",
]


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


#: The eight intervals of Soares, Atallah & Paton (2016), in seconds (the mice's
#: psychometric points, ``data/soares2016_mouse_psychometric.csv``): the hidden-clock
#: variant's default intervals and the probe intervals of ``evaluate-agent``.
MOUSE_INTERVALS_S: tuple[float, ...] = (0.6, 1.0, 1.2, 1.35, 1.65, 1.8, 2.0, 2.4)

_TOLERANCE_S = 1e-9  # intervals this close to the boundary are *at* it


def _mouse_intervals() -> tuple[float, ...]:
    return MOUSE_INTERVALS_S


def interval_categories(
    interval_s: ArrayLike,
    boundary_s: float,
    boundary_interval: Literal["both", "long", "short"] = "both",
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which answers are rewarded for intervals in seconds: (long correct, short correct).

    Shorter than ``boundary_s`` is short, longer is long; an interval within 1e-9 s of the
    boundary is in the category (or both) ``boundary_interval`` says (as
    :class:`TaskConfig`).
    """
    x = np.asarray(interval_s, dtype=np.float64)
    at = np.abs(x - boundary_s) < _TOLERANCE_S
    long_ok = (x > boundary_s) & ~at | (at & (boundary_interval in ("both", "long")))
    short_ok = (x < boundary_s) & ~at | (at & (boundary_interval in ("both", "short")))
    return long_ok, short_ok


@dataclass(frozen=True)
class HiddenClockConfig:
    """The hidden-clock variant: the interval is one step of its own duration, in seconds.

    After Start (tone 1, a ``TaskConfig.step_s`` step like any other) a Wait lasts the whole
    interval and ends at the second tone, whose observation carries ``n_frames`` real
    frames of the interval, nearest an even grid from the frame at tone 1 to the frame at
    tone 2 (:func:`~chronoception.perception.nearest_frames`, as the GP timer picks them).
    Every trial thus has the same number of steps and shows the same number of frames,
    whatever its duration: only how much the frames changed tells the interval.
    """

    intervals_s: tuple[float, ...] = field(default_factory=_mouse_intervals)
    """Intervals presented (seconds): short or long with probability 1/2, then uniform
    within the category (paper appendix). Default: the mice's eight (Soares et al. 2016)."""
    interval_range_s: tuple[float, float] | None = None
    """A continuous range (low, high) instead of ``intervals_s``: short intervals uniform on
    [low, boundary), long ones on (boundary, high]; None: use ``intervals_s``."""
    n_frames: int | None = None
    """N: frames shown at the second tone. None: every real frame of the shortest interval
    (``floor(shortest * rate_hz) + 1``, 13 for 0.6 s at 20 Hz), the most that no trial has
    to repeat; larger values are refused."""

    def __post_init__(self) -> None:
        if self.interval_range_s is not None:
            low, high = (float(v) for v in self.interval_range_s)
            if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
                raise ValueError(
                    f"interval_range_s must be (low, high) seconds with 0 < low < high, got "
                    f"{self.interval_range_s}"
                )
            object.__setattr__(self, "interval_range_s", (low, high))
        else:
            values = tuple(float(v) for v in self.intervals_s)
            if (
                not values
                or not all(math.isfinite(v) and v > 0.0 for v in values)
                or len(set(values)) != len(values)
            ):
                raise ValueError(
                    "intervals_s must be distinct positive seconds, e.g. (0.6, 1.0, 2.4); got "
                    f"{self.intervals_s}"
                )
            object.__setattr__(self, "intervals_s", tuple(sorted(values)))
        if self.n_frames is not None and (
            isinstance(self.n_frames, bool)
            or not isinstance(self.n_frames, int)
            or self.n_frames < 3
        ):
            raise ValueError(
                f"n_frames must be an integer >= 3 (estimation needs 3 frames), got {self.n_frames!r}"
            )

    @property
    def shortest_s(self) -> float:
        """The shortest interval presented (s)."""
        if self.interval_range_s is not None:
            return self.interval_range_s[0]
        return self.intervals_s[0]

    def frames_shown(self, rate_hz: float) -> int:
        """N for a world scanning at ``rate_hz``: ``n_frames``, or every real frame of the
        shortest interval; a one-line ``ValueError`` when a trial would have fewer."""
        available = frames_in_interval(self.shortest_s, rate_hz)
        n = available if self.n_frames is None else self.n_frames
        if n < 3 or n > available:
            raise ValueError(
                f"the shortest interval ({self.shortest_s:g} s) holds {available} real frames at "
                f"{rate_hz:g} Hz; n_frames must be in [3, {available}], got {n} (fewer real "
                "frames than shown would repeat frames and so reveal the duration)"
            )
        return n

    def check(self, task: TaskConfig) -> None:
        """Both categories must be presented under ``task``'s boundary (one-line error)."""
        if self.interval_range_s is not None:
            low, high = self.interval_range_s
            if not low < task.boundary_s < high:
                raise ValueError(
                    f"interval_range_s {self.interval_range_s} must contain the boundary "
                    f"boundary_s = {task.boundary_s} s"
                )
            return
        long_ok, short_ok = interval_categories(
            self.intervals_s, task.boundary_s, task.boundary_interval
        )
        if not long_ok.any() or not short_ok.any():
            raise ValueError(
                f"intervals_s {self.intervals_s} must contain intervals on both sides of "
                f"boundary_s = {task.boundary_s} s"
            )


def frames_in_interval(interval_s: float, rate_hz: float) -> int:
    """The fewest real frames any interval of ``interval_s`` holds in a ``rate_hz`` stream,
    counting the frame at its start: ``floor(interval_s * rate_hz) + 1``."""
    return math.floor(interval_s * rate_hz + _TOLERANCE_S) + 1


def sample_interval_s(
    u_category: float, u_within: float, config: HiddenClockConfig, task: TaskConfig
) -> tuple[float, bool, bool]:
    """The hidden-clock interval (s) of an episode from two uniforms in [0, 1), and which
    answers are rewarded (as :func:`sample_interval`: short or long with probability 1/2,
    then uniform within the category)."""
    is_long_draw = u_category >= 0.5
    if config.interval_range_s is not None:
        low, high = config.interval_range_s
        b = task.boundary_s
        # [low, boundary) and (boundary, high]: u in [0, 1) never reaches the boundary
        interval = high - u_within * (high - b) if is_long_draw else low + u_within * (b - low)
    else:
        x = np.asarray(config.intervals_s)
        long_ok, short_ok = interval_categories(x, task.boundary_s, task.boundary_interval)
        pool = x[long_ok] if is_long_draw else x[short_ok]
        interval = float(pool[min(int(u_within * pool.size), pool.size - 1)])
    long_c, short_c = interval_categories(interval, task.boundary_s, task.boundary_interval)
    return float(interval), bool(long_c), bool(short_c)


def cue_of_phase(phase: ArrayLike) -> Int64Array:
    """Observed :class:`Cue` of each :class:`Phase` (tone 1 and tone 2 are both ``TONE``)."""
    return _CUE_OF_PHASE[np.asarray(phase, dtype=np.int64)]


def sample_interval(
    u_category: ArrayLike, u_within: ArrayLike, config: TaskConfig
) -> tuple[Int64Array, NDArray[np.bool_], NDArray[np.bool_]]:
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
    short, long, short_table, long_table = _categories(config)
    is_long_draw = u_cat >= 0.5
    i_short = np.minimum((u_in * short.size).astype(np.int64), short.size - 1)
    i_long = np.minimum((u_in * long.size).astype(np.int64), long.size - 1)
    steps = np.where(is_long_draw, long[i_long], short[i_short])
    return steps, long_table[steps], short_table[steps]


@functools.lru_cache(maxsize=64)
def _categories(
    config: TaskConfig,
) -> tuple[Int64Array, Int64Array, NDArray[np.bool_], NDArray[np.bool_]]:
    """The short and long intervals (steps) of ``config`` and lookup tables indexed by
    steps (is "short" / "long" rewarded?), built once per config (trainers draw every
    tick; never written to)."""
    short = np.asarray(config.short_steps, dtype=np.int64)
    long = np.asarray(config.long_steps, dtype=np.int64)
    long_table = np.zeros(max(config.interval_steps) + 1, dtype=bool)
    short_table = np.zeros_like(long_table)
    long_table[long] = True
    short_table[short] = True
    for table in (short, long, short_table, long_table):
        table.flags.writeable = False
    return short, long, short_table, long_table


class Transition(NamedTuple):
    """Result of one task step (arrays of the broadcast shape of the inputs)."""

    phase: Int64Array
    """Next phase (unchanged when terminated)."""
    counter: Int64Array
    """Next phase counter: Init waits so far, steps since tone 1, or steps since tone 2."""
    reward: NDArray[np.float64]
    """r_t: reward_correct (Y), reward_failure (N) or 0."""
    terminated: NDArray[np.bool_]
    """Episode ended by Y or N."""
    points: Int64Array
    """Score reached so far (paper tab:points); the final score when terminated."""
    choice: Int64Array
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

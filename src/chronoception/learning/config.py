"""Configuration of a training run (CleanRL style: one dataclass, one docstring per field).

The default components are named by their registries (``TIMERS.default_factory("gp")``):
the config module imports no component, so the commands read every default from here
without loading the perception stack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from chronoception.learning.timer_base import TIMERS, TimerConfig
from chronoception.representation import REPRESENTATIONS, RepresentationConfig
from chronoception.tasks.interval_timing import TaskConfig
from chronoception.worlds.base import WORLDS, WorldConfig

__all__ = ["AgentConfig", "TrainingConfig"]


def same_config(a: object, b: object) -> bool:
    """``a == b`` for configs (or tuples of them) that may hold arrays: such configs are
    the same only if they are one object (comparing their arrays would be ambiguous)."""
    if a is b:
        return True
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return False


def first_match(items: list[object], item: object) -> int:
    """Index of the first of ``items`` equal to ``item`` (appended if none is)."""
    for i, other in enumerate(items):
        if same_config(other, item):
            return i
    items.append(item)
    return len(items) - 1


@dataclass(frozen=True)
class AgentConfig:
    """Linear Q-learning with eligibility traces (paper eq. (6), Algorithm 1, appendix)."""

    gamma: float = 0.1
    """Discount rate gamma (paper appendix: 0.1)."""
    eta: float = 0.95
    """Trace decay eta: traces decay by gamma * eta per step (paper appendix: 0.95)."""
    alpha: float = 0.2
    """Learning rate alpha (paper appendix: 0.2)."""
    epsilon_start: float = 0.3
    """Initial exploration rate epsilon_0 (paper appendix: 0.3)."""
    epsilon_decay: float = 0.9995
    """Gamma: epsilon_t = Gamma epsilon_{t-1}, once per time step (paper appendix: 0.9995)."""
    weight_low: float = 0.0
    """Initial weights are uniform in [weight_low, weight_high) (Algorithm 1: [0, 1])."""
    weight_high: float = 1.0
    """See ``weight_low``."""
    watkins: bool = False
    """Option, not in the paper: Watkins's Q(lambda) - cut the traces after an exploratory
    (non-greedy) action, which makes the update off-policy-correct."""

    def __post_init__(self) -> None:
        checks = (
            ("gamma", self.gamma, 0.0 <= self.gamma <= 1.0, "in [0, 1]"),
            ("eta", self.eta, 0.0 <= self.eta <= 1.0, "in [0, 1]"),
            ("alpha", self.alpha, self.alpha > 0.0, "> 0"),
            ("epsilon_start", self.epsilon_start, 0.0 <= self.epsilon_start <= 1.0, "in [0, 1]"),
            ("epsilon_decay", self.epsilon_decay, 0.0 < self.epsilon_decay <= 1.0, "in (0, 1]"),
        )
        for label, value, ok, expected in checks:
            if not (math.isfinite(value) and ok):
                raise ValueError(f"{label} must be {expected}, got {value}")
        if not self.weight_low <= self.weight_high:
            raise ValueError(
                f"weight_low ({self.weight_low}) must be <= weight_high ({self.weight_high})"
            )


@dataclass(frozen=True)
class TrainingConfig:
    """One training run: K independent agents, each for ``n_episodes`` episodes."""

    n_episodes: int = 7000
    """Episodes per agent (paper Figure fig:MS_8: 7000)."""
    n_agents: int = 1
    """K independent agents (seeds) trained side by side."""
    seed: int = 0
    """Run seed; agent k uses ``SeedSequence(seed).spawn(K)[k]`` (see ``learning.rng``)."""
    representation: RepresentationConfig = field(
        default_factory=REPRESENTATIONS.default_factory("microstimuli")
    )
    """Stimulus representation of each event (paper: microstimuli, m = 6); any config of
    ``REPRESENTATIONS``."""
    timer: TimerConfig = field(default_factory=TIMERS.default_factory("gp"))
    """How the interval is perceived (paper: GP perception, ``GPTimerConfig()``); any
    config of ``TIMERS``, e.g. ``IdealTimerConfig()`` or ``CountingTimerConfig()``."""
    world: WorldConfig = field(default_factory=WORLDS.default_factory("ou"))
    """The world each agent senses (used only by timers that read frames); any config of
    ``WORLDS``, e.g. ``OUWorldConfig()`` or ``RobotWorldConfig()``."""
    task: TaskConfig = field(default_factory=TaskConfig)
    """The interval-discrimination task."""
    agent: AgentConfig = field(default_factory=AgentConfig)
    """Learner hyperparameters."""
    record_td_errors: bool = True
    """Keep every time step's TD error (``n_agents * n_episodes * ~9`` rows)."""

    def __post_init__(self) -> None:
        if self.n_episodes < 1:
            raise ValueError(f"n_episodes must be >= 1, got {self.n_episodes}")
        if self.n_agents < 1:
            raise ValueError(f"n_agents must be >= 1, got {self.n_agents}")
        if self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed}")
        if not isinstance(self.representation, RepresentationConfig):
            raise ValueError(
                "representation must be a representation config such as MicrostimuliConfig()"
            )
        if not isinstance(self.world, WorldConfig):
            raise ValueError("world must be a world config such as OUWorldConfig()")

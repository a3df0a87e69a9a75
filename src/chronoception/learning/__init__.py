"""From Time to Action: linear Q-learning with eligibility traces (paper eq. (6), Alg. 1).

>>> from chronoception.learning import TrainingConfig, GPTimerConfig, train
>>> result = train(TrainingConfig(n_episodes=7000, n_agents=20, timer=GPTimerConfig()))

The one-agent reference loop is :func:`train_one_agent` (read it top to bottom); the
batched trainer behind :func:`train` gives the same tables for the same seeds.

The names below are imported from their modules on first use (:mod:`chronoception.lazy`).
"""

from typing import TYPE_CHECKING

from chronoception.lazy import lazy_exports

if TYPE_CHECKING:
    from chronoception.learning.agent import train_one_agent
    from chronoception.learning.batched import train_batched
    from chronoception.learning.config import AgentConfig, TrainingConfig
    from chronoception.learning.features import StatePresentation
    from chronoception.learning.metrics import (
        fraction_correct_far_from_boundary,
        reward_time_td_errors,
        td_error_ratio,
        training_psychometric_curve,
    )
    from chronoception.learning.result import TrainingResult, write_parquet
    from chronoception.learning.rng import AgentStreams, agent_streams
    from chronoception.learning.timer_base import TIMERS, Timer, TimerConfig
    from chronoception.learning.timers import CountingTimerConfig, GPTimerConfig, IdealTimerConfig
    from chronoception.learning.training import compare_representations, train
else:
    __getattr__, __dir__ = lazy_exports(__name__, __file__)

__all__ = [
    "TIMERS",
    "AgentConfig",
    "AgentStreams",
    "CountingTimerConfig",
    "GPTimerConfig",
    "IdealTimerConfig",
    "StatePresentation",
    "Timer",
    "TimerConfig",
    "TrainingConfig",
    "TrainingResult",
    "agent_streams",
    "compare_representations",
    "fraction_correct_far_from_boundary",
    "reward_time_td_errors",
    "td_error_ratio",
    "train",
    "train_batched",
    "train_one_agent",
    "training_psychometric_curve",
    "write_parquet",
]

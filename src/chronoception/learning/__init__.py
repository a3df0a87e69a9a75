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
    from chronoception.learning.agent import *
    from chronoception.learning.batched import *
    from chronoception.learning.config import *
    from chronoception.learning.features import StatePresentation as StatePresentation
    from chronoception.learning.metrics import *
    from chronoception.learning.result import TrainingResult as TrainingResult
    from chronoception.learning.result import write_parquet as write_parquet
    from chronoception.learning.rng import AgentStreams as AgentStreams
    from chronoception.learning.rng import agent_streams as agent_streams
    from chronoception.learning.timer_base import *
    from chronoception.learning.timers import CountingTimerConfig as CountingTimerConfig
    from chronoception.learning.timers import GPTimerConfig as GPTimerConfig
    from chronoception.learning.timers import IdealTimerConfig as IdealTimerConfig
    from chronoception.learning.training import *
else:
    __getattr__, __dir__, __all__ = lazy_exports(__name__, __file__)

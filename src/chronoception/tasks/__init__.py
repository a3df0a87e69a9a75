"""The interval-discrimination task (Soares, Atallah & Paton 2016) as Gymnasium environments.

``import chronoception`` registers every variant (:mod:`chronoception.environments`), at
once if Gymnasium is imported, else the moment it is::

    import gymnasium as gym
    import chronoception
    env = gym.make("chronoception/IntervalTiming-v0")               # the paper's task
    env = gym.make("chronoception/IntervalTimingHiddenClock-v0")    # the step clock hidden
    env = gym.make("chronoception/IntervalTimingHiddenClockRobot-v0", render_mode="rgb_array")

The task itself (:class:`TaskConfig`, :func:`transition`, ...) is plain NumPy. The names
below are imported from their modules on first use (:mod:`chronoception.lazy`), so the
task's configuration costs no Gymnasium import.
"""

from typing import TYPE_CHECKING

from chronoception.lazy import lazy_exports

if TYPE_CHECKING:
    from chronoception.environments import ENV_ID as ENV_ID
    from chronoception.environments import ENV_SPECS as ENV_SPECS
    from chronoception.environments import HIDDEN_CLOCK_ENV_ID as HIDDEN_CLOCK_ENV_ID
    from chronoception.environments import HIDDEN_CLOCK_ROBOT_ENV_ID as HIDDEN_CLOCK_ROBOT_ENV_ID
    from chronoception.environments import PAPER_ENV_ID as PAPER_ENV_ID
    from chronoception.environments import register_envs as register_envs
    from chronoception.tasks.env import *
    from chronoception.tasks.interval_timing import *
else:
    __getattr__, __dir__, __all__ = lazy_exports(__name__, __file__)

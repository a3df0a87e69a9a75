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
    from chronoception.environments import (
        ENV_SPECS,
        HIDDEN_CLOCK_ENV_ID,
        HIDDEN_CLOCK_ROBOT_ENV_ID,
        PAPER_ENV_ID,
        register_envs,
    )
    from chronoception.environments import PAPER_ENV_ID as ENV_ID
    from chronoception.tasks.env import (
        HIDDEN_CLOCK_ROBOT_WORLD,
        HIDDEN_CLOCK_WORLD,
        HiddenClockIntervalTimingEnv,
        HiddenClockRobotIntervalTimingEnv,
        IntervalTimingEnv,
        world_config_of,
    )
    from chronoception.tasks.interval_timing import (
        ACTION_NAMES,
        CUE_NAMES,
        MOUSE_INTERVALS_S,
        PHASE_NAMES,
        POINTS_DESCRIPTION,
        Action,
        Cue,
        HiddenClockConfig,
        Phase,
        TaskConfig,
        Transition,
        cue_of_phase,
        frames_in_interval,
        interval_categories,
        sample_interval,
        sample_interval_s,
        transition,
    )
else:
    __getattr__, __dir__ = lazy_exports(__name__, __file__)

__all__ = [
    "ACTION_NAMES",
    "CUE_NAMES",
    "ENV_ID",
    "ENV_SPECS",
    "HIDDEN_CLOCK_ENV_ID",
    "HIDDEN_CLOCK_ROBOT_ENV_ID",
    "HIDDEN_CLOCK_ROBOT_WORLD",
    "HIDDEN_CLOCK_WORLD",
    "MOUSE_INTERVALS_S",
    "PAPER_ENV_ID",
    "PHASE_NAMES",
    "POINTS_DESCRIPTION",
    "Action",
    "Cue",
    "HiddenClockConfig",
    "HiddenClockIntervalTimingEnv",
    "HiddenClockRobotIntervalTimingEnv",
    "IntervalTimingEnv",
    "Phase",
    "TaskConfig",
    "Transition",
    "cue_of_phase",
    "frames_in_interval",
    "interval_categories",
    "register_envs",
    "sample_interval",
    "sample_interval_s",
    "transition",
    "world_config_of",
]

"""The interval-discrimination task (Soares, Atallah & Paton 2016) as in the paper.

The task itself (:class:`TaskConfig`, :func:`transition`, ...) is plain NumPy; the
Gymnasium environment :class:`~chronoception.tasks.env.IntervalTimingEnv` is registered as
``chronoception/IntervalTiming-v0`` when :mod:`chronoception.tasks.env` is imported, which
importing :data:`ENV_ID` or :class:`IntervalTimingEnv` from here does::

    import gymnasium as gym
    from chronoception.tasks import ENV_ID  # registers chronoception/IntervalTiming-v0
    env = gym.make(ENV_ID)

The names below are imported from their modules on first use (:mod:`chronoception.lazy`),
so the task's configuration costs no Gymnasium import.
"""

from typing import TYPE_CHECKING

from chronoception.lazy import lazy_exports

if TYPE_CHECKING:
    from chronoception.tasks.env import ENV_ID, IntervalTimingEnv
    from chronoception.tasks.interval_timing import (
        ACTION_NAMES,
        CUE_NAMES,
        PHASE_NAMES,
        POINTS_DESCRIPTION,
        Action,
        Cue,
        Phase,
        TaskConfig,
        Transition,
        cue_of_phase,
        sample_interval,
        transition,
    )
else:
    __getattr__, __dir__ = lazy_exports(__name__, __file__)

__all__ = [
    "ACTION_NAMES",
    "CUE_NAMES",
    "ENV_ID",
    "PHASE_NAMES",
    "POINTS_DESCRIPTION",
    "Action",
    "Cue",
    "IntervalTimingEnv",
    "Phase",
    "TaskConfig",
    "Transition",
    "cue_of_phase",
    "sample_interval",
    "transition",
]

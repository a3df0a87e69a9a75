"""chronoception: a biologically inspired sense of elapsed time for robots and RL agents.

The package follows the pipeline of Lourenço, Wahlberg & Ventura, "Teaching robots
to perceive time - a reinforcement learning approach" (extended version), one
subpackage per stage, each importing only earlier ones:

* :mod:`chronoception.io` - sensor logs on disk (CSV, NPZ, Parquet, ROS 2 bags) and the
  atomic writer every output goes through.
* :mod:`chronoception.perception` - *From Sensing to Time*: sensor streams as
  Gaussian processes with state-space kernels (the paper's Ornstein-Uhlenbeck, eq. (4)),
  exact O(N) likelihood, calibration by restricted maximum likelihood (eq. (3)) and the
  posterior over the elapsed time between two events (eq. (2)).
* :mod:`chronoception.worlds` - where frames come from: the synthetic OU world and a
  simulated robot with a 2-D LIDAR (MuJoCo), by name in ``WORLDS``.
* :mod:`chronoception.representation` - stimulus representations: Microstimuli
  (eq. (5)), complete serial compound, presence.
* :mod:`chronoception.tasks` - the mouse interval-discrimination task (Soares et al.
  2016) as Gymnasium environments: the paper's variant and the hidden clock
  (:mod:`chronoception.environments`: importing this package registers every variant
  without importing Gymnasium itself).
* :mod:`chronoception.learning` - *From Time to Action*: TD(lambda) with linear Q
  (eq. (6), Algorithm 1), pluggable timers (``TIMERS``), the batched trainer.
* :mod:`chronoception.analysis` - psychometric curves, fits and the mice's data.
* :mod:`chronoception.engines` - sweeps and fits at scale (joblib or Dask).
* :mod:`chronoception.experiments` - one module per result of the paper, ``reproduce``.
* :mod:`chronoception.report` - the report (HTML and figures) of a reproduction.
* :mod:`chronoception.benchmark` - any agent on the variants: probe-trial evaluation
  against the mice, reference agents and the baseline table.

Beside them: :mod:`chronoception.registry` (the registries' machinery),
:mod:`chronoception.bench` (``chronoception bench``, one section per stage) and
:mod:`chronoception.cli` (the command line). The architecture as built, with the
registries, the kernel contract and where each paper equation lives: ``docs/design.md``.
"""

from .environments import register_when_gymnasium_is_imported as _register_envs

_register_envs()

__all__ = ["__version__"]

__version__: str
"""The installed distribution's version (read on first use: ``importlib.metadata`` is slow
to import, and ``chronoception --help`` does not need it)."""


def __getattr__(name: str) -> str:
    if name != "__version__":
        raise AttributeError(f"module 'chronoception' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        value = version("chronoception")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        value = "0.0.0"
    globals()["__version__"] = value
    return value

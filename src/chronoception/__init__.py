"""chronoception: a biologically inspired sense of elapsed time for robots and RL agents.

The package follows the pipeline of Lourenço, Wahlberg & Ventura, "Teaching robots
to perceive time - a reinforcement learning approach" (extended version):

* :mod:`chronoception.perception` - *From Sensing to Time*: sensor streams as
  Gaussian processes with Ornstein-Uhlenbeck (state-space) kernels, exact O(N)
  likelihood, calibration by restricted maximum likelihood and the posterior over
  the elapsed time between two events.
* :mod:`chronoception.worlds` - where frames come from (synthetic OU world, ...).
* :mod:`chronoception.io` - sensor logs on disk (CSV, NPZ, Parquet).

Stages depend only on earlier ones: ``io -> perception -> worlds -> ...``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("chronoception")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = ["__version__"]

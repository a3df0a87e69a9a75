"""Execution at scale: parameter sweeps and model fitting, locally (joblib) or on Dask.

* :func:`run_sweep` / :func:`load_sweep_config` - grids of options x seeds, each cell a
  train/evaluate run committed atomically to ``DIR/results.parquet`` (resumable).
* :func:`fit_behaviour` - the perception and representation parameters that best
  explain an animal's psychometric data, with bootstrap uncertainty.
* :func:`map_unordered` - the one code path of both engines.

The names below are imported from their modules on first use (:mod:`chronoception.lazy`).
"""

from typing import TYPE_CHECKING

from chronoception.lazy import lazy_exports

if TYPE_CHECKING:
    from chronoception.engines.fit import Behaviour as Behaviour
    from chronoception.engines.fit import FitResult as FitResult
    from chronoception.engines.fit import FitSettings as FitSettings
    from chronoception.engines.fit import fit_behaviour as fit_behaviour
    from chronoception.engines.fit import plot_fit as plot_fit
    from chronoception.engines.fit import read_behaviour as read_behaviour
    from chronoception.engines.fit import simulate_behaviour as simulate_behaviour
    from chronoception.engines.options import known_options as known_options
    from chronoception.engines.options import resolve as resolve
    from chronoception.engines.options import training_config as training_config
    from chronoception.engines.sweep import Cell as Cell
    from chronoception.engines.sweep import SweepPlan as SweepPlan
    from chronoception.engines.sweep import load_sweep_config as load_sweep_config
    from chronoception.engines.sweep import parse_sweep_config as parse_sweep_config
    from chronoception.engines.sweep import run_cell as run_cell
    from chronoception.engines.sweep import run_sweep as run_sweep
    from chronoception.executor import ENGINES as ENGINES
    from chronoception.executor import WorkerDied as WorkerDied
    from chronoception.executor import map_unordered as map_unordered
else:
    __getattr__, __dir__, __all__ = lazy_exports(__name__, __file__)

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
    from chronoception.engines.fit import (
        Behaviour,
        FitResult,
        FitSettings,
        fit_behaviour,
        plot_fit,
        read_behaviour,
        simulate_behaviour,
    )
    from chronoception.engines.options import known_options, resolve, training_config
    from chronoception.engines.sweep import (
        Cell,
        SweepPlan,
        load_sweep_config,
        parse_sweep_config,
        run_cell,
        run_sweep,
    )
    from chronoception.executor import ENGINES, WorkerDied, map_unordered
else:
    __getattr__, __dir__ = lazy_exports(__name__, __file__)

__all__ = [
    "ENGINES",
    "Behaviour",
    "Cell",
    "FitResult",
    "FitSettings",
    "SweepPlan",
    "WorkerDied",
    "fit_behaviour",
    "known_options",
    "load_sweep_config",
    "map_unordered",
    "parse_sweep_config",
    "plot_fit",
    "read_behaviour",
    "resolve",
    "run_cell",
    "run_sweep",
    "simulate_behaviour",
    "training_config",
]

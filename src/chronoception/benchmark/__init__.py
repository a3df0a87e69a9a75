"""The interval task as a benchmark for any agent: evaluation, reference agents, baselines.

* :func:`evaluate_agent` -- probe trials at the mice's intervals for any policy (a
  callable or a Stable-Baselines3 model), psychometric result as ``reproduce``'s;
* :mod:`.agents` -- the step counter (tabular Q on the cue history) and the project's TD
  agent through the Gymnasium API, with GP perception or an ideal clock;
* :mod:`.baselines` -- the baseline table (``chronoception baselines``).

Depends on ``tasks``, ``learning``, ``analysis`` and ``experiments`` (the psychometric
summary of ``reproduce``). The names below are imported from their modules on first use
(:mod:`chronoception.lazy`), so the commands' help costs no Gymnasium import.
"""

from typing import TYPE_CHECKING

from chronoception.lazy import lazy_exports

if TYPE_CHECKING:
    from chronoception.benchmark.agents import (
        GPPerception,
        OraclePerception,
        StepCounterAgent,
        TDAgent,
        gp_perception,
    )
    from chronoception.benchmark.evaluation import (
        BENCHMARK_RMSE_MAX,
        evaluate_agent,
        make_env,
        write_evaluation,
    )
    from chronoception.benchmark.policies import SB3Policy, load_sb3_model
else:
    __getattr__, __dir__ = lazy_exports(__name__, __file__)

__all__ = [
    "BENCHMARK_RMSE_MAX",
    "GPPerception",
    "OraclePerception",
    "SB3Policy",
    "StepCounterAgent",
    "TDAgent",
    "evaluate_agent",
    "gp_perception",
    "load_sb3_model",
    "make_env",
    "write_evaluation",
]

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
    from chronoception.benchmark.agents import GPPerception as GPPerception
    from chronoception.benchmark.agents import OraclePerception as OraclePerception
    from chronoception.benchmark.agents import StepCounterAgent as StepCounterAgent
    from chronoception.benchmark.agents import TDAgent as TDAgent
    from chronoception.benchmark.agents import gp_perception as gp_perception
    from chronoception.benchmark.evaluation import BENCHMARK_RMSE_MAX as BENCHMARK_RMSE_MAX
    from chronoception.benchmark.evaluation import evaluate_agent as evaluate_agent
    from chronoception.benchmark.evaluation import make_env as make_env
    from chronoception.benchmark.evaluation import write_evaluation as write_evaluation
    from chronoception.benchmark.policies import SB3Policy as SB3Policy
    from chronoception.benchmark.policies import load_sb3_model as load_sb3_model
else:
    __getattr__, __dir__, __all__ = lazy_exports(__name__, __file__)

"""Agent-agnostic evaluation: probe trials at the mice's intervals, through the Gymnasium API.

:func:`evaluate_agent` runs any policy (a callable, with optional ``reset()``, or a
Stable-Baselines3 model through :class:`~chronoception.benchmark.policies.SB3Policy`) on
a registered variant, presenting each probe interval with
``reset(options={"interval_s": x})`` round-robin (``n_trials`` per interval), and returns
the psychometric result in the form of ``reproduce``'s (``results.json["psychometric"]``:
curve with Wilson intervals, cumulative-Gaussian fit, PSE, Weber fraction, RMSE against
the mice) plus ``"evaluation"``: accuracy with its binomial standard error, choice rate,
monotonicity and the settings. The policy sees the observations only (after the
``observation`` wrapper it was trained with); the choice is read from the environment's
own ``info["choice"]`` at the end of each episode.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ..analysis import PsychometricFitWarning, fit_cumulative_gaussian, fit_psychometric
from ..environments import HIDDEN_CLOCK_ENV_ID
from ..experiments.psychometric import choice_summary
from ..io import atomic_write_text
from ..tasks.interval_timing import MOUSE_INTERVALS_S
from ..tasks.wrappers import observation_wrapper
from .policies import reset_policy

__all__ = [
    "BENCHMARK_RMSE_MAX",
    "UNDETERMINED_FLAGS",
    "evaluate_agent",
    "make_env",
    "undetermined",
    "write_evaluation",
]

#: issue 12's criterion for the GP agent on the hidden clock: RMSE against the mice
BENCHMARK_RMSE_MAX = 0.08

PolicyLike = Callable[[Any], Any]
Wrapper = Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]]


def make_env(
    env_id: str,
    env_kwargs: Mapping[str, Any] | None = None,
    observation: str | Wrapper = "dict",
) -> gym.Env[Any, Any]:
    """``gym.make(env_id, **env_kwargs)`` with the ``observation`` wrapper (a name of
    :data:`~chronoception.tasks.wrappers.OBSERVATIONS` or a wrapper function)."""
    import chronoception.tasks  # noqa: F401  (registers the variants)

    env: gym.Env[Any, Any] = gym.make(env_id, **dict(env_kwargs or {}))
    wrap = observation_wrapper(observation) if isinstance(observation, str) else observation
    return wrap(env)


def _run_episode(
    env: gym.Env[Any, Any], policy: PolicyLike, options: dict[str, Any]
) -> tuple[str, int]:
    """One probe trial: (choice "short"/"long"/"", points)."""
    reset_policy(policy)
    observation, info = env.reset(options=options)
    while True:
        observation, _reward, terminated, truncated, info = env.step(policy(observation))
        if terminated or truncated:
            return str(info.get("choice", "")), int(info.get("points", 0))


def _empty_psychometric() -> dict[str, Any]:
    nan = math.nan
    return {
        "intervals_s": [],
        "p_long": [],
        "n_trials": [],
        "ci95": [],
        "pse_s": nan,
        "sigma_s": nan,
        "weber_fraction": nan,
        "fit_method": "",
        "rmse_vs_mouse": nan,
        "pse_minus_mouse_s": nan,
        "pse_per_agent_s": [],
    }


def evaluate_agent(
    policy: PolicyLike | Sequence[PolicyLike],
    env_id: str = HIDDEN_CLOCK_ENV_ID,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    observation: str | Wrapper = "dict",
    intervals_s: Sequence[float] = MOUSE_INTERVALS_S,
    n_trials: int = 250,
    seed: int = 0,
) -> dict[str, Any]:
    """Probe-trial psychometric evaluation of one policy or several (agents pooled).

    Parameters
    ----------
    policy
        ``policy(observation) -> action`` (optionally with ``reset()``), or a sequence of
        them: agent ``k`` runs on its own environment seeded ``seed + k``.
    env_id
        A registered variant (default: the hidden clock).
    env_kwargs
        Keyword arguments of ``gym.make`` (e.g. ``{"world": "robot"}``).
    observation
        The observation wrapper the policy expects (``"dict"``, ``"cue"``,
        ``"cue-stack:K"``, ``"flat"``, or a wrapper function).
    intervals_s
        Probe intervals (default: the mice's eight).
    n_trials
        Trials per interval and agent (8 x 250 = 2000 episodes per agent by default).
    seed
        The environments' seed.

    Returns
    -------
    dict
        ``"psychometric"`` (reproduce's fields, with ``env_id`` and ``n_agents``),
        ``"evaluation"`` (``accuracy``, ``accuracy_se``, ``chance_se``, ``n_episodes``,
        ``choice_rate``, ``mean_points``, ``accuracy_per_interval``, ``monotone``,
        ``rmse_max``, ``rmse_ok``, settings) and ``"fits"`` (``no_lapse`` and
        ``with_lapses``: :meth:`~chronoception.analysis.PsychometricFit.to_dict`, with
        95 % intervals and flags; None without choices).
    """
    policies = list(policy) if isinstance(policy, Sequence) else [policy]
    if not policies or not all(callable(p) for p in policies):
        raise TypeError("policy must be a callable (observation -> action) or a list of them")
    probes = [float(x) for x in intervals_s]
    if not probes or not all(math.isfinite(x) and x > 0 for x in probes):
        raise ValueError("intervals_s must be positive seconds")
    if not isinstance(n_trials, int) or n_trials < 1:
        raise ValueError(f"n_trials must be a positive integer, got {n_trials!r}")
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    kwargs = dict(env_kwargs or {})
    x_all: list[float] = []
    choice_all: list[str] = []
    points_all: list[int] = []
    agent_all: list[int] = []
    for k, agent in enumerate(policies):
        env = make_env(env_id, kwargs, observation)
        env.reset(seed=seed + k)
        for _ in range(n_trials):
            for x in probes:
                choice, score = _run_episode(env, agent, {"interval_s": x})
                x_all.append(x)
                choice_all.append(choice)
                points_all.append(score)
                agent_all.append(k)
        env.close()
    x_arr = np.array(x_all)
    choices = np.array(choice_all)
    points = np.array(points_all)
    agents = np.array(agent_all, dtype=np.int64)
    chose = choices != ""
    fits: dict[str, Any] = {"no_lapse": None, "with_lapses": None}
    if chose.any():
        with warnings.catch_warnings():  # said once below, with the pooled fit's flags
            warnings.simplefilter("ignore", PsychometricFitWarning)
            psychometric = choice_summary(x_arr[chose], choices[chose] == "long", agents[chose])
        fits = _fits(psychometric)
        reason = undetermined(fits["no_lapse"])
        if reason:
            warnings.warn(
                f"the psychometric curve is {reason}: its PSE and Weber fraction are "
                "undetermined (see fits.no_lapse.flags)",
                PsychometricFitWarning,
                stacklevel=2,
            )
    else:
        psychometric = _empty_psychometric()
    psychometric["env_id"] = env_id
    psychometric["n_agents"] = len(policies)
    correct = points == 4
    n = int(correct.size)
    accuracy = float(correct.mean())
    p_long = np.asarray(psychometric["p_long"], dtype=np.float64)
    rmse = float(psychometric["rmse_vs_mouse"])
    evaluation = {
        "env_id": env_id,
        "env_kwargs": _jsonable(kwargs),
        "observation": observation if isinstance(observation, str) else repr(observation),
        "intervals_s": probes,
        "n_trials_per_interval": n_trials,
        "n_agents": len(policies),
        "n_episodes": n,
        "seed": seed,
        "accuracy": accuracy,
        "accuracy_se": math.sqrt(accuracy * (1 - accuracy) / n),
        "chance_se": math.sqrt(0.25 / n),
        "choice_rate": float(chose.mean()),
        "mean_points": float(points.mean()),
        "accuracy_per_interval": [float(correct[x_arr == x].mean()) for x in probes],
        # never decreasing, and rising overall (a flat curve is not a psychometric one)
        "monotone": bool(
            p_long.size > 1 and np.all(np.diff(p_long) >= 0) and p_long[-1] > p_long[0]
        ),
        "rmse_max": BENCHMARK_RMSE_MAX,
        "rmse_ok": bool(rmse <= BENCHMARK_RMSE_MAX),
    }
    return {"psychometric": psychometric, "evaluation": evaluation, "fits": fits}


#: fit flags under which a curve has no PSE or Weber fraction
UNDETERMINED_FLAGS = ("all_equal_responses", "complete_separation", "pse_outside_range")


def undetermined(fit: Mapping[str, Any] | None) -> str:
    """Why a fit (``PsychometricFit.to_dict()``) gives no PSE: "flat", "a step", "without
    a midpoint in the tested range", or "" when it does."""
    if fit is None:
        return "empty"
    flags = set(fit.get("flags", [])) & set(UNDETERMINED_FLAGS)
    if "all_equal_responses" in flags:
        return "flat"
    if "complete_separation" in flags:
        return "a step"
    if flags:
        return "without a midpoint in the tested range"
    return ""


def _fits(psychometric: Mapping[str, Any]) -> dict[str, Any]:
    """The curve's fits with 95 % profile-likelihood intervals and flags (``analysis``):
    without lapses (the package's PSE) and with coin-flip lapses (guess = lapse rate)."""
    x, p, n = (
        np.asarray(psychometric[k], dtype=np.float64) for k in ("intervals_s", "p_long", "n_trials")
    )
    if x.size < 2:
        return {"no_lapse": None, "with_lapses": None}
    plain = fit_cumulative_gaussian(x, p, n, on_unconstrained="ignore")
    lapses = fit_psychometric(
        x, p, n, guess_rate="equal", lapse_rate="free", on_unconstrained="ignore"
    )
    return {"no_lapse": plain.to_dict(), "with_lapses": lapses.to_dict()}


def _jsonable(value: Any) -> Any:
    """``value`` as JSON data (configs and other objects by their repr)."""
    try:
        json.dumps(value, allow_nan=True)
        return value
    except TypeError:
        if isinstance(value, Mapping):
            return {str(k): _jsonable(v) for k, v in value.items()}
        return repr(value)


def write_evaluation(result: Mapping[str, Any], out_dir: str | Path) -> Path:
    """Write ``out_dir/evaluation.json`` atomically (NaN written as null); returns its path."""
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "evaluation.json"
    atomic_write_text(path, json.dumps(_nan_to_none(result), indent=2, allow_nan=False))
    return path


def _nan_to_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_nan_to_none(v) for v in value]
    return value

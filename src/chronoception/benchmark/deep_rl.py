"""Off-the-shelf deep RL agents (Stable-Baselines3, default hyperparameters) on the variants.

Optional: needs the ``sb3`` extra (``pip install 'chronoception[sb3]'``: stable-baselines3,
sb3-contrib and torch). Imported only when used.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .evaluation import make_env
from .policies import SB3_ALGORITHMS

__all__ = ["POLICY_OF", "train_sb3"]

#: the Stable-Baselines3 policy network of each algorithm on a flat Box observation
POLICY_OF: dict[str, str] = {
    "a2c": "MlpPolicy",
    "dqn": "MlpPolicy",
    "ppo": "MlpPolicy",
    "qrdqn": "MlpPolicy",
    "recurrent-ppo": "MlpLstmPolicy",
}


def train_sb3(
    algorithm: str,
    env_id: str,
    *,
    observation: str,
    total_timesteps: int,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    torch_threads: int = 1,
) -> Any:
    """Train a Stable-Baselines3 ``algorithm`` with its default hyperparameters.

    Parameters
    ----------
    algorithm
        A key of :data:`~chronoception.benchmark.policies.SB3_ALGORITHMS`.
    env_id, env_kwargs
        The variant (``gym.make`` arguments).
    observation
        Its observation wrapper: ``"cue"``, ``"cue-stack:K"`` or ``"flat"`` (a ``Box``).
    total_timesteps
        Training budget in environment steps.
    seed
        The algorithm's and the environment's seed.
    torch_threads
        Threads torch may use (1: share the machine).
    """
    import importlib

    import torch

    if algorithm not in SB3_ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; known: {', '.join(SB3_ALGORITHMS)}")
    if observation == "dict":
        raise ValueError("train_sb3 needs a flat observation: 'cue', 'cue-stack:K' or 'flat'")
    torch.set_num_threads(torch_threads)
    module_name, class_name = SB3_ALGORITHMS[algorithm]
    algorithm_class = getattr(importlib.import_module(module_name), class_name)
    env = make_env(env_id, env_kwargs, observation)
    model = algorithm_class(POLICY_OF[algorithm], env, seed=seed, verbose=0, device="cpu")
    model.learn(total_timesteps=total_timesteps)
    env.close()
    return model

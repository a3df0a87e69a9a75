"""Policies the evaluation runs: any callable, with optional memory, or a Stable-Baselines3 model.

A *policy* maps an observation (as the environment, after any wrappers, gives it) to an
action. It may keep memory within an episode: if it has a ``reset()`` method, that is
called before every episode. Nothing else is asked of it, so a plain function
``lambda obs: 1`` is a policy, and so is :class:`SB3Policy` around a trained model
(recurrent ones included: the LSTM state is carried within the episode and reset
between episodes).

Stable-Baselines3 is an optional extra (``pip install chronoception[sb3]``); this module
imports it only inside :func:`load_sb3_model`.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["SB3_ALGORITHMS", "Policy", "SB3Policy", "load_sb3_model", "reset_policy"]


@runtime_checkable
class Policy(Protocol):
    """``policy(observation) -> action``; optionally ``reset()`` before each episode."""

    def __call__(self, observation: Any) -> Any: ...


def reset_policy(policy: Callable[[Any], Any]) -> None:
    """Call ``policy.reset()`` if it has one (a new episode starts)."""
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()


class SB3Policy:
    """A Stable-Baselines3 model as a policy (``model.predict``, deterministic by default).

    Recurrent models (sb3-contrib's ``RecurrentPPO``) get their hidden state carried
    through the episode and ``episode_start`` set on its first step; for the others both
    are ignored by ``predict``.
    """

    def __init__(self, model: Any, deterministic: bool = True) -> None:
        if not callable(getattr(model, "predict", None)):
            raise TypeError(f"expected a Stable-Baselines3 model (with predict), got {model!r}")
        self.model = model
        self.deterministic = deterministic
        self._state: Any = None
        self._start = True

    def reset(self) -> None:
        """Forget the recurrent state: a new episode."""
        self._state, self._start = None, True

    def __call__(self, observation: Any) -> int:
        action, self._state = self.model.predict(
            observation,
            state=self._state,
            episode_start=np.array([self._start]),
            deterministic=self.deterministic,
        )
        self._start = False
        return int(np.asarray(action).reshape(-1)[0])


#: algorithm name -> (module, class); ``"auto"`` reads it from the saved model
SB3_ALGORITHMS: dict[str, tuple[str, str]] = {
    "a2c": ("stable_baselines3", "A2C"),
    "dqn": ("stable_baselines3", "DQN"),
    "ppo": ("stable_baselines3", "PPO"),
    "qrdqn": ("sb3_contrib", "QRDQN"),
    "recurrent-ppo": ("sb3_contrib", "RecurrentPPO"),
}
# where the saved policy class lives -> algorithm name
_POLICY_MODULES = {
    "stable_baselines3.dqn.policies": "dqn",
    "sb3_contrib.qrdqn.policies": "qrdqn",
    "sb3_contrib.common.recurrent.policies": "recurrent-ppo",
}


def _algorithm_of(path: Path) -> str:
    """The algorithm of a saved model, from its ``data`` entry (the policy class)."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a saved Stable-Baselines3 model ({exc})") from None
    policy = data.get("policy_class", {})
    module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    if module in _POLICY_MODULES:
        return _POLICY_MODULES[module]
    raise ValueError(
        f"{path}: cannot tell the algorithm from its policy ({module or 'unknown'}); give it "
        f"with --algo ({', '.join(SB3_ALGORITHMS)})"
    )


def load_sb3_model(path: str | Path, algorithm: str = "auto") -> Any:
    """Load a saved Stable-Baselines3 model (``model.zip``) on the CPU.

    ``algorithm``: a key of :data:`SB3_ALGORITHMS`, or ``"auto"`` (DQN, QR-DQN and
    recurrent PPO are recognised from the saved policy; PPO and A2C share a policy
    class, so name them).
    """
    import importlib

    file = Path(path)
    if not file.is_file():
        raise ValueError(f"{file}: no such model file")
    name = _algorithm_of(file) if algorithm == "auto" else algorithm
    if name not in SB3_ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; known: auto, {', '.join(SB3_ALGORITHMS)}")
    module_name, class_name = SB3_ALGORITHMS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError:
        raise ValueError(
            f"loading a {class_name} model needs {module_name}: pip install 'chronoception[sb3]'"
        ) from None
    return getattr(module, class_name).load(file, device="cpu")

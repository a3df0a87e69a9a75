"""Reference agents that learn the task through the Gymnasium API: the step counter and the
project's TD agent (Microstimuli, linear Q(lambda)) with GP perception or an ideal clock.

* :class:`StepCounterAgent` -- tabular Q-learning on the whole history of cues since the
  episode began: the best a learner can do by counting steps (a perfect step memory). On
  the paper's variant the history *is* the interval, so it learns the task perfectly; on
  the hidden clock every trial has the same history, so it cannot beat chance.
* :class:`TDAgent` -- the paper's agent (Algorithm 1; the update lines of
  :func:`~chronoception.learning.train_one_agent`, with the paper's hyperparameters) driven
  by observations only: it tells the tones apart by its memory of the first, records the
  frames it observes from tone 1 to tone 2, and at the second tone deploys its
  microstimuli at the perceived interval ``tau_hat / time_unit_s`` task steps. Perception
  is pluggable: :class:`GPPerception` (the frames, paper "From Sensing to Time") or
  :class:`OraclePerception` (the true interval from
  :class:`~chronoception.tasks.wrappers.OracleIntervalObservation`: the ideal clock).

``agent.train(env, n_episodes)`` learns online (epsilon-greedy); ``agent.policy()`` is the
frozen greedy policy (a :class:`~chronoception.benchmark.policies.Policy` with memory).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from ..arrays import FloatArray
from ..experiments.config import ReproduceConfig
from ..experiments.time_estimation import calibrate_robot
from ..learning import AgentConfig, GPTimerConfig, StatePresentation
from ..learning.kernels import linear_q
from ..learning.timers import GPTimer
from ..perception import Calibration
from ..representation import MicrostimuliConfig, RepresentationConfig
from ..tasks.interval_timing import Action, Cue, Phase
from ..worlds import RobotWorldConfig, SensorSubsetConfig, WorldConfig

__all__ = [
    "GPPerception",
    "OraclePerception",
    "Perception",
    "StepCounterAgent",
    "TDAgent",
    "gp_perception",
]

N_ACTIONS = len(Action)
_START, _WAIT = int(Action.START), int(Action.WAIT)


# ----------------------------------------------------------------------------- perception
class Perception(Protocol):
    """Perceived interval (s) from the frames observed between the tones and the
    observation at the second tone."""

    def perceive(self, frames: FloatArray, observation: dict[str, Any]) -> float: ...


@dataclass(frozen=True)
class GPPerception:
    """GP perception (the package's :class:`~chronoception.learning.timers.GPTimer`): the N
    real frames nearest an even grid, MAP of the elapsed time under the calibration."""

    calibration: Calibration
    n_frames: int = 60

    def perceive(self, frames: FloatArray, observation: dict[str, Any]) -> float:
        """MAP estimate (s); the observation is not used."""
        timer = GPTimer(self.calibration, self.n_frames)
        return float(timer.perceive(np.array([np.nan]), [frames])[0])


@dataclass(frozen=True)
class OraclePerception:
    """The ideal clock: the true interval, read from the oracle wrapper's ``"interval_s"``."""

    def perceive(self, frames: FloatArray, observation: dict[str, Any]) -> float:
        """The true interval (s)."""
        if "interval_s" not in observation:
            raise ValueError(
                "the ideal clock reads the true interval: wrap the env in "
                "chronoception.tasks.wrappers.OracleIntervalObservation"
            )
        return float(np.asarray(observation["interval_s"]).reshape(-1)[0])


def gp_perception(
    world: WorldConfig, seed: int, timer: GPTimerConfig | None = None
) -> GPPerception:
    """GP perception calibrated on a recording of a world built from ``world`` (its own
    copy, reset with ``seed``; the benchmark's world is never touched).

    The package's best recipe for each world: a robot's LIDAR (a ``RobotWorldConfig``, or
    a sensor subset of one) is calibrated as ``reproduce --world robot`` calibrates its
    agents (:func:`~chronoception.experiments.time_estimation.calibrate_robot`: two OU
    terms per beam, two warmed-up runs of 300 s); any other world as ``train`` calibrates
    its agents (``timer``'s recipe, default ``GPTimerConfig()``: 30 s, one OU kernel).
    """
    config = timer if timer is not None else GPTimerConfig()
    robot = world.world if isinstance(world, SensorSubsetConfig) else world
    if timer is None and isinstance(robot, RobotWorldConfig):
        subset = world if isinstance(world, SensorSubsetConfig) else SensorSubsetConfig(world)
        cal, _ = calibrate_robot(
            ReproduceConfig.make(seed=0, world="robot"), np.random.default_rng(seed), subset
        )
        return GPPerception(cal, config.n_frames)
    built = world.build()
    built.reset(seed=seed)
    gp = config.build(built, np.random.default_rng(seed))
    assert isinstance(gp, GPTimer)
    return GPPerception(gp.calibration, gp.n_frames)


# ----------------------------------------------------------------------------- step counter
class StepCounterAgent:
    """Tabular Q-learning on the cue history since the episode began (a perfect step memory).

    Parameters
    ----------
    seed
        Exploration stream.
    alpha, gamma
        Step size and discount of one-step Q-learning.
    epsilon_start, epsilon_decay, epsilon_min
        epsilon-greedy exploration, decayed once per step.
    """

    def __init__(
        self,
        seed: int = 0,
        alpha: float = 0.2,
        gamma: float = 0.9,
        epsilon_start: float = 0.3,
        epsilon_decay: float = 0.9995,
        epsilon_min: float = 0.01,
    ) -> None:
        self.rng = np.random.default_rng(seed)
        self.alpha, self.gamma = alpha, gamma
        self.epsilon, self.epsilon_decay, self.epsilon_min = (
            epsilon_start,
            epsilon_decay,
            epsilon_min,
        )
        self.q: dict[tuple[int, ...], FloatArray] = {}

    def _values(self, history: tuple[int, ...]) -> FloatArray:
        if history not in self.q:
            self.q[history] = np.zeros(N_ACTIONS)
        return self.q[history]

    def train(self, env: gym.Env[Any, Any], n_episodes: int) -> StepCounterAgent:
        """Learn online for ``n_episodes`` (``env`` must be reset with a seed first or
        not at all; the agent never calls ``reset(seed=...)``)."""
        for _ in range(n_episodes):
            observation, _ = env.reset()
            history: tuple[int, ...] = (int(observation["cue"]),)
            done = False
            while not done:
                q = self._values(history)
                explore = self.rng.random() < self.epsilon
                action = int(self.rng.integers(N_ACTIONS)) if explore else int(np.argmax(q))
                observation, reward, terminated, truncated, _ = env.step(action)
                next_history = (*history, int(observation["cue"]))
                target = float(reward)
                if not terminated:
                    target += self.gamma * float(np.max(self._values(next_history)))
                q[action] += self.alpha * (target - q[action])
                self.epsilon = max(self.epsilon_min, self.epsilon * self.epsilon_decay)
                history, done = next_history, terminated or truncated
        return self

    def policy(self) -> Callable[[Any], int]:
        """The greedy policy (frozen table; unseen histories: Wait)."""
        table = {key: int(np.argmax(values)) for key, values in self.q.items()}
        return _StepCounterPolicy(table)


class _StepCounterPolicy:
    def __init__(self, table: dict[tuple[int, ...], int]) -> None:
        self.table = table
        self.history: tuple[int, ...] = ()

    def reset(self) -> None:
        self.history = ()

    def __call__(self, observation: dict[str, Any]) -> int:
        self.history = (*self.history, int(observation["cue"]))
        return self.table.get(self.history, _WAIT)


# ----------------------------------------------------------------------------- TD agent
class _Memory:
    """What the TD agent remembers within an episode, from its observations and actions."""

    def __init__(self) -> None:
        self.phase = int(Phase.INIT)
        self.counter = 0
        self.perceived_steps = np.nan
        self.recorded: list[FloatArray] = []

    def update(
        self,
        action: int,
        observation: dict[str, Any],
        perceive: Callable[[FloatArray, dict[str, Any]], float],
        time_unit_s: float,
    ) -> None:
        cue = int(observation["cue"])
        frames = np.asarray(observation["frames"])[: int(observation["n_frames"])]
        if self.phase == Phase.INIT:
            if action == _START and cue == Cue.TONE:
                # tone 1: its observation's last frame is the frame at the first tone
                self.phase, self.counter = int(Phase.TONE1), 0
                self.recorded = [frames[-1:]] if len(frames) else []
            else:
                self.counter += 1
        elif self.phase in (Phase.TONE1, Phase.INTERVAL):
            if action != _WAIT:
                return  # anything but Wait ends the episode here (paper tab:RLtask)
            self.recorded.append(frames)
            if cue == Cue.INTERVAL:
                self.phase, self.counter = int(Phase.INTERVAL), self.counter + 1
            elif cue == Cue.TONE:
                # tone 2: Algorithm 1, "estimate tau and deploy x_tau"
                between = np.concatenate(self.recorded) if self.recorded else frames
                self.perceived_steps = perceive(between, observation) / time_unit_s
                self.phase, self.counter = int(Phase.TONE2), 0
        else:
            self.counter += 1


class TDAgent:
    """The paper's TD agent (Microstimuli, linear Q(lambda)) acting through the Gymnasium API.

    Parameters
    ----------
    perception
        How it perceives the interval (:class:`GPPerception`, :class:`OraclePerception`).
    representation
        Stimulus representation (paper: microstimuli, m = 6).
    agent
        Learner hyperparameters (paper appendix).
    time_unit_s
        The microstimuli's time unit: a perceived ``tau_hat`` seconds enters as
        ``tau_hat / time_unit_s`` steps (the paper's task step, 0.3 s).
    seed
        Initial weights and exploration.
    """

    def __init__(
        self,
        perception: Perception,
        representation: RepresentationConfig | None = None,
        agent: AgentConfig | None = None,
        time_unit_s: float = 0.3,
        seed: int = 0,
    ) -> None:
        self.perception = perception
        self.hp = agent if agent is not None else AgentConfig()
        rep = representation if representation is not None else MicrostimuliConfig()
        self.presentation = StatePresentation(rep.build())
        self.time_unit_s = time_unit_s
        init, policy = np.random.SeedSequence(seed).spawn(2)
        self._policy_rng = np.random.default_rng(policy)
        # Algorithm 1, line 1: weights w_a(j) uniform in [0, 1], one vector per action.
        self.weights = np.random.default_rng(init).uniform(
            self.hp.weight_low, self.hp.weight_high, size=(N_ACTIONS, self.presentation.n_features)
        )
        self.epsilon = self.hp.epsilon_start

    def _features(self, memory: _Memory) -> FloatArray:
        x: FloatArray = self.presentation.features(
            memory.phase, memory.counter, memory.perceived_steps
        )
        return x

    def train(
        self,
        env: gym.Env[Any, Any],
        n_episodes: int,
        on_episode: Callable[[dict[str, Any]], None] | None = None,
    ) -> TDAgent:
        """Learn online for ``n_episodes`` (paper eq. (6), epsilon-greedy, traces per episode).

        ``on_episode`` receives each episode's last ``info`` (e.g. to count points).
        """
        hp = self.hp
        trace_decay = hp.gamma * hp.eta
        for _ in range(n_episodes):
            observation, info = env.reset()
            memory = _Memory()
            features = self._features(memory)
            traces = np.zeros_like(self.weights)
            done = False
            while not done:
                q_values = linear_q(self.weights, features)  # Q(s, a) = w_a^T x(s), eq. (5)
                u_explore, u_action = self._policy_rng.random(2)
                greedy = int(np.argmax(q_values))
                action = int(u_action * N_ACTIONS) if u_explore < self.epsilon else greedy
                observation, reward, terminated, truncated, info = env.step(action)
                memory.update(action, observation, self.perception.perceive, self.time_unit_s)
                next_features = self._features(memory)
                # delta_t = r_t + gamma max_a Q(s_{t+1}, a) - Q(s_t, a_t), eq. (6)
                next_max = (
                    0.0 if terminated else float(np.max(linear_q(self.weights, next_features)))
                )
                td_error = float(reward) + hp.gamma * next_max - float(q_values[action])
                # e_{t+1} = gamma eta e_t + x_t(s_t, a_t), eq. (6)
                if hp.watkins and q_values[action] != q_values[greedy]:
                    traces[:] = 0.0
                else:
                    traces *= trace_decay
                traces[action] += features
                self.weights += (hp.alpha * td_error) * traces  # w_{t+1}, eq. (6)
                self.epsilon *= hp.epsilon_decay  # once per time step (paper appendix)
                features, done = next_features, terminated or truncated
            if on_episode is not None:
                on_episode(info)
        return self

    def policy(self) -> Callable[[Any], int]:
        """The greedy policy with frozen weights (epsilon 0), remembering its episode."""
        return _TDPolicy(self.weights.copy(), self.presentation, self.perception, self.time_unit_s)


class _TDPolicy:
    def __init__(
        self,
        weights: FloatArray,
        presentation: StatePresentation,
        perception: Perception,
        time_unit_s: float,
    ) -> None:
        self.weights = weights
        self.presentation = presentation
        self.perception = perception
        self.time_unit_s = time_unit_s
        self.memory = _Memory()
        self.last_action: int | None = None

    def reset(self) -> None:
        self.memory = _Memory()
        self.last_action = None

    def __call__(self, observation: dict[str, Any]) -> int:
        if self.last_action is not None:
            self.memory.update(
                self.last_action, observation, self.perception.perceive, self.time_unit_s
            )
        x = self.presentation.features(
            self.memory.phase, self.memory.counter, self.memory.perceived_steps
        )
        self.last_action = int(np.argmax(linear_q(self.weights, x)))
        return self.last_action

"""The one-agent reference: linear Q-learning with eligibility traces (paper Algorithm 1).

Read top to bottom; every update line cites the paper. The batched trainer
(:mod:`chronoception.learning.batched`) is its fast twin and must give identical tables.
"""

from __future__ import annotations

import math

import numpy as np

from chronoception.learning.config import TrainingConfig
from chronoception.learning.features import StatePresentation
from chronoception.learning.kernels import linear_q
from chronoception.learning.result import (
    TrainingResult,
    empty_td_table,
    episode_table,
    td_table,
)
from chronoception.learning.rng import agent_streams
from chronoception.tasks.interval_timing import Action, Phase, sample_interval, transition

__all__ = ["train_one_agent"]

N_ACTIONS = len(Action)


def train_one_agent(config: TrainingConfig, agent_index: int = 0) -> TrainingResult:
    """Train agent ``agent_index`` of ``config`` alone (``config.n_agents`` is ignored).

    Its random streams are those it would have among any number of agents, so K calls
    reproduce one batched run of K agents exactly.
    """
    task, hp = config.task, config.agent
    presentation = StatePresentation(config.representation.build())
    streams = agent_streams(config.seed, agent_index)
    world = None
    if config.timer.needs_frames:
        world = config.world.build()
        world.reset(seed=streams.world)
    timer = config.timer.build(world, streams.timer)

    # Algorithm 1, line 1: weights w_a(j) uniform in [0, 1], one vector per action.
    weights = streams.init.uniform(
        hp.weight_low, hp.weight_high, size=(N_ACTIONS, presentation.n_features)
    )
    epsilon = hp.epsilon_start
    trace_decay = hp.gamma * hp.eta
    last_frame = None  # the world's most recent frame, to start an interval's recording

    episode_rows: list[tuple[float, float, int, int, float, int]] = []
    td_rows: list[tuple[int, int, float, int]] = []
    for episode in range(config.n_episodes):
        # Paper appendix: short or long with probability 1/2, uniform within the category.
        u_category, u_within = streams.task.random(2)
        interval, long_ok, short_ok = sample_interval(u_category, u_within, task)
        interval_s = int(interval) * task.step_s
        phase, counter = int(Phase.INIT), 0  # Algorithm 1: initialise s_0
        perceived_steps = math.nan  # tau_hat / step_s, known from the second tone on
        recorded: list[np.ndarray] = []  # frames between the tones (Algorithm 1: collect data)
        traces = np.zeros_like(weights)  # eligibility traces start empty in every episode
        features = presentation.features(phase, counter, perceived_steps)  # x(s_0), eq. (5)
        epsilon_at_start, choice, points = epsilon, -1, 0

        for step in range(task.max_episode_steps):
            q_values = linear_q(weights, features)  # Q(s_t, a) = w_a^T x(s_t), eq. (5)
            # epsilon-greedy (paper appendix eq. (action)); both uniforms always drawn.
            u_explore, u_action = streams.policy.random(2)
            greedy = int(np.argmax(q_values))
            action = int(u_action * N_ACTIONS) if u_explore < epsilon else greedy

            if world is not None:  # the world runs on whatever the agent does
                _, frames = world.advance(task.step_s)
                if phase in (Phase.TONE1, Phase.INTERVAL):
                    if not recorded and last_frame is not None:
                        recorded.append(last_frame)  # the frame at the first tone
                    recorded.append(frames)
                if len(frames):
                    last_frame = frames[-1:]

            # Take a_t, observe r_t and s_{t+1} (paper tab:RLtask).
            out = transition(phase, counter, interval, long_ok, short_ok, action, task)
            reward, terminated = float(out.reward), bool(out.terminated)
            if out.reached_tone2:
                # Algorithm 1: at the second stimulus estimate tau and deploy x_tau.
                frames_between = [np.concatenate(recorded)] if world is not None else None
                perceived_s = timer.perceive(np.array([interval_s]), frames_between)[0]
                perceived_steps = perceived_s / task.step_s
            truncated = not terminated and step + 1 == task.max_episode_steps
            next_features = presentation.features(out.phase, out.counter, perceived_steps)

            # delta_t = r_t + gamma max_a Q(s_{t+1}, a) - Q(s_t, a_t), eq. (6); Q = 0 after
            # a terminal transition.
            next_max = 0.0 if terminated else float(np.max(linear_q(weights, next_features)))
            td_error = reward + hp.gamma * next_max - float(q_values[action])
            # e_{t+1} = gamma eta e_t + x_t(s_t, a_t), eq. (6): the trace of the action taken.
            if hp.watkins and q_values[action] != q_values[greedy]:
                traces[:] = 0.0  # option: Watkins's cut after an exploratory action
            else:
                traces *= trace_decay
            traces[action] += features
            # w_{t+1} = w_t + alpha delta_t e_t, eq. (6).
            weights += (hp.alpha * td_error) * traces
            # epsilon_t = Gamma epsilon_{t-1}: once per time step (paper appendix).
            epsilon *= hp.epsilon_decay

            td_rows.append((episode, step, td_error, phase))
            if int(out.choice) >= 0:
                choice = int(out.choice)
            points = int(out.points)
            if terminated or truncated:
                perceived_s_out = perceived_steps * task.step_s
                episode_rows.append(
                    (interval_s, perceived_s_out, choice, points, epsilon_at_start, step + 1)
                )
                break
            phase, counter, features = int(out.phase), int(out.counter), next_features

    return _result_of_one_agent(agent_index, episode_rows, td_rows, weights, config)


def _result_of_one_agent(
    agent_index: int,
    episode_rows: list[tuple[float, float, int, int, float, int]],
    td_rows: list[tuple[int, int, float, int]],
    weights: np.ndarray,
    config: TrainingConfig,
) -> TrainingResult:
    n = len(episode_rows)
    interval_s, perceived_s, choice, points, epsilon, n_steps = (
        np.array(col) for col in zip(*episode_rows, strict=True)
    )
    agent = np.full(n, agent_index, dtype=np.int64)
    episodes = episode_table(
        agent, np.arange(n), interval_s, perceived_s, choice, points, epsilon, n_steps
    )
    if config.record_td_errors:
        ep, st, td, ph = (np.array(col) for col in zip(*td_rows, strict=True))
        td_errors = td_table(np.full(ep.size, agent_index), ep, st, td, ph)
    else:
        td_errors = empty_td_table()
    return TrainingResult(episodes=episodes, td_errors=td_errors, weights=weights[None].copy())

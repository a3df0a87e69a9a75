"""Random streams of one agent, identical whether it trains alone or with K others.

Agent ``k`` of a run with seed ``S`` owns ``np.random.SeedSequence(S).spawn(K)[k]``, which
equals ``SeedSequence(S, spawn_key=(k,))`` for any K, so its numbers do not depend on how
many agents train beside it. That sequence is split into independent streams, each used
in a fixed order by both trainers:

* ``init``: the initial weights (Algorithm 1, line 1), drawn once;
* ``policy``: two uniforms per time step (explore?, which random action), always drawn;
* ``task``: two uniforms per episode (category, interval within the category);
* ``world``: the agent's world (sensor noise and dynamics), used only by the world;
* ``timer``: noise of a noisy clock (pacemaker-accumulator), if any.

Drawing ``n`` doubles in one call gives the same numbers as ``n`` single draws, so the
batched trainer may draw in blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AgentStreams", "agent_seed_sequence", "agent_streams"]


@dataclass(frozen=True)
class AgentStreams:
    """The independent random generators of one agent."""

    init: np.random.Generator
    """Initial weights."""
    policy: np.random.Generator
    """Epsilon-greedy uniforms, two per time step."""
    task: np.random.Generator
    """Interval uniforms, two per episode."""
    world: np.random.Generator
    """Given to the agent's world at reset."""
    timer: np.random.Generator
    """Noise of the agent's clock."""


def agent_seed_sequence(seed: int, agent_index: int) -> np.random.SeedSequence:
    """``SeedSequence(seed).spawn(K)[agent_index]`` for any ``K > agent_index``."""
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    if agent_index < 0:
        raise ValueError(f"agent_index must be >= 0, got {agent_index}")
    return np.random.SeedSequence(seed, spawn_key=(agent_index,))


def agent_streams(seed: int, agent_index: int) -> AgentStreams:
    """The five independent streams of agent ``agent_index`` of a run seeded ``seed``."""
    init, policy, task, world, timer = agent_seed_sequence(seed, agent_index).spawn(5)
    return AgentStreams(
        init=np.random.default_rng(init),
        policy=np.random.default_rng(policy),
        task=np.random.default_rng(task),
        world=np.random.default_rng(world),
        timer=np.random.default_rng(timer),
    )

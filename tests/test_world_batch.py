"""Worlds stepped together (worlds.batch) against each world's own advance."""

from __future__ import annotations

import numpy as np
import pytest

from chronoception.worlds import OUWorldConfig, SensorSubsetConfig
from chronoception.worlds.batch import OUWorldBatch, PerAgentWorlds, batch_worlds


@pytest.mark.parametrize(
    ("spec", "rates"),
    [(None, (0.65,)), ("ou2:rates=0.5/3,scales=1/0.5,noise=0.3", (0.65,)), (None, (0.65, 1.3))],
    ids=["ou", "ou2", "ou-rates-differ"],
)
def test_ou_batch_gives_each_worlds_own_frames_bit_for_bit(
    spec: str | None, rates: tuple[float, ...]
) -> None:
    """Shared rates (step factors computed once for all worlds) and rates that differ
    between worlds (each world's own steps) both give each world's own frames."""
    configs = [
        OUWorldConfig(kernel_spec=spec, mean=0.5, rate=rates[k % len(rates)]) for k in range(6)
    ]
    alone = [c.build() for c in configs]
    together = [c.build() for c in configs]
    for k, (a, b) in enumerate(zip(alone, together, strict=True)):
        a.reset(k)
        b.reset(k)
        a.advance(2.0)  # e.g. a calibration recording before training
        b.advance(2.0)
    batch = batch_worlds(together)
    assert isinstance(batch, OUWorldBatch)
    agents = np.arange(6)
    for tick in range(300):  # several refills of every agent's normals
        if tick in (120, 200):
            agents = agents[1:]  # agents that finished stop advancing
        got = batch.advance(agents, 0.3 if tick % 7 else 0.05)
        ref = np.stack([alone[k].advance(0.3 if tick % 7 else 0.05)[1] for k in agents])
        np.testing.assert_array_equal(got, ref)


def test_other_worlds_take_their_own_advance() -> None:
    config = SensorSubsetConfig(OUWorldConfig(), sensor_step=3)
    worlds = [config.build() for _ in range(3)]
    for k, w in enumerate(worlds):
        w.reset(k)
    batch = batch_worlds(worlds)
    assert isinstance(batch, PerAgentWorlds)
    assert batch.advance(np.arange(3), 0.3).shape == (3, 7, 5)  # scans at 0, 0.05, .., 0.3 s


def test_ou_worlds_on_different_clocks_are_not_stepped_together() -> None:
    worlds = [OUWorldConfig().build() for _ in range(2)]
    worlds[1].advance(1.0)
    assert isinstance(batch_worlds(worlds), PerAgentWorlds)
    with pytest.raises(ValueError, match="at least one world"):
        batch_worlds([])
    batch = batch_worlds([OUWorldConfig().build()])
    with pytest.raises(ValueError, match="finite number >= 0"):
        batch.advance(np.arange(1), -1.0)

"""Worlds stepped together (worlds.batch) against each world's own advance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from chronoception.worlds import (
    OUWorldConfig,
    RobotWorldConfig,
    SensorSubsetConfig,
    SensorSubsetWorld,
)
from chronoception.worlds.batch import OUWorldBatch, PerAgentWorlds, batch_worlds
from chronoception.worlds.normals import _fill, compiled_normals_match, pcg64_states
from chronoception.worlds.robot.batch import RobotWorldBatch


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
    for tick in range(300):  # ticks of 0.3 s and, every 7th, of 0.05 s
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


def test_compiled_normals_are_numpys() -> None:
    """worlds.normals draws Generator.standard_normal's numbers of a PCG64 state (a
    million of them take the ziggurat's wedges and tail many times), and the state
    after them is the generator's."""
    assert compiled_normals_match()
    generators = [np.random.default_rng(seed) for seed in (7, 2**40 + 3)]
    states = pcg64_states(generators)
    assert states is not None
    got = np.empty((2, 500_000))
    _fill(states, got)
    np.testing.assert_array_equal(got, np.stack([g.standard_normal(500_000) for g in generators]))
    np.testing.assert_array_equal(states, pcg64_states(generators))


def test_ou_worlds_without_their_own_pcg64_are_stepped_one_by_one() -> None:
    """The batch draws from copies of PCG64 states: worlds of another bit generator, or
    sharing one generator, keep their own advance (same frames either way)."""
    other = [OUWorldConfig().build() for _ in range(2)]
    for k, w in enumerate(other):
        w.reset(np.random.Generator(np.random.MT19937(k)))
    assert isinstance(batch_worlds(other), PerAgentWorlds)
    shared = [OUWorldConfig().build() for _ in range(2)]
    generator = np.random.default_rng(0)
    for w in shared:
        w.reset(generator)
    assert isinstance(batch_worlds(shared), PerAgentWorlds)


def _robot(**changes: object) -> RobotWorldConfig:
    """A small robot room (few beams: fast) with the learning agents' motion by default."""
    base = {"n_beams": 60, "robot_speed_m_s": 0.0, "robot_turn_rate_rad_s": 0.5}
    return dataclasses.replace(RobotWorldConfig(), **{**base, **changes})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "config",
    [
        SensorSubsetConfig(_robot(), sensor_step=7),
        _robot(robot_speed_m_s=0.6, miss="nan", n_moving_obstacles=1),
        SensorSubsetConfig(_robot(robot_behaviour="wall-follow", actuation_scale=0.9), 5),
        _robot(lidar_mount=(0.12, -0.05, 1.2)),
    ],
    ids=["turning-subset", "wandering-all-beams", "wall-follow", "mounted-lidar"],
)
@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-casts", "binding-casts"])
def test_robot_batch_gives_each_worlds_own_frames_bit_for_bit(
    config: object, compiled: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every frame the batch casts is the world's own (a tick of every world in one
    compiled call, its normals drawn there, only the beams read cast, in one compiled
    loop or by the binding), the frames nobody reads are skipped (NaN) without changing
    what comes after, and the worlds end where their own advance leaves them. World 2
    made its own MjData before (the others share one)."""
    from chronoception.worlds.robot import raycast

    if not compiled:
        monkeypatch.setattr(raycast, "compiled_casts_match", lambda: False)
    alone = [config.build() for _ in range(4)]  # type: ignore[attr-defined]
    together = [config.build() for _ in range(4)]  # type: ignore[attr-defined]
    for k, (a, b) in enumerate(zip(alone, together, strict=True)):
        a.reset(k)
        b.reset(k)
    own = together[2].world if isinstance(together[2], SensorSubsetWorld) else together[2]
    assert own.data is not None  # made now, before the batch
    batch = batch_worlds(together)
    assert isinstance(batch, RobotWorldBatch)
    agents = np.arange(4)
    for tick in range(60):
        if tick == 40:
            agents = agents[1:]  # agents that finished stop advancing
        duration = 0.3 if tick % 5 else 0.04  # some ticks hold no scan
        read = (agents + tick) % 3 != 0
        got = batch.advance(agents, duration, read)
        ref = np.stack([alone[k].advance(duration)[1] for k in agents])
        assert got.shape == ref.shape
        np.testing.assert_array_equal(got[read], ref[read])
        if ref.shape[1]:
            np.testing.assert_array_equal(got[:, -1], ref[:, -1])
            assert np.isnan(got[~read, :-1]).all()
    inner = [w.world if isinstance(w, SensorSubsetWorld) else w for w in alone + together]
    assert [w.n_contacts for w in inner[:4]] == [w.n_contacts for w in inner[4:]]
    np.testing.assert_array_equal(inner[1].robot_pose, inner[5].robot_pose)


def test_robot_worlds_the_batch_cannot_reproduce_take_their_own_advance() -> None:
    for changes in ({"robot_behaviour": "stop-and-go"}, {"dropout_prob": 0.1}):
        worlds = [_robot(**changes).build() for _ in range(2)]
        assert isinstance(batch_worlds(worlds), PerAgentWorlds)
    worlds = [_robot().build() for _ in range(2)]
    worlds[0].advance(0.3)  # another clock
    assert isinstance(batch_worlds(worlds), PerAgentWorlds)
    mixed = [SensorSubsetConfig(_robot(), 3).build(), SensorSubsetConfig(_robot(), 4).build()]
    assert isinstance(batch_worlds(mixed), PerAgentWorlds)
    other = [_robot().build() for _ in range(2)]  # generators the batch cannot draw from
    for k, w in enumerate(other):
        w.reset(np.random.Generator(np.random.MT19937(k)))
    assert isinstance(batch_worlds(other), PerAgentWorlds)


@pytest.mark.parametrize(
    "changes",
    [{}, {"room_size_m": (30.0, 20.0), "range_max_m": 6.0, "n_static_obstacles": 12}],
    ids=["room", "beyond-range"],
)
def test_compiled_casts_are_the_bindings(changes: dict[str, object]) -> None:
    """The robot batch's compiled casts (MuJoCo's C functions called from one compiled
    loop, mj_ray per beam) give the binding's distances (mj_multiRay's, -1 for what lies
    beyond the range) and leave the same mocap poses, in worlds with their own MjData
    and in worlds of one scene sharing one."""
    from chronoception.worlds.robot.raycast import Scenes, compiled_casts_match
    from chronoception.worlds.robot.world import RobotWorld

    assert compiled_casts_match()
    rng = np.random.default_rng(3)
    worlds = rng.integers(0, 4, 300)
    pos = rng.uniform(-3.5, 3.5, (300, 2, 2))
    heading = rng.uniform(-4.0, 4.0, 300)
    out = []
    for compiled in (True, False):
        robots = [
            RobotWorld(_robot(n_moving_obstacles=1, layout_seed=s % 2, **changes)) for s in range(4)
        ]
        assert robots[1].data is not None  # its own MjData; the others of its scene share one
        scenes = Scenes(robots)
        assert len({id(scene[1]) for scene in scenes.scenes}) == 3
        beams = robots[0].beam_angles[::7]
        out.append(
            [scenes.cast(worlds, pos, heading, beams, compiled=compiled)]
            + [a for scene in scenes.scenes for a in scene[2:4]]
        )
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a, b)

"""The Gymnasium variants: what each reveals, probes, worlds, vector envs, rendering, registration."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

import chronoception.tasks
from chronoception.environments import ENV_SPECS, REPRODUCE_ROBOT_OPTIONS
from chronoception.experiments.config import ReproduceConfig
from chronoception.experiments.time_estimation import ou_world, task_robot_world
from chronoception.perception import nearest_frames
from chronoception.tasks import (
    HIDDEN_CLOCK_ENV_ID,
    HIDDEN_CLOCK_ROBOT_ENV_ID,
    HIDDEN_CLOCK_ROBOT_WORLD,
    HIDDEN_CLOCK_WORLD,
    MOUSE_INTERVALS_S,
    PAPER_ENV_ID,
    Action,
    Cue,
    HiddenClockConfig,
    HiddenClockIntervalTimingEnv,
    IntervalTimingEnv,
    TaskConfig,
    sample_interval_s,
)
from chronoception.tasks.render import HEIGHT, WIDTH
from chronoception.tasks.wrappers import (
    CueStackObservation,
    FlatObservation,
    OracleIntervalObservation,
    observation_wrapper,
)
from chronoception.worlds import WORLDS, OUWorldConfig, RobotWorldConfig, make_world_config

ALL_IDS = [spec.id for spec in ENV_SPECS]
S, W, SH, LO = (int(a) for a in (Action.START, Action.WAIT, Action.SHORT, Action.LONG))
TINY = {"world": "ou", "world_options": {"n_sensors": 1}}  # frames unused by the test


def play(env: gym.Env, actions: list[int]) -> list[tuple]:  # type: ignore[type-arg]
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((int(obs["cue"]), int(obs["n_frames"]), r, term, trunc, sorted(info)))
        if term or trunc:
            break
    return out


# ------------------------------------------------------------------ registration and checks
@pytest.mark.filterwarnings("ignore:.*Box observation space.*infinity")
@pytest.mark.filterwarnings("ignore:.*alternative render modes")
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_check_env_on_every_variant(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    assert env.spec is not None and env.spec.max_episode_steps == TaskConfig().max_episode_steps
    check_env(env.unwrapped, skip_render_check=False)


def test_variants_register_through_import_chronoception_in_a_fresh_interpreter() -> None:
    code = textwrap.dedent(
        f"""
        import json, sys
        import chronoception
        light = [m for m in ("gymnasium", "numba", "scipy") if m in sys.modules]
        import gymnasium as gym
        made = [gym.make(i).unwrapped.__class__.__name__ for i in {ALL_IDS!r}]
        print(json.dumps({{"light": light, "made": made}}))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    result = json.loads(out.stdout.splitlines()[-1])
    assert result["light"] == []  # import chronoception imports none of them
    assert result["made"] == [
        "IntervalTimingEnv",
        "HiddenClockIntervalTimingEnv",
        "HiddenClockRobotIntervalTimingEnv",
    ]


def test_make_with_the_module_prefix_after_import_gymnasium_alone() -> None:
    code = f"import gymnasium as gym\ngym.make('chronoception:{HIDDEN_CLOCK_ENV_ID}')"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_import_after_gymnasium_registers_at_once() -> None:
    from chronoception.environments import register_when_gymnasium_is_imported

    for env_id in ALL_IDS:
        del gym.registry[env_id]
    register_when_gymnasium_is_imported()  # what `import chronoception` runs
    assert set(ALL_IDS) <= set(gym.registry)


def test_hidden_clock_worlds_are_reproduces() -> None:
    # the variants' worlds are the reproduction's learning worlds, not chosen anew
    assert ou_world(ReproduceConfig()) == HIDDEN_CLOCK_WORLD
    assert make_world_config("robot", REPRODUCE_ROBOT_OPTIONS) == task_robot_world(
        ReproduceConfig()
    )
    robot = gym.make(HIDDEN_CLOCK_ROBOT_ENV_ID).unwrapped
    assert robot.world_config == task_robot_world(ReproduceConfig()) == HIDDEN_CLOCK_ROBOT_WORLD
    # any world replaces the robot variant's own (its spec carries no world arguments)
    assert gym.make(HIDDEN_CLOCK_ROBOT_ENV_ID, world="ou").unwrapped.world_config == OUWorldConfig()
    with pytest.raises(ValueError, match="world_options go with a world name"):
        gym.make(HIDDEN_CLOCK_ROBOT_ENV_ID, world_options={"n_beams": 6})


def test_mouse_intervals_are_the_data_files() -> None:
    from chronoception.analysis import load_mouse_reference

    assert MOUSE_INTERVALS_S == tuple(float(x) for x in load_mouse_reference().intervals_s)


# ------------------------------------------------------------------ the hidden clock
def test_hidden_clock_episode_is_the_same_whatever_the_interval() -> None:
    """Steps, cues, frame counts, rewards' timing and info keys never depend on the interval."""
    env = gym.make(HIDDEN_CLOCK_ENV_ID)
    env.reset(seed=0)
    seen = set()
    for x in MOUSE_INTERVALS_S:
        obs, info = env.reset(options={"interval_s": x})
        trace = [(int(obs["cue"]), int(obs["n_frames"]), sorted(info))]
        trace += [t[:2] + t[3:] for t in play(env, [S, W, SH])]  # reward sign aside
        seen.add(repr(trace))
        assert "interval_s" not in info and "phase" not in info
    assert len(seen) == 1
    ((cue0, n0, keys0), *steps) = eval(seen.pop())
    assert (cue0, n0) == (Cue.INIT, 0) and keys0 == ["points"]
    assert [s[:2] for s in steps] == [(Cue.TONE, 0), (Cue.TONE, 13), (Cue.TONE, 0)]


def test_hidden_clock_shows_the_real_frames_nearest_an_even_grid() -> None:
    env = HiddenClockIntervalTimingEnv(world=OUWorldConfig(n_sensors=2))
    env.reset(seed=4, options={"interval_s": 1.65})
    twin = OUWorldConfig(n_sensors=2).build()
    rng, _ = seeding.np_random(4)
    twin.reset(seed=rng.spawn(1)[0])  # the env's world stream
    _, at_reset = twin.advance(0.0)
    env.step(S)
    _, start_step = twin.advance(0.3)
    obs, *_ = env.step(W)
    _, interval = twin.advance(1.65)
    recorded = np.concatenate([start_step[-1:], interval])  # frame at tone 1 .. tone 2
    assert recorded.shape[0] == 34 and at_reset.shape[0] == 1
    expected = recorded[nearest_frames(34, 13)]
    np.testing.assert_array_equal(obs["frames"], expected)
    assert obs["n_frames"] == 13


def test_hidden_clock_rewards_by_category_and_reveals_only_on_request() -> None:
    env = HiddenClockIntervalTimingEnv(reveal_state=True, **TINY)  # type: ignore[arg-type]
    env.reset(seed=1)
    for x, right, wrong in ((1.35, SH, LO), (1.65, LO, SH), (0.6, SH, LO), (2.4, LO, SH)):
        for action, reward in ((right, 1.0), (wrong, -1.0)):
            _, info = env.reset(options={"interval_s": x})
            assert info["interval_s"] == x and info["phase"] == "init"
            env.step(S)
            _, _, _, _, info = env.step(W)
            assert info["phase"] == "tone2"
            _, r, term, _, info = env.step(action)
            assert term and r == reward
            assert info["choice"] == ("short" if action == SH else "long")


def test_probe_does_not_shift_the_random_draws() -> None:
    def draws(probe: bool) -> list[float]:
        env = HiddenClockIntervalTimingEnv(reveal_state=True, **TINY)  # type: ignore[arg-type]
        env.reset(seed=9)
        out = [
            env.reset(options={"interval_s": 2.0} if probe and i == 1 else None)[1]["interval_s"]
            for i in range(5)
        ]
        return [v for i, v in enumerate(out) if i != 1]

    assert draws(False) == draws(True)


def test_continuous_range_and_user_list() -> None:
    task = TaskConfig()
    ranged = HiddenClockConfig(interval_range_s=(0.6, 2.4))
    u = np.random.default_rng(0).random((4000, 2))
    x, lo, sh = zip(*(sample_interval_s(a, b, ranged, task) for a, b in u), strict=True)
    x_arr = np.array(x)
    assert x_arr.min() >= 0.6 and x_arr.max() <= 2.4 and not np.any(x_arr == 1.5)
    assert np.mean(x_arr > 1.5) == pytest.approx(0.5, abs=3 * 0.5 / np.sqrt(4000))
    np.testing.assert_array_equal(np.array(lo), x_arr > 1.5)
    np.testing.assert_array_equal(np.array(sh), x_arr < 1.5)
    env = HiddenClockIntervalTimingEnv(hidden_clock=ranged, **TINY)  # type: ignore[arg-type]
    assert env.n_frames == 13
    listed = HiddenClockIntervalTimingEnv(
        hidden_clock=HiddenClockConfig(intervals_s=(1.0, 2.0), n_frames=5),
        **TINY,  # type: ignore[arg-type]
    )
    assert listed.observation_space["frames"].shape == (5, 1)


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"hidden_clock": HiddenClockConfig(n_frames=14)}, ValueError, "n_frames must be in"),
        ({"hidden_clock": HiddenClockConfig(intervals_s=(0.6, 1.2))}, ValueError, "both sides"),
        ({"hidden_clock": HiddenClockConfig(interval_range_s=(1.6, 2.0))}, ValueError, "boundary"),
        ({"hidden_clock": {"n_frames": 3}}, TypeError, "HiddenClockConfig"),
        ({"task": {"step_s": 0.3}}, TypeError, "task must be a TaskConfig"),
        ({"world": OUWorldConfig().build()}, TypeError, "shared by every sub-env"),
        ({"world": OUWorldConfig(), "world_options": {"n_sensors": 2}}, ValueError, "world name"),
        ({"world": "mars"}, ValueError, "mars"),
        ({"world": "ou", "world_options": {"n_sensorz": 2}}, ValueError, "n_sensorz"),
        ({"world": 3}, TypeError, "world name or config"),
        ({"render_mode": "human"}, ValueError, "render_mode"),
    ],
)
def test_bad_arguments_fail_in_one_line(kwargs: dict, error: type, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(error, match=message):
        HiddenClockIntervalTimingEnv(**kwargs)


@pytest.mark.parametrize(
    ("env_id", "options", "message"),
    [
        (PAPER_ENV_ID, {"interval_s": 1.35}, "whole steps"),
        (PAPER_ENV_ID, {"interval_s": 300.0}, "max_episode_steps"),
        (HIDDEN_CLOCK_ENV_ID, {"interval_s": 0.3}, "fewer than the 13"),
        (HIDDEN_CLOCK_ENV_ID, {"interval_s": -1.0}, "positive"),
        (HIDDEN_CLOCK_ENV_ID, {"interval_s": "long"}, "number of seconds"),
        (HIDDEN_CLOCK_ENV_ID, {"interval": 1.0}, "unknown reset option"),
    ],
)
def test_bad_probe_options(env_id: str, options: dict, message: str) -> None:  # type: ignore[type-arg]
    env = gym.make(env_id, **TINY)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options=options)


# ------------------------------------------------------------------ the paper's variant
def test_paper_variant_probes_whole_steps_and_reveals_its_state() -> None:
    env = gym.make(PAPER_ENV_ID, **TINY)
    _, info = env.reset(seed=2, options={"interval_s": 0.9})
    assert info["interval_s"] == pytest.approx(0.9) and info["phase"] == "init"
    steps = play(env, [S, W, W, W, SH])
    assert [s[0] for s in steps] == [Cue.TONE, Cue.INTERVAL, Cue.INTERVAL, Cue.TONE, Cue.TONE]
    assert steps[-1][2] == 1.0  # 0.9 s is short


def test_every_step_carries_the_scans_of_its_own_time_even_after_an_hour() -> None:
    # 0.3 s at 20 Hz: 6 scans per step, the first step after a seeded reset included. A
    # world's float clock drifts: advanced by 0.3 s at a time, the bare world misplaces a
    # scan within 4000 steps; the env, keeping exact time, never does.
    bare = OUWorldConfig(n_sensors=1).build()
    bare.reset(0)
    bare.advance(0.0)
    assert {len(bare.advance(0.3)[0]) for _ in range(4000)} != {6}
    env = IntervalTimingEnv(**TINY)  # type: ignore[arg-type]
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    counts = []
    for _ in range(4000):
        obs, _r, term, trunc, _ = env.step(int(rng.integers(4)))
        counts.append(int(obs["n_frames"]))
        if term or trunc:
            env.reset()
    assert set(counts) == {6}
    assert env.observation_space["frames"].shape == (6, 1)


# ------------------------------------------------------------------ worlds and vector envs
#: every way to give every registered world: by name with options (``sensor_step`` too),
#: and as a config -- on every variant, beside each variant's own world
WORLD_ARGUMENTS = [
    {},
    {"world": "ou", "world_options": {"n_sensors": 3, "noise": 0.3}},
    {"world": OUWorldConfig(n_sensors=2, noise=0.3)},
    {"world": "robot", "world_options": {"n_beams": 6, "sensor_step": 2}},
    {"world": RobotWorldConfig(n_beams=5, n_moving_obstacles=1, robot_turn_rate_rad_s=0.8)},
]
VECTOR_CASES = [(env_id, kwargs) for env_id in ALL_IDS for kwargs in WORLD_ARGUMENTS] + [
    (
        HIDDEN_CLOCK_ENV_ID,
        {"hidden_clock": HiddenClockConfig(interval_range_s=(0.6, 2.4)), "reveal_state": True},
    ),
    (PAPER_ENV_ID, {"task": TaskConfig(interval_steps=(2, 3, 6, 7)), "reveal_state": False}),
]


def test_vector_cases_cover_every_registered_world() -> None:
    named = {kw["world"] for kw in WORLD_ARGUMENTS if isinstance(kw.get("world"), str)}
    configs = {
        type(kw["world"]) for kw in WORLD_ARGUMENTS if not isinstance(kw.get("world"), str | None)
    }
    assert named == set(WORLDS.names())
    assert configs == {type(make_world_config(name)) for name in WORLDS.names()}


@pytest.mark.parametrize(("env_id", "kwargs"), VECTOR_CASES)
def test_sync_async_and_vector_entry_point_give_identical_observations(
    env_id: str,
    kwargs: dict,  # type: ignore[type-arg]
) -> None:
    def run(mode: str) -> list[np.ndarray]:
        envs = gym.make_vec(env_id, num_envs=3, vectorization_mode=mode, **kwargs)
        obs, _ = envs.reset(seed=5)
        out = [obs["frames"].copy(), obs["cue"].copy()]
        plan = [S, W, LO, S, W, W, W, SH, S, W, SH, S, W, W, LO]  # reaches tone 2 often
        for t in range(15):
            actions = np.array([plan[(t + k) % len(plan)] for k in range(3)])
            obs, rew, term, trunc, _ = envs.step(actions)
            out += [obs["frames"].copy(), obs["cue"].copy(), rew.copy(), term | trunc]
        envs.close()
        return out

    sync = run("sync")
    for mode in ("async", "vector_entry_point"):
        other = run(mode)
        assert len(other) == len(sync)
        for a, b in zip(sync, other, strict=True):
            np.testing.assert_array_equal(a, b)
    # the sub-envs' worlds differ from one another (their own seeds, their own objects)
    frames = [a for a in sync if a.ndim == 3 and a[0].any()]
    assert frames and not np.array_equal(frames[0][0], frames[0][1])


def test_vector_entry_point_builds_one_world_per_sub_env() -> None:
    envs = gym.make_vec(HIDDEN_CLOCK_ENV_ID, num_envs=2, world=OUWorldConfig(n_sensors=2))
    worlds = [e.unwrapped.world for e in envs.envs]  # type: ignore[attr-defined]
    assert worlds[0] is not worlds[1]
    with pytest.raises(TypeError, match="shared"):
        gym.make_vec(HIDDEN_CLOCK_ENV_ID, num_envs=2, world=OUWorldConfig().build())


def test_worlds_by_name_and_config() -> None:
    env = gym.make(PAPER_ENV_ID, world="robot", world_options={"n_beams": 12})
    assert env.observation_space["frames"].shape == (6, 12)
    for name in WORLDS.names():
        assert gym.make(HIDDEN_CLOCK_ENV_ID, world=name).unwrapped.world_config == (
            make_world_config(name)
        )


# ------------------------------------------------------------------ rendering and wrappers
@pytest.mark.parametrize("env_id", [PAPER_ENV_ID, HIDDEN_CLOCK_ENV_ID])
def test_rgb_array_shows_phases_cues_and_frames(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0, options={"interval_s": 0.6})
    first = env.render()
    assert isinstance(first, np.ndarray) and first.shape == (HEIGHT, WIDTH, 3)
    assert first.dtype == np.uint8
    env.step(S)
    env.step(W)
    if env_id == PAPER_ENV_ID:  # 0.6 s: two Waits to the second tone
        env.step(W)
    image = env.render()
    assert isinstance(image, np.ndarray)
    assert not np.array_equal(image, first)
    # tone 2's phase colour (red) is drawn: the render shows the hidden phase
    assert np.any(np.all(image == np.array([200, 40, 40], dtype=np.uint8), axis=-1))
    text = gym.make(env_id, render_mode="ansi")
    text.reset(seed=0)
    text.step(S)
    assert "init --start--> tone1" in str(text.render())


def test_observation_wrappers() -> None:
    env = gym.make(PAPER_ENV_ID, **TINY)
    stacked = CueStackObservation(env, k=4)
    obs, _ = stacked.reset(seed=0)
    assert obs.shape == (12,) and obs[-3:].tolist() == [1.0, 0.0, 0.0] and obs[:9].sum() == 0
    obs, *_ = stacked.step(S)
    assert obs[-6:].tolist() == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    flat = FlatObservation(gym.make(HIDDEN_CLOCK_ENV_ID))
    obs, _ = flat.reset(seed=0)
    assert obs.shape == (3 + 1 + 13 * 5,) and flat.observation_space.contains(obs)
    oracle = OracleIntervalObservation(gym.make(HIDDEN_CLOCK_ENV_ID))
    oracle.reset(seed=0, options={"interval_s": 1.2})
    assert oracle.step(S)[0]["interval_s"][0] == 0.0
    assert oracle.step(W)[0]["interval_s"][0] == 1.2
    with pytest.raises(ValueError, match="unknown observation"):
        observation_wrapper("pixels")
    assert observation_wrapper("cue-stack:3")(env).observation_space.shape == (9,)


def test_tasks_registers_explicitly() -> None:
    assert set(ALL_IDS) <= set(gym.registry)
    chronoception.tasks.register_envs()  # idempotent

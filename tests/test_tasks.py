"""The task table (tab:RLtask), the points table (tab:points) and the Gymnasium env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import chronoception.tasks
from chronoception.tasks import (
    ENV_ID,
    Action,
    Cue,
    IntervalTimingEnv,
    Phase,
    TaskConfig,
    cue_of_phase,
    sample_interval,
    transition,
)
from chronoception.worlds import OUWorldConfig

CFG = TaskConfig()
N, Y = CFG.reward_failure, CFG.reward_correct
S, W, SH, LO = Action.START, Action.WAIT, Action.SHORT, Action.LONG
I, T1, IV, T2 = Phase.INIT, Phase.TONE1, Phase.INTERVAL, Phase.TONE2
END = -1  # marks a terminal cell

# (phase, counter, interval, long_ok, short_ok, action) -> (next phase, reward, points)
TABLE = [
    # Init row: Start -> 1) Tone, Wait -> 0) Init, Short/Long -> N.
    ((I, 0, 4, False, True, S), (T1, 0.0, 1)),
    ((I, 0, 4, False, True, W), (I, 0.0, 0)),
    ((I, 0, 4, False, True, SH), (END, N, 0)),
    ((I, 0, 4, False, True, LO), (END, N, 0)),
    # Tone row after the first tone: Wait -> 2) Interval (or 1) Tone for a 1-step interval).
    ((T1, 0, 4, False, True, S), (END, N, 1)),
    ((T1, 0, 4, False, True, W), (IV, 0.0, 2)),
    ((T1, 0, 1, False, True, W), (T2, 0.0, 3)),
    ((T1, 0, 4, False, True, SH), (END, N, 1)),
    ((T1, 0, 4, False, True, LO), (END, N, 1)),
    # Interval row: Start -> N, Wait -> 2) Interval or 1) Tone, Short/Long -> N.
    ((IV, 1, 4, False, True, S), (END, N, 2)),
    ((IV, 1, 4, False, True, W), (IV, 0.0, 2)),
    ((IV, 3, 4, False, True, W), (T2, 0.0, 3)),
    ((IV, 1, 4, False, True, SH), (END, N, 2)),
    ((IV, 1, 4, False, True, LO), (END, N, 2)),
    # Tone row after the second tone: Short/Long -> Y if right, N if wrong; Start -> N;
    # Wait -> N (response window of 1 step).
    ((T2, 0, 4, False, True, SH), (END, Y, 4)),
    ((T2, 0, 4, False, True, LO), (END, N, 3)),
    ((T2, 0, 7, True, False, LO), (END, Y, 4)),
    ((T2, 0, 7, True, False, SH), (END, N, 3)),
    ((T2, 0, 5, True, True, SH), (END, Y, 4)),  # boundary interval: either answer
    ((T2, 0, 5, True, True, LO), (END, Y, 4)),
    ((T2, 0, 4, False, True, S), (END, N, 3)),
    ((T2, 0, 4, False, True, W), (END, N, 3)),
]


@pytest.mark.parametrize(("state", "expected"), TABLE)
def test_every_cell_of_the_task_table(
    state: tuple[int, int, int, bool, bool, int], expected: tuple[int, float, int]
) -> None:
    phase, counter, interval, long_ok, short_ok, action = state
    next_phase, reward, points = expected
    out = transition(phase, counter, interval, long_ok, short_ok, action, CFG)
    assert bool(out.terminated) == (next_phase == END)
    if next_phase != END:
        assert int(out.phase) == next_phase
    assert float(out.reward) == reward
    assert int(out.points) == points
    pressed_in_window = phase == T2 and action in (SH, LO)
    assert int(out.choice) == (action if pressed_in_window else -1)


def test_table_vectorised_equals_cell_by_cell() -> None:
    cols = list(zip(*[state for state, _ in TABLE], strict=True))
    out = transition(*[np.array(c) for c in cols], CFG)
    for i, (state, _) in enumerate(TABLE):
        one = transition(*state, CFG)
        for field in out._fields:
            assert getattr(out, field)[i] == getattr(one, field), (state, field)


def test_counters_and_reaching_the_second_tone() -> None:
    # 3-step interval: Tone -W-> Interval(1) -W-> Interval(2) -W-> Tone 2.
    phase, counter = T1, 0
    for expected_phase, expected_counter in ((IV, 1), (IV, 2), (T2, 0)):
        out = transition(phase, counter, 3, False, True, W, CFG)
        assert (int(out.phase), int(out.counter)) == (expected_phase, expected_counter)
        assert bool(out.reached_tone2) == (expected_phase == T2)
        phase, counter = int(out.phase), int(out.counter)


def test_idling_in_init_ends_at_the_limit() -> None:
    cfg = TaskConfig(max_init_wait_steps=3)
    counter = 0
    for _ in range(2):
        out = transition(I, counter, 4, False, True, W, cfg)
        assert not out.terminated and int(out.phase) == I
        counter = int(out.counter)
    out = transition(I, counter, 4, False, True, W, cfg)
    assert out.terminated and float(out.reward) == cfg.reward_failure and int(out.points) == 0
    # None: the table's literal "Wait -> Init" forever
    forever = TaskConfig(max_init_wait_steps=None)
    assert not transition(I, 10_000, 4, False, True, W, forever).terminated


def test_response_window_allows_waiting_after_the_second_tone() -> None:
    cfg = TaskConfig(response_window_steps=3)
    out = transition(T2, 0, 4, False, True, W, cfg)
    assert not out.terminated and (int(out.phase), int(out.counter)) == (T2, 1)
    out = transition(T2, 1, 4, False, True, SH, cfg)
    assert out.terminated and float(out.reward) == cfg.reward_correct
    out = transition(T2, 2, 4, False, True, W, cfg)
    assert out.terminated and float(out.reward) == cfg.reward_failure and int(out.points) == 3


def play(actions: list[int], interval: int, long_ok: bool, short_ok: bool) -> tuple[int, float]:
    phase, counter, total = int(I), 0, 0.0
    for a in actions:
        out = transition(phase, counter, interval, long_ok, short_ok, a, CFG)
        total += float(out.reward)
        if out.terminated:
            return int(out.points), total
        phase, counter = int(out.phase), int(out.counter)
    raise AssertionError("episode did not end")


@pytest.mark.parametrize(
    ("actions", "points", "description"),
    [
        ([SH], 0, "Did not press the Start button."),
        ([W, W, W], 0, "Did not press the Start button."),
        ([S, LO], 1, "Pressed the Start button."),
        ([S, W, S], 2, "Did Wait after hearing the first tone."),
        ([S, W, W, W, LO], 3, "Did Wait until hearing the second tone."),
        (
            [S, W, W, W, SH],
            4,
            "Pressed the correct button according to the length of the interval.",
        ),
    ],
)
def test_every_score_of_the_points_table(actions: list[int], points: int, description: str) -> None:
    got, total = play(actions, interval=3, long_ok=False, short_ok=True)  # 0.9 s: short
    assert got == points
    assert chronoception.tasks.POINTS_DESCRIPTION[points] == description
    assert total == (CFG.reward_correct if points == 4 else CFG.reward_failure)


def test_default_intervals_reproduce_the_paper() -> None:
    # 0.3 s steps, at most 8 steps: 0.3 ... 2.4 s; 1.5 s (5 steps) sits on the boundary.
    assert CFG.step_s == 0.3 and CFG.interval_steps == tuple(range(1, 9))
    assert CFG.short_steps == (1, 2, 3, 4, 5) and CFG.long_steps == (5, 6, 7, 8)
    assert TaskConfig(boundary_interval="long").short_steps == (1, 2, 3, 4)
    assert TaskConfig(boundary_interval="short").long_steps == (6, 7, 8)


def test_interval_sampling_half_short_half_long_uniform_within() -> None:
    u = (np.arange(200_000) + 0.5) / 200_000
    rng = np.random.default_rng(0)
    steps, long_ok, short_ok = sample_interval(rng.permutation(u), u, CFG)
    # short draw (p = 1/2) uniform over 1..5, long draw (p = 1/2) uniform over 5..8
    for k in (1, 2, 3, 4):
        assert np.mean(steps == k) == pytest.approx(0.5 / 5, abs=0.003)
    for k in (6, 7, 8):
        assert np.mean(steps == k) == pytest.approx(0.5 / 4, abs=0.003)
    assert np.mean(steps == 5) == pytest.approx(0.5 / 5 + 0.5 / 4, abs=0.003)
    np.testing.assert_array_equal(long_ok, steps >= 5)
    np.testing.assert_array_equal(short_ok, steps <= 5)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.integers(1, 12), min_size=1, max_size=10, unique=True),
    st.floats(0.05, 1.0),
    st.floats(0.0, 1.0, exclude_max=True),
    st.floats(0.0, 1.0, exclude_max=True),
)
def test_sampled_interval_is_in_its_category(
    steps: list[int], step_s: float, u1: float, u2: float
) -> None:
    boundary = 0.5 * (min(steps) + max(steps)) * step_s
    try:
        cfg = TaskConfig(step_s=step_s, interval_steps=tuple(steps), boundary_s=boundary)
    except ValueError:
        return  # all intervals on one side of the boundary: rejected with a message
    k, long_ok, short_ok = sample_interval(u1, u2, cfg)
    assert int(k) in (cfg.long_steps if u1 >= 0.5 else cfg.short_steps)
    assert bool(long_ok) == (int(k) in cfg.long_steps)
    assert bool(short_ok) == (int(k) in cfg.short_steps)


def test_cue_hides_which_tone() -> None:
    np.testing.assert_array_equal(
        cue_of_phase([I, T1, IV, T2]), [Cue.INIT, Cue.TONE, Cue.INTERVAL, Cue.TONE]
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"step_s": 0.0}, "step_s"),
        ({"interval_steps": ()}, "interval_steps"),
        ({"interval_steps": (1, 2)}, "both sides"),
        ({"max_init_wait_steps": 0}, "max_init_wait_steps"),
        ({"response_window_steps": 0}, "response_window_steps"),
        ({"max_episode_steps": 5}, "max_episode_steps"),
        ({"boundary_interval": "middle"}, "boundary_interval"),
    ],
)
def test_invalid_task_configs(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TaskConfig(**kwargs)  # type: ignore[arg-type]


# ---------------------------------------------------------------- Gymnasium
# (the variants, probes, vector envs and rendering: tests/test_envs.py)
def small_world() -> OUWorldConfig:
    return OUWorldConfig(n_sensors=3, rate_hz=20.0)


@pytest.mark.filterwarnings("ignore:.*Box observation space.*infinity")  # sensor values
@pytest.mark.filterwarnings("ignore:.*alternative render modes")
def test_check_env_passes() -> None:
    check_env(IntervalTimingEnv(world=small_world()), skip_render_check=False)
    check_env(gym.make(ENV_ID).unwrapped)


def test_registered_on_import() -> None:
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=3)
    assert obs["cue"] == Cue.INIT and obs["n_frames"] == 0 and info["points"] == 0
    assert env.observation_space["frames"].shape == (6, 15)  # 0.3 s at 20 Hz: 6 scans


def test_env_optimal_episode_and_frames() -> None:
    env = IntervalTimingEnv(world=small_world(), render_mode="ansi")
    obs, _ = env.reset(seed=11)
    interval = round(env._interval_s / CFG.step_s)
    obs, r, term, trunc, info = env.step(Action.START)
    assert obs["cue"] == Cue.TONE and r == 0.0 and not term and not trunc
    assert obs["n_frames"] == 6  # the first step too: the scan at reset is not its own
    cues = []
    for _ in range(interval):
        obs, r, term, trunc, info = env.step(Action.WAIT)
        assert r == 0.0 and not term and not trunc
        cues.append(int(obs["cue"]))
        assert obs["n_frames"] == 6
    assert cues[-1] == Cue.TONE and all(c == Cue.INTERVAL for c in cues[:-1])
    answer = Action.LONG if env._long_ok else Action.SHORT
    obs, r, term, _trunc, info = env.step(answer)
    assert term and r == CFG.reward_correct and info["points"] == 4
    assert info["interval_s"] == pytest.approx(interval * 0.3)
    assert "points=4" in (env.render() or "")


def test_env_same_seed_same_episodes() -> None:
    def run(seed: int) -> list[tuple[float, float]]:
        env = IntervalTimingEnv(world=small_world())
        env.reset(seed=seed)
        out = []
        for _ in range(5):
            done = False
            while not done:
                obs, _r, term, trunc, info = env.step(Action.WAIT if env._phase else Action.START)
                done = term or trunc
            out.append((info["interval_s"], float(obs["frames"][0, 0])))
            env.reset()
        return out

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_env_rejects_bad_action() -> None:
    env = IntervalTimingEnv(world=small_world())
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(7)
    # what a half-written policy returns: one line, not a NumPy TypeError
    for bad in (None, 1.5, "1", True, -1, np.array([0, 1])):
        with pytest.raises(ValueError, match=r"integer 0\.\.3"):
            env.step(bad)  # type: ignore[arg-type]
    # what SB3 and NumPy policies return is taken as it is
    for good in (np.int64(1), np.array(1), np.array([1]), 1):
        env.step(good)  # type: ignore[arg-type]

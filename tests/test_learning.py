"""The learner: paper eq. (6) / Algorithm 1, batched == one-agent, and what it must show."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from chronoception.analysis import point_of_subjective_equality
from chronoception.learning import (
    AgentConfig,
    CountingTimerConfig,
    GPTimerConfig,
    IdealTimerConfig,
    StatePresentation,
    TrainingConfig,
    TrainingResult,
    agent_streams,
    compare_representations,
    fraction_correct_far_from_boundary,
    reward_time_td_errors,
    td_error_ratio,
    train,
    train_one_agent,
    training_psychometric_curve,
    write_parquet,
)
from chronoception.learning.batched import train_batched_many
from chronoception.learning.cli import train_command
from chronoception.learning.kernels import linear_q, td_update
from chronoception.perception import calibrate
from chronoception.representation import CSCConfig, MicrostimuliConfig, PresenceConfig
from chronoception.representation.stimuli import microstimuli
from chronoception.tasks import Phase, TaskConfig
from chronoception.worlds import OUWorldConfig, RobotWorldConfig, SensorSubsetConfig


def assert_same_tables(batched: TrainingResult, singles: list[TrainingResult]) -> None:
    for name in ("episodes", "td_errors"):
        got = getattr(batched, name)
        for column in got:
            expected = np.concatenate([getattr(r, name)[column] for r in singles])
            assert got[column].dtype.kind == expected.dtype.kind, column
            if expected.dtype.kind == "f":
                np.testing.assert_array_equal(got[column], expected, err_msg=f"{name}.{column}")
            else:
                assert np.array_equal(got[column], expected), f"{name}.{column}"
    np.testing.assert_array_equal(batched.weights, np.concatenate([r.weights for r in singles]))


@pytest.mark.parametrize(
    "config",
    [
        TrainingConfig(timer=IdealTimerConfig(), n_episodes=250, n_agents=4, seed=3),
        TrainingConfig(
            timer=IdealTimerConfig(),
            n_episodes=150,
            n_agents=3,
            seed=4,
            agent=AgentConfig(watkins=True),
        ),
        TrainingConfig(
            timer=IdealTimerConfig(), n_episodes=150, n_agents=2, seed=5, representation=CSCConfig()
        ),
        TrainingConfig(
            n_episodes=120,
            n_agents=2,
            seed=6,
            timer=IdealTimerConfig(),
            task=TaskConfig(
                response_window_steps=3, max_init_wait_steps=None, max_episode_steps=15
            ),
        ),
    ],
    ids=["microstimuli", "watkins", "csc", "window-and-no-idle-limit"],
)
def test_batched_equals_one_agent_runs(config: TrainingConfig) -> None:
    batched = train(config)
    singles = [train_one_agent(config, k) for k in range(config.n_agents)]
    assert_same_tables(batched, singles)


@pytest.mark.parametrize(
    "timer",
    [
        GPTimerConfig(calibration="known"),
        GPTimerConfig(calibration="fit", calibration_s=20.0),
        CountingTimerConfig(),
    ],
    ids=["gp-known", "gp-fit", "counting"],
)
def test_batched_equals_one_agent_with_worlds(timer: object) -> None:
    config = TrainingConfig(n_episodes=40, n_agents=2, seed=8, timer=timer)  # type: ignore[arg-type]
    batched = train(config)
    singles = [train_one_agent(config, k) for k in range(2)]
    assert_same_tables(batched, singles)
    reached = ~np.isnan(batched.episodes["perceived_interval_s"])
    assert reached.any()


def test_batched_equals_one_agent_on_the_robot() -> None:
    """The learning agents' robot (every 45th beam) with a per-beam two-term calibration:
    the worlds stepped together (only the beams and scans read cast) and every agent's
    interval perceived in one compiled call give each agent's own run, bit for bit."""
    room = dataclasses.replace(RobotWorldConfig(), robot_speed_m_s=0.0, robot_turn_rate_rad_s=0.5)
    world = SensorSubsetConfig(room, sensor_step=45)
    recorder = world.build()
    recorder.reset(1)
    t, frames = recorder.advance(20.0)
    calibration = calibrate(frames, t, n_terms=2, n_starts=1)
    assert calibration.kernel.n_terms == 2 and not calibration.kernel.is_shared
    config = TrainingConfig(
        n_episodes=40,
        n_agents=3,
        seed=8,
        world=world,
        timer=GPTimerConfig(calibration=calibration),
        record_td_errors=False,
    )
    batched = train(config)
    singles = [train_one_agent(config, k) for k in range(3)]
    assert_same_tables(batched, singles)
    assert np.isfinite(batched.episodes["perceived_interval_s"]).sum() >= 10


def test_runs_trained_together_equal_each_run_alone() -> None:
    """train_batched_many: runs that differ in N, the representation (its feature count
    too), the boundary treatment, the episode count and TD recording train in one batch
    (GP agents of equal seed, agent and calibration recipe sharing one world and
    calibration), each run's tables those of training it alone, bit for bit; likewise
    for a subset of agents, the same for every run or one per run."""
    gp = GPTimerConfig(calibration="fit", calibration_s=10.0)
    base = TrainingConfig(n_episodes=60, n_agents=3, seed=11, timer=gp, record_td_errors=False)
    configs = [
        base,
        dataclasses.replace(base, timer=dataclasses.replace(gp, n_frames=12)),
        dataclasses.replace(base, representation=MicrostimuliConfig(width=0.8)),
        dataclasses.replace(base, task=TaskConfig(boundary_interval="long"), n_episodes=45),
        dataclasses.replace(base, seed=12, record_td_errors=True),
        dataclasses.replace(base, world=OUWorldConfig(noise=0.5)),
    ]
    together = train_batched_many(configs)
    for config, result in zip(configs, together, strict=True):
        assert_same_tables(result, [train(config)])
    part = train_batched_many(configs[:2], agents=[2, 0])
    for config, result in zip(configs[:2], part, strict=True):
        alone = train(config)
        np.testing.assert_array_equal(result.weights, alone.weights[[2, 0]])
        for k in (0, 2):
            mine = result.episodes["agent"] == k
            theirs = alone.episodes["agent"] == k
            np.testing.assert_array_equal(
                result.episodes["perceived_interval_s"][mine],
                alone.episodes["perceived_interval_s"][theirs],
            )
    # representations of different feature counts (21, 51, 6), each run its own agents
    wide = [
        base,
        dataclasses.replace(base, representation=CSCConfig(), record_td_errors=True),
        dataclasses.replace(base, representation=PresenceConfig(), n_agents=2),
    ]
    chosen = [[2, 0], [1], [0, 1]]
    together_wide = train_batched_many(wide, agents=chosen)
    for config, result, ks in zip(wide, together_wide, chosen, strict=True):
        alone = train(config)
        assert result.weights.shape == (len(ks), *alone.weights.shape[1:])
        np.testing.assert_array_equal(result.weights, alone.weights[ks])
        for table in ("episodes", "td_errors"):
            mine, theirs = getattr(result, table), getattr(alone, table)
            for k in ks:
                a, b = mine["agent"] == k, theirs["agent"] == k
                for key in theirs:
                    x, y = np.asarray(mine[key])[a], np.asarray(theirs[key])[b]
                    assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), (table, key)
    ideal = [dataclasses.replace(c, timer=IdealTimerConfig()) for c in configs[2:4]]
    for config, result in zip(ideal, train_batched_many(ideal), strict=True):
        assert_same_tables(result, [train(config)])
    with pytest.raises(ValueError, match="same learner"):
        train_batched_many([base, dataclasses.replace(base, agent=AgentConfig(alpha=0.1))])
    with pytest.raises(ValueError, match="read frames or none"):
        train_batched_many([base, ideal[0]])


def test_agent_streams_do_not_depend_on_number_of_agents() -> None:
    children = np.random.SeedSequence(42).spawn(5)
    for k in (0, 4):
        mine = agent_streams(42, k).policy.random(3)
        via_spawn = np.random.default_rng(children[k].spawn(5)[1]).random(3)
        np.testing.assert_array_equal(mine, via_spawn)
    alone = train_one_agent(
        TrainingConfig(timer=IdealTimerConfig(), n_episodes=50, n_agents=1, seed=1), 2
    )
    among = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=50, n_agents=3, seed=1))
    mask = among.episodes["agent"] == 2
    np.testing.assert_array_equal(alone.episodes["points"], among.episodes["points"][mask])


def test_same_seed_same_results_other_seed_differs() -> None:
    a = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=100, n_agents=2, seed=9))
    b = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=100, n_agents=2, seed=9))
    c = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=100, n_agents=2, seed=10))
    np.testing.assert_array_equal(a.td_errors["td_error"], b.td_errors["td_error"])
    assert not np.array_equal(a.episodes["interval_s"], c.episodes["interval_s"])


def test_linear_q_and_td_update_follow_eq6() -> None:
    rng = np.random.default_rng(0)
    w, e, x = rng.random((3, 4, 21)), rng.random((3, 4, 21)), rng.random((3, 21))
    np.testing.assert_allclose(linear_q(w, x), np.einsum("kad,kd->ka", w, x), rtol=1e-14)
    np.testing.assert_array_equal(linear_q(w[1], x[1]), linear_q(w, x)[1])
    action, step = np.array([0, 2, 3]), np.array([0.1, -0.2, 0.3])
    cut = np.array([False, True, False])
    w2, e2 = w.copy(), e.copy()
    td_update(w2, e2, x, action, step, 0.095, cut)
    for k in range(3):  # the reference's numpy lines, eq. (6)
        ek = np.zeros_like(e[k]) if cut[k] else e[k] * 0.095
        ek[action[k]] += x[k]
        np.testing.assert_array_equal(e2[k], ek)
        np.testing.assert_array_equal(w2[k], w[k] + step[k] * ek)


def test_state_presentation() -> None:
    p = StatePresentation(MicrostimuliConfig().build())
    assert p.n_features == 21
    x_init = p.features(Phase.INIT, 0, np.nan)
    np.testing.assert_array_equal(x_init, [0.0] * 18 + [1.0, 0.0, 0.0])  # only the cue
    x_interval = p.features(Phase.INTERVAL, 3, np.nan)
    np.testing.assert_array_equal(x_interval[:6], microstimuli(0.0))  # held (Algorithm 1)
    np.testing.assert_array_equal(x_interval[18:], [0.0, 0.0, 1.0])
    # at the second tone: tone 1 at the perceived time, tone 2 deployed at 0
    x_tone2 = p.features(Phase.TONE2, 0, 4.6)
    np.testing.assert_array_equal(x_tone2[:6], microstimuli(4.6))
    np.testing.assert_array_equal(x_tone2[6:12], microstimuli(0.0))
    np.testing.assert_array_equal(x_tone2[12:], [0.0] * 6 + [0.0, 1.0, 0.0])


def test_decisions_use_the_perceived_time() -> None:
    # The same true interval perceived differently gives different Tone-2 features, and
    # the recorded perceived interval is the timer's, not the truth.
    result = train(
        TrainingConfig(n_episodes=60, n_agents=1, seed=2, timer=GPTimerConfig(calibration="known"))
    )
    ep = result.episodes
    reached = ~np.isnan(ep["perceived_interval_s"])
    assert np.any(np.abs(ep["perceived_interval_s"][reached] - ep["interval_s"][reached]) > 0.01)
    ideal = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=60, n_agents=1, seed=2))
    r = ~np.isnan(ideal.episodes["perceived_interval_s"])
    np.testing.assert_array_equal(
        ideal.episodes["perceived_interval_s"][r], ideal.episodes["interval_s"][r]
    )


def test_td_errors_recorded_every_step() -> None:
    result = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=80, n_agents=2, seed=0))
    assert result.td_errors["td_error"].size == result.episodes["n_steps"].sum()
    assert set(np.unique(result.td_errors["state"])) <= {"init", "tone1", "interval", "tone2"}
    rt = reward_time_td_errors(result)
    n_choices = np.count_nonzero(result.episodes["choice"] != "")
    assert rt["td_error"].size == n_choices
    off = train(
        TrainingConfig(timer=IdealTimerConfig(), n_episodes=10, seed=0, record_td_errors=False)
    )
    assert off.td_errors["td_error"].size == 0


def test_epsilon_decays_per_time_step() -> None:
    result = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=30, seed=0))
    ep = result.episodes
    steps_before = np.concatenate([[0], np.cumsum(ep["n_steps"])[:-1]])
    np.testing.assert_allclose(ep["epsilon"], 0.3 * 0.9995**steps_before, rtol=1e-12)


def test_idling_limit_is_what_makes_the_task_learnable() -> None:
    # Without an end to idling the agents learn to Wait in Init forever (epsilon decays
    # per step while they idle); with the default limit (3) they learn the task.
    base = TrainingConfig(timer=IdealTimerConfig(), n_episodes=1200, n_agents=4, seed=0)
    forever = TaskConfig(max_init_wait_steps=None, max_episode_steps=20)
    idle = train(dataclasses.replace(base, task=forever)).episodes
    learnt = train(base).episodes
    late_idle = idle["points"][idle["episode"] >= 1000]
    late_learnt = learnt["points"][learnt["episode"] >= 1000]
    assert np.mean(late_idle == 0) > 0.9
    assert np.mean(late_learnt == 4) > 0.9


def test_ideal_timer_learns_the_task() -> None:
    result = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=1500, n_agents=4, seed=1))
    assert fraction_correct_far_from_boundary(result) >= 0.95


@pytest.mark.slow
def test_paper_parameters_with_gp_perception() -> None:
    """The issue's criteria: 20 agents, GP perception, the paper's hyperparameters.

    1500 episodes per agent (the criteria concern episodes after 1000; epsilon < 0.01 from
    about episode 650); the GP timer uses the world's true kernel to skip 20 calibrations.
    """
    config = TrainingConfig(
        n_episodes=1500, n_agents=20, seed=0, timer=GPTimerConfig(calibration="known")
    )
    result = train(config)
    assert fraction_correct_far_from_boundary(result, first_episode=1000, margin_s=0.45) >= 0.90
    curve = training_psychometric_curve(result, first_episode=1000)
    np.testing.assert_allclose(curve.intervals_s, 0.3 * np.arange(1, 9))
    assert curve.n_trials is not None
    p, n = curve.p_long, curve.n_trials
    # monotone up to sampling noise (two binomial standard errors of the difference)
    se = np.sqrt(p * (1 - p) / n + 1e-12)
    assert np.all(np.diff(p) >= -2 * np.hypot(se[1:], se[:-1]))
    assert p[0] < 0.05 and p[-1] > 0.95
    pse = point_of_subjective_equality(curve.intervals_s, p, n)
    assert 1.35 <= pse <= 1.65
    assert td_error_ratio(result, window=500) < 0.30


def test_compare_representations_same_seeds() -> None:
    config = TrainingConfig(timer=IdealTimerConfig(), n_episodes=1200, n_agents=3, seed=0)
    table = compare_representations(
        config, (MicrostimuliConfig(), CSCConfig(), PresenceConfig()), first_episode=1000
    )
    assert list(table["representation"]) == ["microstimuli", "csc", "presence"]
    np.testing.assert_array_equal(table["n_features"], [21, 51, 6])
    ms, csc, pres = table["correct_far"]
    # presence carries no timing: about half the choices are right; timing codes learn
    assert ms > 0.9 and csc > 0.9 and pres < 0.75
    # without timing the reward stays unpredicted: reward-time TD errors do not shrink as much
    assert table["td_ratio"][0] < table["td_ratio"][2]


def test_write_parquet_atomic_and_round_trips(tmp_path: Path) -> None:
    result = train(TrainingConfig(timer=IdealTimerConfig(), n_episodes=20, n_agents=2, seed=0))
    paths = write_parquet(result, tmp_path / "out")
    episodes = pq.read_table(paths["episodes"])
    assert episodes.column_names[:7] == [
        "agent",
        "episode",
        "interval_s",
        "perceived_interval_s",
        "choice",
        "points",
        "epsilon",
    ]
    np.testing.assert_array_equal(episodes["points"].to_numpy(), result.episodes["points"])
    td = pq.read_table(paths["td_errors"])
    assert td.column_names == ["agent", "episode", "step", "td_error", "state"]
    assert td["state"].to_pylist() == list(result.td_errors["state"])
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "episodes.parquet",
        "td_errors.parquet",
    ]  # no temporary files left


def test_cli_train_writes_tables(tmp_path: Path) -> None:
    app = typer.Typer()
    app.command("train")(train_command)
    app.command("noop")(lambda: None)  # keep "train" a subcommand
    runner = CliRunner()
    out = tmp_path / "run"
    args = ["train", "--episodes", "30", "--agents", "2", "--timer", "ideal", "--out", str(out)]
    result = runner.invoke(app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    assert (out / "episodes.parquet").exists() and (out / "td_errors.parquet").exists()
    assert '"agents": 2' in result.output
    bad = runner.invoke(app, ["train", "--episodes", "0", "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "--episodes" in bad.output
    assert not (tmp_path / "x").exists()


def test_cli_train_short_run_without_far_episodes_succeeds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A short run whose last episodes are all near the boundary has no score far from
    it (NaN, as in sweep): it used to fail after writing its tables (exit 2)."""
    from chronoception.cli import main

    out = tmp_path / "run"
    args = ["train", "--episodes", "2", "--timer", "ideal", "--seed", "4", "--out", str(out)]
    with pytest.raises(SystemExit) as stop:
        main([*args, "--json"])
    captured = capsys.readouterr()
    assert stop.value.code == 0, captured.err
    assert math.isnan(json.loads(captured.out)["correct_far_from_boundary"])
    assert (out / "episodes.parquet").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--representation", "spikes"], "unknown representation 'spikes'; choose one of: "),
        (["--world", "robt"], "did you mean 'robot'?"),
        (["--timer", "GP", "-t", "n_frame=40"], "unknown option 'n_frame' of timer 'gp'"),
        (["-w", "n_sensors=0"], "world 'ou': world n_sensors must be >= 1"),
        (["-w", "n_sensors"], "--world-option: expected KEY=VALUE"),
        (["-r", "width=wide"], "representation 'microstimuli': width must be a number"),
    ],
)
def test_cli_train_bad_names_and_options_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    from chronoception.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["train", "--episodes", "5", "--out", str(tmp_path / "x"), *args])
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "x").exists()


def test_cli_train_options_set_the_config_fields(tmp_path: Path) -> None:
    """-r/-t/-w set fields of the chosen configs: the run equals the library's."""
    from chronoception.cli import main
    from chronoception.learning import CountingTimerConfig

    out = tmp_path / "run"
    with pytest.raises(SystemExit) as stop:
        main(
            [
                "train",
                *("--episodes", "40", "--agents", "2", "--seed", "4", "--timer", "counting"),
                *("-t", "tick_cv=0.1", "-w", "rate_hz=10", "-w", "n_sensors=2"),
                *("-r", "n_microstimuli=4", "--out", str(out), "--json"),
            ]
        )
    assert stop.value.code == 0
    config = TrainingConfig(
        n_episodes=40,
        n_agents=2,
        seed=4,
        timer=CountingTimerConfig(tick_cv=0.1),
        world=OUWorldConfig(rate_hz=10.0, n_sensors=2),
        representation=MicrostimuliConfig(n_microstimuli=4),
    )
    expected = train(config).episodes
    table = pq.read_table(out / "episodes.parquet")
    np.testing.assert_array_equal(
        table["perceived_interval_s"].to_numpy(), expected["perceived_interval_s"]
    )
    np.testing.assert_array_equal(table["points"].to_numpy(), expected["points"])


def test_cli_train_defaults_are_the_library_defaults() -> None:
    import inspect

    from chronoception.learning.timers import TIMERS
    from chronoception.representation import REPRESENTATIONS
    from chronoception.worlds import WORLDS

    default = {k: v.default for k, v in inspect.signature(train_command).parameters.items()}
    library = TrainingConfig()
    assert default["episodes"] == library.n_episodes and default["agents"] == library.n_agents
    assert REPRESENTATIONS[default["representation"]].config is type(library.representation)
    assert TIMERS[default["timer"]].config is type(library.timer)
    assert WORLDS[default["world"]].config is type(library.world)
    assert default["td_errors"] == library.record_td_errors
    assert isinstance(library.timer, GPTimerConfig)  # the paper's agent perceives by GP


def test_bad_training_configs() -> None:
    with pytest.raises(ValueError, match="n_episodes"):
        TrainingConfig(timer=IdealTimerConfig(), n_episodes=0)
    with pytest.raises(ValueError, match="gamma"):
        AgentConfig(gamma=1.5)
    with pytest.raises(ValueError, match="n_frames"):
        GPTimerConfig(n_frames=2)
    with pytest.raises(ValueError, match="world rate"):
        OUWorldConfig(rate=-1.0)
    with pytest.raises(ValueError, match="needs a world"):
        GPTimerConfig().build(None, np.random.default_rng(0))
    assert IdealTimerConfig().needs_frames is False

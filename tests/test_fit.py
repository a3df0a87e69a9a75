"""Probe trials (frozen agents at any interval), behaviour files, and fitting the model
to psychometric data: parameter recovery, the CLI, both engines."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from chronoception.cli import main
from chronoception.engines import (
    Behaviour,
    FitSettings,
    fit_behaviour,
    read_behaviour,
    simulate_behaviour,
)
from chronoception.engines.fit import _support_set, fit_counts
from chronoception.engines.fit_grid import simulate_grid
from chronoception.engines.recovery import format_recovery, recover
from chronoception.learning import (
    AgentConfig,
    GPTimerConfig,
    IdealTimerConfig,
    TrainingConfig,
    train,
)
from chronoception.learning.probe import (
    PROBE_GAP_S,
    probe_choices,
    probe_perceived_intervals,
    probe_perceived_intervals_many,
    reaches_second_tone,
)
from chronoception.learning.rng import agent_streams
from chronoception.representation import CSCConfig
from chronoception.tasks.interval_timing import Action
from chronoception.worlds import OUWorldConfig

MICE_X = (0.6, 1.0, 1.2, 1.35, 1.65, 1.8, 2.0, 2.4)


def test_probe_choices_are_the_trainers_greedy_choices() -> None:
    # alpha so small that w + alpha * delta * e == w: the weights stay the initial ones,
    # and with epsilon 0 every training choice is the greedy choice a probe must give.
    # About 1 in 64 random agents is greedy Start, Wait, Wait before tone 2: take many.
    k = 300
    config = TrainingConfig(
        n_episodes=8,
        n_agents=k,
        seed=3,
        timer=GPTimerConfig(n_frames=20, calibration="known"),
        world=OUWorldConfig(n_sensors=3),
        agent=AgentConfig(alpha=1e-300, epsilon_start=0.0),
        record_td_errors=False,
    )
    result = train(config)
    ep = result.episodes
    agent = np.asarray(ep["agent"])
    perceived = np.asarray(ep["perceived_interval_s"])
    reached = ~np.isnan(perceived)
    # Intervals of one step skip the Interval state: probes are longer (0.6 s and more).
    longer = reached & (np.asarray(ep["interval_s"]) > config.task.step_s + 1e-9)
    greedy_reach = reaches_second_tone(config, result.weights)
    np.testing.assert_array_equal(greedy_reach, [longer[agent == a].any() for a in range(k)])
    assert 0 < greedy_reach.sum() < k
    tau = np.full((k, 8), np.nan)
    tau[agent, np.asarray(ep["episode"])] = perceived
    choice = probe_choices(config, result.weights, np.nan_to_num(tau, nan=1.0))
    names = np.where(choice == Action.LONG, "long", np.where(choice == Action.SHORT, "short", ""))
    trained = np.full((k, 8), "", dtype=object)
    trained[agent, np.asarray(ep["episode"])] = np.asarray(ep["choice"])
    compared = ~np.isnan(tau) & greedy_reach[:, None]
    assert compared.sum() >= 10
    assert (names[compared] == trained[compared]).all()
    assert (names[~greedy_reach] == "").all()


def test_probe_perception_is_the_agents_own_and_ignores_the_representation() -> None:
    x = np.array([0.6, 1.35, 2.4])
    ideal = TrainingConfig(n_agents=2, timer=IdealTimerConfig())
    np.testing.assert_array_equal(
        probe_perceived_intervals(ideal, x, 3), np.broadcast_to(x[None, :, None], (2, 3, 3))
    )
    gp = TrainingConfig(n_agents=2, seed=1, timer=GPTimerConfig(), world=OUWorldConfig())
    tau = probe_perceived_intervals(gp, x, 40)
    assert tau.shape == (2, 3, 40)
    np.testing.assert_array_equal(tau, probe_perceived_intervals(gp, x, 40))
    other = TrainingConfig(
        n_agents=2,
        seed=1,
        timer=GPTimerConfig(),
        world=OUWorldConfig(),
        representation=CSCConfig(),
    )
    np.testing.assert_array_equal(tau, probe_perceived_intervals(other, x, 40))
    # M = 15, N = all frames: the estimate is near the truth with CV ~ 0.1-0.2
    rel = tau / x[None, :, None]
    assert np.all(np.abs(np.median(rel, axis=(0, 2)) - 1.0) < 0.1)
    assert np.all(np.std(rel, axis=(0, 2)) < 0.3)
    with pytest.raises(ValueError, match="positive"):
        probe_perceived_intervals(gp, [0.0, 1.0], 2)


def test_probes_of_runs_together_are_each_agents_own_timer() -> None:
    """probe_perceived_intervals_many (worlds shared by runs that differ in N or the
    representation, stepped in one batch, perceived in batched calls) equals each agent
    stepping its own world and perceiving with its own GPTimer (the reference
    estimator), recording by recording."""
    x = np.array([0.6, 1.35, 2.4])
    world = OUWorldConfig(n_sensors=4)
    configs = [
        TrainingConfig(
            n_agents=2, seed=3, timer=GPTimerConfig(n_frames=n, calibration_s=10.0), world=world
        )
        for n in (5, 60)
    ]
    configs.append(
        TrainingConfig(
            n_agents=3,
            seed=3,
            timer=GPTimerConfig(calibration_s=10.0),
            world=world,
            representation=CSCConfig(),
        )
    )
    got = probe_perceived_intervals_many(configs, x, 3)
    for config, tau in zip(configs, got, strict=True):
        assert tau.shape == (config.n_agents, x.size, 3)
        for k in range(config.n_agents):
            streams = agent_streams(config.seed, k)
            own = config.world.build()
            own.reset(seed=streams.world)
            timer = config.timer.build(own, streams.timer)
            for trial in range(3):
                for i, duration in enumerate(x):
                    _, before = own.advance(PROBE_GAP_S)
                    _, during = own.advance(float(duration))
                    recording = np.concatenate([before[-1:], during])
                    expected = timer.perceive(np.array([duration]), [recording])[0]
                    np.testing.assert_allclose(tau[k, i, trial], expected, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(got[0], probe_perceived_intervals(configs[0], x, 3))


def _write_csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("interval_s,p\n1,0.5\n2,0.6\n", "missing column 'p_long'"),
        ("interval_s,p_long\n1,0.5\n", "at least 2 intervals"),
        ("interval_s,p_long\n1,0.5\n2,1.5\n", "p_long must be in [0, 1]"),
        ("interval_s,p_long\n1,0.5\n2,abc\n", "not a number"),
        ("interval_s,p_long,n_trials\n1,0.5,10\n2,0.6,0\n", "positive integer"),
        ("interval_s,p_long\n1,0.5\n1,0.6\n", "repeated interval_s"),
        ("interval_s,p_long\n-1,0.5\n1,0.6\n", "interval_s must be > 0"),
    ],
)
def test_bad_behaviour_file_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    csv = _write_csv(tmp_path / "b.csv", text)
    with pytest.raises(SystemExit) as stop:
        main(["fit", str(csv), "--out", str(tmp_path / "fit")])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "fit" / "fit.json").exists()


def test_read_behaviour_counts_and_order(tmp_path: Path) -> None:
    csv = _write_csv(tmp_path / "b.csv", "interval_s,p_long,n_trials\n2.0,0.9,50\n1.0,0.1,40\n")
    b = read_behaviour(csv)
    np.testing.assert_array_equal(b.interval_s, [1.0, 2.0])
    np.testing.assert_array_equal(b.n_trials, [40, 50])
    assert b.counts_given
    b2 = read_behaviour(_write_csv(tmp_path / "c.csv", "interval_s,p_long\n1,0.2\n2,0.8\n"), 77)
    assert not b2.counts_given and list(b2.n_trials) == [77, 77]


def test_fit_settings_boundary_dimension() -> None:
    s = FitSettings(
        sensors=(3,), frames=(10,), beta=(0.1,), boundary=("short", "long"), lapse=(0.0, 0.1)
    )
    assert s.cells == [(3, 10, 0.1, "short"), (3, 10, 0.1, "long")]
    assert s.grid == [
        (3, 10, 0.1, "short", 0.0),
        (3, 10, 0.1, "short", 0.1),
        (3, 10, 0.1, "long", 0.0),
        (3, 10, 0.1, "long", 0.1),
    ]
    assert s.options(*s.cells[1])["boundary_interval"] == "long"
    with pytest.raises(ValueError, match=r"lapse: rates must be in \[0, 1\)"):
        FitSettings(lapse=(0.0, 1.0))
    with pytest.raises(ValueError, match="boundary: unknown value 'middle'"):
        FitSettings(boundary=("both", "middle"))
    with pytest.raises(ValueError, match="distinct"):
        FitSettings(boundary=("both", "both"))
    with pytest.raises(ValueError, match="set by the fit"):
        FitSettings(base={"boundary_interval": "short"})


def test_categorical_95_set_is_the_fewest_values_covering_95_percent() -> None:
    grid = ("both", "short", "long")
    assert _support_set(["short"] * 96 + ["both"] * 4, grid, "short") == ("short",)
    assert _support_set(["long"] * 90 + ["both"] * 6 + ["short"] * 4, grid, "long") == (
        "long",
        "both",
    )
    assert _support_set(["both"] * 50 + ["short"] * 50, grid, "both") == ("both", "short")
    assert _support_set([], grid, "long") == ("long",)


def test_lapse_is_fitted_from_the_simulated_counts() -> None:
    # one trained cell whose agents answer Long with probability q; an animal that lapses
    # on 20 % of its choices: the fit must pick lapse 0.2 and report (1 - 0.2) q + 0.1
    s = FitSettings(
        sensors=(3,),
        frames=(10,),
        beta=(0.1,),
        boundary=("both",),
        lapse=(0.0, 0.1, 0.2, 0.3),
        agents=2,
        bootstrap=50,
    )
    q = np.array([0.0, 0.0, 0.5, 1.0, 1.0])
    n_choice = np.full((1, 2, 5), 1000, dtype=np.int64)
    n_long = np.rint(q * 1000).astype(np.int64)[None, None, :].repeat(2, axis=1)
    p = 0.8 * q + 0.1
    animal = Behaviour(np.array([0.6, 1.0, 1.5, 2.0, 2.4]), p, np.full(5, 400), True)
    result = fit_counts(animal, s, n_long, n_choice)
    assert result.parameters["lapse"] == 0.2
    np.testing.assert_allclose(result.fitted_p_long, p)
    assert result.rmse < 1e-12
    assert result.covers("lapse", 0.2) and not result.covers("lapse", 0.0)


RECOVERY = FitSettings(
    sensors=(2, 12),
    frames=(5, 40),
    beta=(0.1, 0.4),
    boundary=("short", "long"),
    lapse=(0.0, 0.1, 0.2),
    episodes=800,
    agents=4,
    probe_trials=100,
    bootstrap=200,
)


def test_parameter_recovery_small_grid() -> None:
    truth: dict[str, float | str] = {"sensors": 12, "frames": 40, "beta": 0.1}
    truth.update(boundary="short", lapse=0.1)
    # the synthetic animal: other agents (seed 101) than the fit's (seed 0)
    animal = simulate_behaviour(
        12, 40, 0.1, MICE_X, 300, seed=101, boundary="short", lapse=0.1, agents=4, episodes=800
    )
    result = fit_behaviour(animal, RECOVERY, workers=2)
    for name, value in truth.items():
        assert result.covers(name, value), (name, result.interval95, result.set95)
    # the data discriminate: the true cell is far more likely than the least precise one,
    # and than the same perception trained with the other boundary reward
    grid = RECOVERY.grid
    ll = result.grid_log_likelihood
    true = ll[grid.index((12, 40, 0.1, "short", 0.1))]
    assert true - ll[grid.index((2, 5, 0.1, "short", 0.1))] > 10
    assert true - ll[grid.index((12, 40, 0.1, "long", 0.1))] > 10
    assert result.rmse < 0.1


def test_simulations_are_identical_on_both_engines() -> None:
    settings = FitSettings(
        sensors=(2, 3),
        frames=(10,),
        beta=(0.1, 0.3),
        boundary=("both", "short"),
        episodes=200,
        agents=2,
        probe_trials=15,
        bootstrap=0,
    )
    totals: list[int] = []
    local = simulate_grid(
        settings, [0.9, 2.1], engine="local", workers=2, progress=lambda d, t: totals.append(t)
    )
    assert set(totals) == {2}  # one task per M: its cells trained together, its probes
    dask = simulate_grid(settings, [0.9, 2.1], engine="dask", workers=2)
    np.testing.assert_array_equal(local.n_long, dask.n_long)
    np.testing.assert_array_equal(local.n_choice, dask.n_choice)


def test_fit_cli_writes_json_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = _write_csv(
        tmp_path / "mouse.csv", "interval_s,p_long\n0.6,0.05\n1.35,0.35\n1.8,0.72\n2.4,0.95\n"
    )
    with pytest.raises(SystemExit) as stop:
        main(
            [
                "fit",
                str(csv),
                "--out",
                str(tmp_path / "fit"),
                "--sensors",
                "3,8",
                "--frames",
                "10",
                "--beta",
                "0.1",
                "--boundary",
                "both,SHORT",
                "--lapse",
                "0,0.1",
                "--episodes",
                "300",
                "--agents",
                "2",
                "--probe-trials",
                "20",
                "--bootstrap",
                "20",
                "--json",
            ]
        )
    assert stop.value.code == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["parameters"]) == {"sensors", "frames", "beta", "boundary", "lapse"}
    assert out["parameters"]["lapse"] in (0.0, 0.1)
    lo, hi = out["interval95"]["lapse"]
    assert lo <= out["parameters"]["lapse"] <= hi
    assert out["parameters"]["sensors"] in (3, 8)
    assert out["parameters"]["boundary"] in ("both", "short")
    assert out["grid"]["boundary"] == ["both", "short"]
    assert set(out["interval95"]["boundary"]) <= {"both", "short"}
    assert out["parameters"]["boundary"] in out["interval95"]["boundary"]
    assert sum(out["bootstrap_support"]["boundary"].values()) == pytest.approx(1.0)
    assert len(out["fitted_p_long"]) == 4
    assert all(0.0 <= p <= 1.0 for p in out["fitted_p_long"])
    assert out["simulated_trials_per_interval"] == 40
    assert out["n_trials_given"] is False
    # what the data identify: the combinations with intervals, M and N's confounding
    assert set(out["identifiable"]) == {"effective_evidence", "perceptual_weber", "lapse"}
    e = out["identifiable"]["effective_evidence"]
    m, n = out["parameters"]["sensors"], out["parameters"]["frames"]
    assert e["estimate"] == (n - 1) * m and e["grid_range"] == [27.0, 72.0]
    assert e["interval95"][0] <= e["estimate"] <= e["interval95"][1]
    w = out["identifiable"]["perceptual_weber"]
    assert 0.0 < w["grid_range"][0] <= w["estimate"] <= w["grid_range"][1] < 1.0
    assert "not identified separately" in out["confounding"]
    assert (tmp_path / "fit" / "fit.png").stat().st_size > 1000
    assert json.loads((tmp_path / "fit" / "fit.json").read_text())["rmse"] == out["rmse"]
    from chronoception.engines.cli import format_fit

    printed = "\n".join(format_fit(out))
    assert "effective_evidence" in printed and "perceptual_weber" in printed
    assert "(confounded, see below)" in printed and out["confounding"] in printed


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--boundary", "both,middle", "unknown value 'middle'"),
        ("--boundary", " , ", "at least one value"),
        ("--sensors", "3,x", "comma-separated numbers"),
        ("--sensors", "3,inf", "--sensors: expected comma-separated integers"),
        ("--frames", "nan", "--frames: expected comma-separated integers"),
        ("--lapse", "0,1.5", "lapse: rates must be in [0, 1)"),
    ],
)
def test_bad_grid_option_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str, message: str
) -> None:
    csv = _write_csv(tmp_path / "b.csv", "interval_s,p_long\n1,0.2\n2,0.8\n")
    with pytest.raises(SystemExit) as stop:
        main(["fit", str(csv), "--out", str(tmp_path / "fit"), flag, value])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "fit").exists()


def test_an_error_under_the_progress_bar_is_the_only_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The bar starts before the engine meets a bad address: its last frame was left on
    stderr above the error."""
    csv = _write_csv(tmp_path / "b.csv", "interval_s,p_long\n1,0.2\n2,0.8\n")
    small = ["--episodes", "2", "--agents", "1", "--probe-trials", "1", "--bootstrap", "0"]
    with pytest.raises(SystemExit) as stop:
        main(["fit", str(csv), "--out", str(tmp_path / "fit"), *small, "--engine", "dask",
              "--scheduler", ""])  # fmt: skip
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("chronoception: error: ") and err.count("\n") == 1, repr(err)
    assert not (tmp_path / "fit").exists()


def test_recovery_module_reports_coverage_per_parameter() -> None:
    settings = FitSettings(
        sensors=(3,),
        frames=(10,),
        beta=(0.2,),
        boundary=("both", "short"),
        lapse=(0.0, 0.1),
        episodes=300,
        agents=2,
        probe_trials=20,
        bootstrap=20,
    )
    truth = (3, 10, 0.2, "short", 0.1)
    result = recover([truth], settings, n_trials=100, workers=2)
    (row,) = result["rows"]
    assert row["truth"]["boundary"] == "short" and row["seed"] == 1001
    assert set(row["covered"]) == {"sensors", "frames", "beta", "boundary", "lapse"}
    assert row["covered"]["sensors"] and row["covered"]["frames"]  # one-value grid
    assert row["all_covered"] == all(row["covered"].values())
    assert 0.0 <= result["mice"]["rmse"] < 1.0
    assert set(row["identifiable"]) == {"effective_evidence", "perceptual_weber", "lapse"}
    e = row["identifiable"]["effective_evidence"]
    assert e["truth"] == 27.0 and e["covered"]  # one (M, N) in the grid
    assert e["width_fraction"] is None and not e["recovered"]  # no range: nothing to pin
    lapse = row["identifiable"]["lapse"]
    assert lapse["truth"] == 0.1 and lapse["width_fraction"] in (0.0, 1.0)
    assert lapse["recovered"] == (lapse["covered"] and lapse["width_fraction"] <= 1 / 3)
    assert row["all_recovered"] == all(c["recovered"] for c in row["identifiable"].values())
    assert "confounding" in result and "criterion" in result
    table = format_recovery(result)
    assert "truth M=3 N=10 beta=0.2 short lapse=0.1" in table and "mice -> fit" in table
    assert "effective_evidence" in table and "of the grid's range" in table
    assert "noise: data's binomial SE" in table and row["noise"]["agents_per_cell"] == 2
    with pytest.raises(ValueError, match="not a point of the grid"):
        recover([(5, 10, 0.2, "both", 0.0)], settings)
    with pytest.raises(ValueError, match="seed must differ"):
        recover([truth], settings, seed=0)


def test_cli_grid_defaults_are_the_fit_settings_defaults() -> None:
    import inspect

    from chronoception.engines.cli import _choices, _floats, _ints, fit_command

    default = {k: v.default for k, v in inspect.signature(fit_command).parameters.items()}
    s = FitSettings()
    assert _ints(default["sensors"], "--sensors") == s.sensors
    assert _ints(default["frames"], "--frames") == s.frames
    assert _floats(default["beta"], "--beta") == s.beta
    assert _choices(default["boundary"], "--boundary", ("both", "short", "long")) == s.boundary
    assert _floats(default["lapse"], "--lapse") == s.lapse
    for name in ("episodes", "agents", "probe_trials", "bootstrap", "seed"):
        assert default[name] == getattr(s, name), name
    from chronoception.engines.cli import fit_recovery_command

    recovery = inspect.signature(fit_recovery_command).parameters
    assert recovery["agents"].default == s.agents


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["fit-recovery", "--seed", "0"], "seed must differ"),
        (["fit-recovery", "--n-trials", "0"], "--n-trials"),
        (["fit-recovery", "--workers", "0"], "--workers"),
        (["fit-recovery", "--agents", "0"], "--agents"),
        (["bench", "--section", "fitt"], "unknown section 'fitt'"),
    ],
)
def test_recovery_and_bench_bad_values_are_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err

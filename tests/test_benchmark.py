"""The benchmark: a step counter cannot beat chance on the hidden clock, any policy is
evaluated through the Gymnasium API, the CLI commands."""

from __future__ import annotations

import json
import math
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from chronoception.analysis import PsychometricFitWarning
from chronoception.benchmark import (
    OraclePerception,
    SB3Policy,
    StepCounterAgent,
    TDAgent,
    evaluate_agent,
    gp_perception,
    load_sb3_model,
    make_env,
    write_evaluation,
)
from chronoception.cli import app
from chronoception.tasks import (
    HIDDEN_CLOCK_ENV_ID,
    MOUSE_INTERVALS_S,
    PAPER_ENV_ID,
    Action,
)
from chronoception.tasks.wrappers import OracleIntervalObservation

S, W, SH, LO = (int(a) for a in (Action.START, Action.WAIT, Action.SHORT, Action.LONG))
TINY = {"world": "ou", "world_options": {"n_sensors": 1}}  # the step counter reads no frames
PAPER_INTERVALS = (0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.1, 2.4)


def play_episodes(env: Any, policy: Any, n: int) -> np.ndarray:
    """Points of ``n`` episodes of the env's own intervals (no probes)."""
    points = []
    for _ in range(n):
        policy.reset()
        obs, _ = env.reset()
        while True:
            obs, _r, term, trunc, info = env.step(policy(obs))
            if term or trunc:
                points.append(info["points"])
                break
    return np.array(points)


# ------------------------------------------------------------------ the step counter
# a quick budget gives step or flat curves: their warning is expected here (it is asserted
# with pytest.warns in the tests above)
_QUICK_CURVES = pytest.mark.filterwarnings(
    "ignore::chronoception.analysis.psychometric_fit.PsychometricFitWarning"
)


def test_step_counter_is_near_perfect_on_the_paper_task_and_at_chance_on_the_hidden_clock() -> None:
    n = 2400  # evaluation episodes per variant
    paper = make_env(PAPER_ENV_ID, TINY)
    paper.reset(seed=1)
    counter = StepCounterAgent(seed=0).train(paper, 2500)
    correct = play_episodes(paper, counter.policy(), n) == 4
    assert correct.mean() >= 0.99

    hidden = make_env(HIDDEN_CLOCK_ENV_ID, TINY)
    hidden.reset(seed=1)
    counter = StepCounterAgent(seed=0).train(hidden, 1500)
    correct = play_episodes(hidden, counter.policy(), n) == 4
    # chance is 1/2 (half the intervals are short); 3 binomial SEs: a 0.3 % false alarm
    se = math.sqrt(0.25 / n)
    assert abs(correct.mean() - 0.5) <= 3 * se
    # and its psychometric curve is flat: the history of cues is the same at every interval
    with pytest.warns(PsychometricFitWarning, match="flat"):
        result = evaluate_agent(counter.policy(), HIDDEN_CLOCK_ENV_ID, env_kwargs=TINY, n_trials=20)
    assert len(set(result["psychometric"]["p_long"])) == 1
    assert "all_equal_responses" in result["fits"]["no_lapse"]["flags"]
    assert not result["evaluation"]["monotone"]


# ------------------------------------------------------------------ any policy, evaluated
class FrameChange:
    """Start, Wait, then Long if the frames changed more than the OU model expects at 1.5 s:
    a model-based policy of a few lines (mean squared change between shown frames)."""

    def __init__(self, rate: float = 0.65, noise: float = 0.2, n_frames: int = 13) -> None:
        gap = 1.5 / (n_frames - 1)
        self.threshold = 2 * (1 - math.exp(-rate * gap)) + 2 * noise**2
        self.steps = 0

    def reset(self) -> None:
        self.steps = 0

    def __call__(self, obs: dict[str, Any]) -> int:
        self.steps += 1
        if self.steps == 1:
            return S
        n = int(obs["n_frames"])
        if n == 0:
            return W
        change = float(np.mean(np.diff(obs["frames"][:n], axis=0) ** 2))
        return LO if change > self.threshold else SH


def test_evaluate_agent_with_a_policy_of_our_own(tmp_path: Path) -> None:
    result = evaluate_agent(FrameChange(), HIDDEN_CLOCK_ENV_ID, n_trials=30, seed=3)
    ps, ev = result["psychometric"], result["evaluation"]
    assert ps["intervals_s"] == list(MOUSE_INTERVALS_S)
    assert ps["n_trials"] == [30] * 8 and ev["n_episodes"] == 240
    # the frames alone tell the time: far above chance, a rising curve (30 trials a
    # point: adjacent points may swap, so the trend, not each step, is checked)
    assert ev["accuracy"] > 0.5 + 5 * ev["chance_se"]
    assert np.corrcoef(MOUSE_INTERVALS_S, ps["p_long"])[0, 1] > 0.9
    assert ps["p_long"][0] < 0.2 and ps["p_long"][-1] > 0.8
    assert 1.0 < ps["pse_s"] < 2.0 and 0.05 < ps["weber_fraction"] < 1.0
    assert result["fits"]["no_lapse"]["flags"] == []
    low, high = result["fits"]["no_lapse"]["ci"]["pse_s"]
    assert low < ps["pse_s"] < high
    # reproduce's psychometric fields, and more
    reproduce_fields = {
        "intervals_s", "p_long", "n_trials", "ci95", "pse_s", "sigma_s", "weber_fraction",
        "fit_method", "rmse_vs_mouse", "pse_minus_mouse_s", "pse_per_agent_s", "mouse",
        "paper_robot", "criteria", "n_agents",
    }  # fmt: skip
    assert reproduce_fields <= set(ps)
    path = write_evaluation(result, tmp_path / "ev")
    assert json.loads(path.read_text())["psychometric"]["rmse_vs_mouse"] == ps["rmse_vs_mouse"]


def test_evaluate_agent_pools_agents_and_checks_its_input() -> None:
    always_long = [lambda obs: LO if obs["n_frames"] else (S if obs["cue"] == 0 else W)] * 2
    with pytest.warns(PsychometricFitWarning, match="flat"):
        result = evaluate_agent(always_long, HIDDEN_CLOCK_ENV_ID, env_kwargs=TINY, n_trials=2)
    assert result["evaluation"]["n_agents"] == 2 and result["evaluation"]["n_episodes"] == 32
    assert result["psychometric"]["p_long"] == [1.0] * 8
    never_choose = evaluate_agent(lambda obs: W, PAPER_ENV_ID, env_kwargs=TINY, n_trials=1,
                                  intervals_s=PAPER_INTERVALS)  # fmt: skip
    assert never_choose["evaluation"]["choice_rate"] == 0.0
    assert never_choose["psychometric"]["p_long"] == [] and math.isnan(
        never_choose["psychometric"]["pse_s"]
    )
    with pytest.raises(TypeError, match="callable"):
        evaluate_agent(3, HIDDEN_CLOCK_ENV_ID)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_trials"):
        evaluate_agent(lambda obs: W, HIDDEN_CLOCK_ENV_ID, n_trials=0)
    with pytest.raises(ValueError, match="whole steps"):  # the paper's task has no 1.35 s
        evaluate_agent(lambda obs: W, PAPER_ENV_ID, env_kwargs=TINY, n_trials=1)


# ------------------------------------------------------------------ the TD agents
@_QUICK_CURVES
def test_td_agent_with_an_ideal_clock_learns_the_hidden_clock() -> None:
    env = OracleIntervalObservation(make_env(HIDDEN_CLOCK_ENV_ID, TINY))
    env.reset(seed=0)
    agent = TDAgent(OraclePerception(), seed=0).train(env, 2500)
    result = evaluate_agent(
        agent.policy(), HIDDEN_CLOCK_ENV_ID, env_kwargs=TINY,
        observation=OracleIntervalObservation, n_trials=10,
    )  # fmt: skip
    assert result["evaluation"]["accuracy"] >= 0.9
    with pytest.raises(ValueError, match="OracleIntervalObservation"):
        OraclePerception().perceive(np.zeros((0, 1)), {"cue": 1})


def test_gp_perception_reads_time_off_the_frames_the_agent_sees() -> None:
    env = make_env(HIDDEN_CLOCK_ENV_ID)
    env.reset(seed=0)
    perception = gp_perception(env.unwrapped.world_config, seed=1)  # type: ignore[attr-defined]
    perceived = {}
    for x in (0.6, 2.4):
        values = []
        for _ in range(12):
            env.reset(options={"interval_s": x})
            env.step(S)
            obs, *_ = env.step(W)
            values.append(perception.perceive(obs["frames"][: obs["n_frames"]], obs))
        perceived[x] = float(np.median(values))
    # CV about 0.3 with 13 frames of 5 sensors: the medians of 12 are well apart
    assert 0.3 < perceived[0.6] < 1.0 and 1.5 < perceived[2.4] < 3.5


# ------------------------------------------------------------------ Stable-Baselines3 path
class FakeRecurrentModel:
    """Records what predict receives (the SB3 predict signature)."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, bool]] = []

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        self.calls.append((state, bool(episode_start[0])))
        return np.array([W]), (0 if state is None else state + 1)


def test_sb3_policy_carries_its_state_through_an_episode() -> None:
    model = FakeRecurrentModel()
    policy = SB3Policy(model)
    assert [policy(None) for _ in range(3)] == [W, W, W]
    policy.reset()
    policy(None)
    assert model.calls == [(None, True), (0, False), (1, False), (None, True)]
    with pytest.raises(TypeError, match="Stable-Baselines3"):
        SB3Policy(object())


def test_load_sb3_model_reports_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no such model"):
        load_sb3_model(tmp_path / "missing.zip")
    bad = tmp_path / "bad.zip"
    bad.write_text("not a zip")
    with pytest.raises(ValueError, match="not a saved Stable-Baselines3 model"):
        load_sb3_model(bad)
    ppo = tmp_path / "ppo.zip"
    with zipfile.ZipFile(ppo, "w") as archive:
        data = {"policy_class": {"__module__": "stable_baselines3.common.policies"}}
        archive.writestr("data", json.dumps(data))
    with pytest.raises(ValueError, match="--algo"):  # PPO and A2C share their policy class
        load_sb3_model(ppo)
    with pytest.raises(ValueError, match="unknown algorithm"):
        load_sb3_model(ppo, "sac")


# ------------------------------------------------------------------ command line
@_QUICK_CURVES
def test_evaluate_agent_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "my_policies.py").write_text(
        "class StartWaitLong:\n"
        "    def reset(self):\n        self.steps = 0\n"
        "    def __call__(self, obs):\n"
        "        self.steps = getattr(self, 'steps', 0) + 1\n"
        "        return (0, 1, 3)[min(self.steps, 3) - 1]\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    runner = CliRunner()
    out = tmp_path / "ev"
    result = runner.invoke(
        app,
        ["evaluate-agent", "--policy", "my_policies:StartWaitLong", "--trials", "3",
         "--world", "ou", "-w", "n_sensors=2", "--out", str(out)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "accuracy 0.500" in result.output
    data = json.loads((out / "evaluation.json").read_text())
    assert data["psychometric"]["p_long"] == [1.0] * 8
    assert data["evaluation"]["env_id"] == HIDDEN_CLOCK_ENV_ID
    sys.modules.pop("my_policies", None)


def test_evaluate_agent_policy_not_on_the_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A policy module in the current directory, which the console script does not
    search: the error says how to make it importable; a module missing inside the
    policy's own module is reported as it is, without that hint."""
    from chronoception.cli import main

    (tmp_path / "here_policy.py").write_text("def act(obs):\n    return 0\n")
    (tmp_path / "broken_policy.py").write_text("import not_installed_anywhere\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".", str(tmp_path))])
    with pytest.raises(SystemExit) as stop:
        main(["evaluate-agent", "--out", str(tmp_path / "x"), "--policy", "here_policy:act"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "cannot import 'here_policy'" in err and err.count("\n") == 1
    assert "must be installed or on PYTHONPATH (e.g. PYTHONPATH=.)" in err
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(SystemExit) as stop:
        main(["evaluate-agent", "--out", str(tmp_path / "x"), "--policy", "broken_policy:act"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "No module named 'not_installed_anywhere'" in err and "PYTHONPATH" not in err
    for name in ("here_policy", "broken_policy"):
        sys.modules.pop(name, None)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy", "nowhere:thing"], "cannot import"),
        (["--policy", "json:nothing"], "has no"),
        (["--policy", "json"], "MODULE:NAME"),
        (["--policy", "json:loads", "--sb3", __file__], "exactly one"),
        ([], "exactly one"),
        (["--policy", "json:loads", "--trials", "0"], "--trials"),
        (["--policy", "json:loads", "-w", "n_sensors=2"], "needs --world"),
        (["--policy", "json:loads", "--world", "mars"], "mars"),
        (["--sb3", "missing.zip"], "does not exist"),
        (["--policy", "json:loads", "--env", "CartPole-v1"], "unknown variant"),
        (["--policy", "json:loads", "--observation", "pixels"], "unknown observation"),
        (["--sb3", __file__, "--algo", "sac"], "unknown algorithm"),
        (["--policy", "json:loads", "--intervals", "1,-2"], "positive seconds"),
        # the paper's task has whole steps only: the mice's default 1.0 s is refused up
        # front, naming the intervals and what to give instead
        (
            ["--policy", "json:loads", "--env", PAPER_ENV_ID],
            "1, 1.35, 1.65, 2 s of the default (the mice's) intervals are not: give e.g. "
            "--intervals 0.3,0.6,0.9,1.2,1.5,1.8,2.1,2.4",
        ),
        (
            ["--policy", "json:loads", "--env", PAPER_ENV_ID, "--intervals", "0.3,0.5"],
            "0.5 s of the given intervals are not",
        ),
    ],
)
def test_evaluate_agent_command_bad_input(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from chronoception.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["evaluate-agent", "--out", str(tmp_path / "x"), *args])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x" / "evaluation.json").exists()


def test_baselines_without_the_sb3_extra_is_refused_up_front(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The default agents include dqn-cue-stack: without torch / Stable-Baselines3 the
    command stops before training any row, in one line naming what to do (it used to
    train the rows before it, then end in a traceback)."""
    import importlib.util

    from chronoception.benchmark.baselines import missing_sb3_modules
    from chronoception.cli import main

    real = importlib.util.find_spec
    absent = {"torch", "stable_baselines3", "sb3_contrib"}
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name in absent else real(name, *a)
    )
    assert missing_sb3_modules(["gp", "dqn-flat", "recurrent-ppo-cue", "ideal"]) == {
        "dqn-flat": ["torch", "stable_baselines3"],
        "recurrent-ppo-cue": ["torch", "sb3_contrib"],
    }
    assert missing_sb3_modules(["gp", "ideal", "step-counter"]) == {}
    out = tmp_path / "b"
    with pytest.raises(SystemExit) as stop:
        main(["baselines", "--quick", "--out", str(out)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "dqn-cue-stack: the sb3 extra is not installed (no stable_baselines3, torch)" in err
    assert "leave them out: --agents gp,ideal,step-counter" in err
    assert not (out / "baselines.json").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--variants", " , "], "Invalid value for --variants: give at least one"),
        (["--agents", ""], "Invalid value for --agents: give at least one"),
        (["--variants", "paper,mars"], "unknown variant 'mars'"),
    ],
)
def test_baselines_command_bad_lists_name_their_option(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An empty --variants was reported as --agents."""
    from chronoception.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["baselines", "--quick", "--out", str(tmp_path / "b"), *args])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "b").exists()


@_QUICK_CURVES
def test_baselines_command_quick(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "b"
    args = ["baselines", "--quick", "--agents", "step-counter", "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    rows = json.loads((out / "baselines.json").read_text())["rows"]
    assert [(r["variant"], r["agent"]) for r in rows] == [
        ("paper", "step-counter"),
        ("hidden", "step-counter"),
    ]
    assert rows[0]["accuracy"] == 1.0 and rows[1]["accuracy"] == 0.5
    assert "| hidden | step-counter |" in (out / "baselines.md").read_text()
    bad = runner.invoke(app, ["baselines", "--agents", "alphazero", "--out", str(out)])
    assert bad.exit_code == 2


@_QUICK_CURVES
def test_baselines_rows_do_not_depend_on_the_worker_count(tmp_path: Path) -> None:
    from chronoception.benchmark.baselines import BaselineSizes, run_baselines

    sizes = BaselineSizes(step_counter_episodes=300, trials=5, td_agents=1, td_episodes=200,
                          checkpoint_every=100, td_trials=2)  # fmt: skip
    runs = [
        run_baselines(tmp_path / str(w), agents=("ideal", "step-counter"), sizes=sizes, workers=w)
        for w in (1, 2)
    ]
    strip = [[{k: v for k, v in r.items() if k != "run_time_s"} for r in rows] for rows in runs]
    assert len(strip[0]) == 4 and json.dumps(strip[0]) == json.dumps(strip[1])
    with pytest.raises(ValueError, match="workers"):
        run_baselines(tmp_path / "x", agents=("step-counter",), workers=0)

"""The README stays true: its quick Python examples run as written and print what their
comments say, and every option its command-line synopsis shows exists in that command."""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path
from typing import Any

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(language: str) -> list[str]:
    text = README.read_text(encoding="utf-8")
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.S | re.M)


def _block(first_line: str) -> str:
    found = [b for b in _blocks("python") if b.startswith(first_line)]
    assert len(found) == 1, f"README has {len(found)} python blocks starting {first_line!r}"
    return found[0]


def _run(code: str, cwd: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    monkeypatch.chdir(cwd)
    namespace: dict[str, Any] = {"__name__": "readme"}
    exec(compile(code, str(README), "exec"), namespace)
    return namespace


def _numbers(comment: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+\.\d+", comment)]


def test_the_perception_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ns = _run(_block("import numpy as np\n"), tmp_path, monkeypatch)
    est, cal = ns["est"], ns["cal"]
    low, high = est.interval95
    assert low <= est.map <= high
    assert low < 7.0 < high  # "~7 s": the interval holds the true 7 s
    assert ns["ll"].shape == (200,)
    assert cal.kernel.family in ("ou", "ou2")  # "1 or 2 OU terms, by BIC"


def test_the_worlds_and_logs_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ns = _run(_block("from chronoception.worlds import RobotWorld"), tmp_path, monkeypatch)
    assert ns["scans"].shape == (1201, 365)  # "[1201, 365] ranges in metres"
    assert (tmp_path / "run" / "run.mcap").is_file()  # "a ROS 2 bag directory run/"
    log = ns["log"]
    assert log.frames.shape == (1201, 365)


def test_the_psychometric_example_prints_its_comments(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    code = _block("from chronoception.analysis import fit_psychometric")
    ns = _run(code, tmp_path, monkeypatch)
    fit = ns["fit"]
    lines = code.splitlines()
    point = next(line for line in lines if line.startswith("fit.pse_s,"))
    expected = _numbers(point.split("#", 1)[1])
    got = [fit.pse_s, fit.sigma_s, fit.weber_fraction, fit.lapse_rate]
    assert [round(g, 3) for g in got] == expected
    spread = next(line for line in lines if line.startswith("fit.pse_ci_s,"))
    expected = _numbers(spread.split("#", 1)[1])
    got = [*fit.pse_ci_s.to_list(), *fit.weber_ci.to_list()]
    assert [round(g, 3) for g in got] == expected[:4]
    assert round(fit.deviance_p_value, 2) == expected[4]
    assert fit.flags == ()


def test_the_gymnasium_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("gymnasium")
    ns = _run(_block("import gymnasium as gym"), tmp_path, monkeypatch)
    obs = ns["obs"]
    assert int(obs["n_frames"]) == 13  # "13 frames of it"
    ns["env"].close()


def test_the_custom_world_example_trains(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The README's own world, registered by name, runs as written (it once used an
    undefined ToyWorld) and `train` takes it with a world option, as its comment says."""
    from chronoception.cli import main
    from chronoception.worlds import WORLDS

    # a module of its own, as a user's file would be (the registry reads the fields'
    # docstrings from its source; exec() here would inherit this file's __future__ flags)
    (tmp_path / "readme_toy_world.py").write_text(_block("from dataclasses import dataclass\n"))
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        module = importlib.import_module("readme_toy_world")
        world = module.ToyWorldConfig(n_sensors=4).build()
        world.reset(0)
        t1, f1 = world.advance(1.0)
        t2, f2 = world.advance(1.0)
        assert f1.shape == (21, 4) and f2.shape == (20, 4)  # scans k / 20 Hz, tiled
        assert t1[0] == 0.0 and t2[0] == 1.05 and t2[-1] == 2.0
        out = tmp_path / "train"
        args = ["train", "--world", "toy", "-w", "n_sensors=5", "--episodes", "20"]
        with pytest.raises(SystemExit) as exc:
            main([*args, "--out", str(out)])
        assert exc.value.code == 0, capsys.readouterr().err
        assert (out / "episodes.parquet").is_file()
    finally:
        if "toy" in WORLDS:
            WORLDS.unregister("toy")
        sys.modules.pop("readme_toy_world", None)


def _synopsis() -> dict[str, set[str]]:
    """Options the README's command-line synopsis shows, per command."""
    (block,) = [b for b in _blocks("sh") if b.startswith("chronoception simulate")]
    joined = block.replace("\\\n", " ")
    shown: dict[str, set[str]] = {}
    for line in joined.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) < 2 or words[0] != "chronoception" or words[1].isupper():
            continue
        options = {w for w in re.findall(r"--[a-z][a-z0-9-]*", " ".join(words[2:]))}
        shown.setdefault(words[1], set()).update(options)
    return shown


def test_every_option_of_the_cli_synopsis_exists(capsys: pytest.CaptureFixture[str]) -> None:
    from chronoception.cli import main

    shown = _synopsis()
    assert {"simulate", "calibrate", "estimate", "reproduce", "perception-benchmark"} <= set(shown)
    for command, options in shown.items():
        with pytest.raises(SystemExit) as exc:
            main([command, "--help"])
        assert exc.value.code == 0, command
        # Rich may wrap or colour the help: compare the option names alone
        text = re.sub(r"\x1b\[[0-9;]*m", "", capsys.readouterr().out)
        missing = sorted(o for o in options if o not in text)
        assert not missing, f"{command}: the README shows {missing}, its --help does not"

"""One command line: every command's help without the heavy stack (the import graph, not
the time: speed is ``chronoception bench --section cli``), and every option of every
command, found by walking the app, refusing a bad value with one line and exit code 2."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import Any

import pytest
import typer.main

from chronoception.cli import app, main

#: what building any command's help must not import (each costs 0.1-1 s at start-up)
HEAVY = (
    "numba",
    "llvmlite",
    "scipy",
    "matplotlib",
    "mujoco",
    "gymnasium",
    "pyarrow",
    "dask",
    "distributed",
    "joblib",
    "rosbags",
    "mcap",
    "sklearn",
    "celerite2",
)

COMMANDS: dict[str, Any] = dict(typer.main.get_command(app).commands)  # type: ignore[attr-defined]


def _loaded_after(code: str) -> list[str]:
    """The heavy modules in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    probe = f"import json, sys\n{code}\nprint(json.dumps(sorted(sys.modules)))"
    res = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    modules = json.loads(res.stdout.strip().splitlines()[-1])
    return [m for m in modules if m.split(".")[0] in HEAVY]


def test_importing_the_command_line_imports_no_heavy_module() -> None:
    assert _loaded_after("import chronoception.cli") == []
    assert _loaded_after("import chronoception") == []


def test_every_commands_help_imports_no_heavy_module() -> None:
    argvs = [["--help"], *([name, "--help"] for name in COMMANDS)]
    code = (
        "import contextlib, io\n"
        "from chronoception.cli import main\n"
        f"for argv in {argvs!r}:\n"
        "    try:\n"
        "        with contextlib.redirect_stdout(io.StringIO()):\n"
        "            main(argv)\n"
        "    except SystemExit as stop:\n"
        "        assert stop.code == 0, (argv, stop.code)\n"
    )
    assert _loaded_after(code) == []


def test_configs_and_registries_import_no_heavy_module() -> None:
    """What the commands' help reads: the registries, TrainingConfig, the fit's settings."""
    code = (
        "from chronoception.learning.config import TrainingConfig\n"
        "from chronoception.learning import TIMERS\n"
        "from chronoception.worlds import WORLDS\n"
        "from chronoception.representation import REPRESENTATIONS\n"
        "from chronoception.engines.fit import FitSettings\n"
        "from chronoception.tasks import TaskConfig\n"
        "from chronoception.experiments.config import ReproduceConfig\n"
        "assert WORLDS.default_name(TrainingConfig, 'world') == 'ou'\n"
        "assert TIMERS.names() == ('gp', 'ideal', 'counting')\n"
    )
    assert _loaded_after(code) == []


def test_lazy_names_are_the_modules_own() -> None:
    """Every exported name of the lazy packages resolves, to the object of its module."""
    import chronoception.engines
    import chronoception.learning
    import chronoception.report
    import chronoception.tasks
    import chronoception.worlds
    from chronoception.learning.timers import GPTimerConfig
    from chronoception.worlds.synthetic import OUWorldConfig

    for package in (
        chronoception.engines,
        chronoception.learning,
        chronoception.report,
        chronoception.tasks,
        chronoception.worlds,
    ):
        for name in package.__all__:
            assert getattr(package, name) is not None, (package.__name__, name)
        assert set(package.__all__) <= set(dir(package))
        with pytest.raises(AttributeError, match="no attribute 'nothing'"):
            _ = package.nothing  # type: ignore[attr-defined]
    assert chronoception.learning.GPTimerConfig is GPTimerConfig
    assert chronoception.worlds.OUWorldConfig is OUWorldConfig


# ------------------------------------------------------------------ every option, bad values


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Valid inputs for every required argument, and a regular file to write under."""
    d = tmp_path_factory.mktemp("style")
    log, cal = d / "log.csv", d / "cal.json"
    for args in (
        ["simulate", "--duration", "20", "-w", "n_sensors=3", "--out", str(log)],
        ["calibrate", str(log), "--out", str(cal), "--kernel", "ou"],
    ):
        with pytest.raises(SystemExit) as stop:
            main(args)
        assert stop.value.code == 0
    behaviour = d / "mouse.csv"
    behaviour.write_text(
        "interval_s,p_long\n0.6,0.05\n1.05,0.2\n1.26,0.35\n1.38,0.45\n1.62,0.6\n1.74,0.7\n"
        "1.95,0.85\n2.4,0.95\n"
    )
    sweep = d / "sweep.toml"
    sweep.write_text("seeds = [0]\n[fixed]\nepisodes = 10\n")
    regular = d / "regular-file"
    regular.write_text("not a directory\n")
    return {
        "log": log,
        "calibration": cal,
        "behaviour": behaviour,
        "config": sweep,
        "file": regular,
    }


#: a valid value for every required parameter, by (command, parameter name)
REQUIRED = {
    ("simulate", "out"): "out.csv",
    ("calibrate", "log"): "log",
    ("calibrate", "out"): "out.json",
    ("estimate", "log"): "log",
    ("estimate", "calibration"): "calibration",
    ("sweep", "config"): "config",
    ("fit", "behaviour"): "behaviour",
    # any existing file passes the parse-time checks (its content is read after them)
    ("report", "results_json"): "file",
    ("evaluate-agent", "out"): "evaluation",
}


def _is_option(param: Any) -> bool:
    return any(opt.startswith("-") for opt in param.opts)


def _annotation(param: Any) -> Any:
    descriptor = getattr(param, "type_descriptor", None)
    return descriptor.annotation if descriptor is not None else None


def _valid(command: str, param: Any, files: dict[str, Path], tmp: Path) -> str:
    name = REQUIRED.get((command, param.name))
    assert name is not None, f"no valid value known for {command} {param.name}: add it to REQUIRED"
    return str(files[name]) if name in files else str(tmp / name)


def _bad_values(param: Any, files: dict[str, Path]) -> list[str]:
    """Values no option of this command line accepts, from the parameter's type."""
    kind = _annotation(param)
    if kind is int or kind is float:
        # every number here is a count, a duration, a seed or a rate: none is negative
        bad = ["abc", "-1"]
        if param.min is not None and param.min - 1 != -1:
            bad.append(str(param.min - 1))
        if kind is int:
            bad.append("1.5")
        else:
            bad += ["nan", "inf"]
        return bad
    if kind is Path:
        if param.name == "out":  # an output: under a regular file, it cannot be created
            return [str(files["file"] / "out")]
        return [str(files["file"].parent / "missing" / "input")]
    # strings: names, choices, lists, KEY=VALUE, specs, addresses - never this
    return ["nosuch"]


def _cases(files: dict[str, Path], tmp: Path) -> Iterator[tuple[list[str], str, str]]:
    """(argv, the option, the bad value) for every parameter of every command."""
    for command, cmd in COMMANDS.items():
        params = [p for p in cmd.params if p.name != "help" and not getattr(p, "is_flag", False)]
        for param in params:
            others: list[str] = []
            for other in params:
                if other is param or not other.required:
                    continue
                value = _valid(command, other, files, tmp)
                others += [other.opts[0], value] if _is_option(other) else [value]
            flag = param.opts[0] if _is_option(param) else param.name.upper()
            for bad in _bad_values(param, files):
                given = [param.opts[0], bad] if _is_option(param) else [bad]
                yield [command, *given, *others], flag, bad


class Accepted(BaseException):
    """The command accepted the bad value and started working (not an ``Exception``, so
    that ``main`` cannot turn it into an error line)."""


def _alarm(signum: int, frame: FrameType | None) -> None:
    raise Accepted


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(60)
    try:
        main(argv)
        code = 0
    except SystemExit as stop:
        code = int(stop.code or 0)
    except Accepted:
        code = -1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, capsys.readouterr().err


def test_every_option_refuses_a_bad_value_in_one_line(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    checked, failures = 0, []
    for argv, flag, bad in _cases(files, tmp_path):
        code, err = _run(argv, capsys)
        lines = err.strip().splitlines()
        one_line = len(lines) == 1 and lines[0].startswith("chronoception: error: ")
        named = one_line and (flag.lower() in err.lower() or bad in err)
        if code != 2 or not named:
            failures.append(f"{' '.join(argv)} -> exit {code}: {err.strip()[:300]!r}")
        checked += 1
    assert checked > 100  # the walk found every command's options
    assert not failures, "\n".join(failures)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no output left behind


def test_usage_errors_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    cases = [["nosuch"], *([name, "--no-such-option"] for name in COMMANDS)]
    cases += [[name] for name, cmd in COMMANDS.items() if any(p.required for p in cmd.params)]
    for argv in cases:
        code, err = _run(argv, capsys)
        assert code == 2, (argv, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("chronoception: error: "), (argv, err)


def test_no_command_prints_the_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main([])
    assert stop.value.code == 2
    out = capsys.readouterr().out
    assert "Usage: chronoception" in out and all(name in out for name in COMMANDS)

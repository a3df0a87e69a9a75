"""The independent robot simulator of examples/independent_simulator: it imports nothing
of chronoception (so that it tests the library from outside), and it runs."""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np

FOLDER = Path(__file__).resolve().parents[1] / "examples" / "independent_simulator"


def _load_sim() -> ModuleType:
    spec = importlib.util.spec_from_file_location("independent_sim", FOLDER / "sim.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_simulator_imports_nothing_of_chronoception() -> None:
    tree = ast.parse((FOLDER / "sim.py").read_text())
    names = {
        a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
    }
    names |= {
        (n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
    }
    assert names <= {"__future__", "math", "numpy", "os", "sys", "time"}, names


def test_the_simulator_runs_and_is_seeded() -> None:
    sim = _load_sim()
    a = sim.simulate(5, 3.0)
    b = sim.simulate(5, 3.0)
    n = a["t"].size
    assert n == 61 and np.allclose(np.diff(a["t"]), 1.0 / sim.SCAN_HZ)
    assert a["ranges"].shape == (n, sim.N_BEAMS) and a["commands"].shape == (n, 2)
    assert np.nanmax(a["ranges"]) <= sim.RANGE_MAX + 0.1 and np.nanmin(a["ranges"]) > 0
    assert float(np.hypot(*np.diff(a["pose"][[0, -1], :2], axis=0)[0])) > 0.5  # it moves
    for key in ("t", "ranges", "commands", "pose"):
        np.testing.assert_array_equal(a[key], b[key])

"""``chronoception bench``: speed measured side by side with peers in the same run.

One section per stage, each a module here with ``run(quick) -> dict`` (its keys of
``bench.json``) and ``format_lines(results) -> list[str]`` (its lines of the table):

* ``perception`` - likelihood of the paper's case, the whole estimate, long series and
  calibration, beside celerite2, dense scipy Cholesky and scikit-learn
  (``likelihood_paper_case``, ``estimate``, ``long_series``, ``calibration``);
* ``learning`` - training throughput, batched vs the one-agent loop (``training``), and
  GP-timer beside ideal-timer training, K = 100 and 1000, OU and robot world
  (``gp_training``);
* ``worlds`` - 60 s of the simulated robot (``robot_simulation``);
* ``engines`` - sweep throughput, local vs Dask (``sweep``);
* ``cli`` - ``--help`` in fresh processes beside ``python -c pass`` (``cli``);

and two that take minutes, run only when named (``--section fit``, ``--section
reproduce``, :data:`OPT_IN`):

* ``fit`` - ``fit`` on the mice with the default grid (``fit_mice``);
* ``reproduce`` - the full ``reproduce`` runs, OU and robot world (``reproduce_runs``).

The benchmarks sit in one package, beside the stages rather than in them: they depend on
every stage and on peers (celerite2, scikit-learn) that no stage does, and one package
gives one entry point and one table. Run ``chronoception bench [--section NAME ...]
[--quick]``; the JSON keeps every key the README's table reads (``docs/bench.json``).
"""

from __future__ import annotations

import importlib
import platform
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["ALL_SECTIONS", "OPT_IN", "SECTIONS", "format_table", "run_benchmarks"]

#: the sections a plain ``bench`` runs, in the order they run and print
SECTIONS: tuple[str, ...] = ("perception", "learning", "worlds", "engines", "cli")
#: sections that take minutes: run only when named
OPT_IN: tuple[str, ...] = ("fit", "reproduce")
#: every section
ALL_SECTIONS: tuple[str, ...] = SECTIONS + OPT_IN


def _section(name: str) -> Any:
    if name not in ALL_SECTIONS:
        raise ValueError(f"unknown bench section {name!r}; choose from {', '.join(ALL_SECTIONS)}")
    return importlib.import_module(f"{__name__}.{name}")


def run_benchmarks(quick: bool = False, sections: Sequence[str] = SECTIONS) -> dict[str, Any]:
    """Run the ``sections`` (every one by default); returns a JSON-ready dict.

    Everything runs on one BLAS thread (ours and the peers alike): the peers' small
    Cholesky factorisations and L-BFGS-B steps only slow down with more (measured here).
    """
    from threadpoolctl import threadpool_limits

    modules = {name: _section(name) for name in sections}
    results: dict[str, Any] = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor(),
            "numpy": np.__version__,
        },
        "quick": quick,
        "sections": list(modules),
    }
    with threadpool_limits(limits=1, user_api="blas"):
        for module in modules.values():
            results.update(module.run(quick))
    return results


def format_table(results: dict[str, Any]) -> str:
    """A human-readable summary of :func:`run_benchmarks` output (the sections it holds)."""
    lines: list[str] = []
    for name in results.get("sections", SECTIONS):
        module = _section(name)
        if all(key in results for key in module.KEYS):
            lines.extend(module.format_lines(results))
    return "\n".join(lines)

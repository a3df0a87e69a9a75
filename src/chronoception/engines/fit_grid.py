"""The grid ``chronoception fit`` trains: its settings (:class:`FitSettings`, the defaults
of ``chronoception fit``), the trained cells (M, N, beta, boundary) and the simulated
choice counts of every cell at the animal's intervals (:func:`simulate_grid`; the method:
:mod:`chronoception.engines.fit`, step 1).

The trainer and the probes (numba, the perception stack) are imported by the functions
that run them, so that importing :class:`FitSettings` stays light.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from chronoception.engines.options import resolve, training_config
from chronoception.executor import map_unordered
from chronoception.registry import config_fields
from chronoception.tasks.interval_timing import Action, TaskConfig

from ..arrays import Int64Array

__all__ = [
    "BOUNDARIES",
    "FIT_OPTIONS",
    "NUMERIC",
    "PARAMETERS",
    "Cell",
    "FitSettings",
    "Point",
    "SimulatedGrid",
    "simulate_grid",
]


PARAMETERS: tuple[str, ...] = ("sensors", "frames", "beta", "boundary", "lapse")
"""The fitted parameters, in grid order: one category (boundary), the rest numbers."""
NUMERIC: tuple[str, ...] = ("sensors", "frames", "beta", "lapse")
FIT_OPTIONS: dict[str, str] = {
    "sensors": "world_n_sensors",
    "frames": "timer_n_frames",
    "beta": "representation_width",
    "boundary": "boundary_interval",
}
"""The option (``engines.options``) each trained parameter sets; lapse is applied to the
simulated counts."""
BOUNDARIES: tuple[str, ...] = next(
    f.choices for f in config_fields(TaskConfig) if f.name == "boundary_interval"
)
"""How the interval at the category boundary (1.5 s) may be rewarded in training
(``TaskConfig.boundary_interval``)."""

Cell = tuple[int, int, float, str]
"""One trained cell: (sensors M, frames N, beta, boundary)."""
Point = tuple[int, int, float, str, float]
"""One point of the fitted grid: a trained cell and a lapse rate."""


@dataclass(frozen=True)
class FitSettings:
    """The grid and the simulation budget of a fit."""

    sensors: tuple[int, ...] = (3, 5, 8, 15)
    """Candidate M (sensors / beams)."""
    frames: tuple[int, ...] = (20, 40, 60)
    """Candidate N (frames per estimate; at 20 Hz an interval of x s has 20 x + 1, so
    N = 60 uses every frame of any interval up to 2.95 s)."""
    beta: tuple[float, ...] = (0.2, 0.8)
    """Candidate microstimulus widths."""
    boundary: tuple[str, ...] = ("both", "short", "long")
    """Candidate treatments of the boundary interval in training (``boundary_interval``:
    ``"both"`` rewards either answer at 1.5 s, ``"short"`` / ``"long"`` only that one)."""
    lapse: tuple[float, ...] = (0.0, 0.05, 0.1, 0.15, 0.2)
    """Candidate lapse rates: the share of probe choices made at random (applied to the
    simulated counts, no extra simulation)."""
    episodes: int = 1500
    """Training episodes per agent (epsilon < 0.01 from about episode 1500 on)."""
    agents: int = 8
    """Agents K per grid cell."""
    probe_trials: int = 250
    """Probe trials per agent and interval (K x probe_trials >= 2000 by default)."""
    seed: int = 0
    """Run seed of every cell."""
    bootstrap: int = 300
    """Bootstrap replicates."""
    base: dict[str, Any] = field(default_factory=dict)
    """Other options (engines.options), e.g. ``{"world_noise": 0.3}``."""

    def __post_init__(self) -> None:
        for name in PARAMETERS:
            values = getattr(self, name)
            if not values or len(set(values)) != len(values):
                raise ValueError(f"{name}: need distinct candidate values, got {values}")
        for rate in self.lapse:
            if not 0.0 <= rate < 1.0:
                raise ValueError(f"lapse: rates must be in [0, 1), got {rate}")
        for value in self.boundary:
            if value not in BOUNDARIES:
                raise ValueError(
                    f"boundary: unknown value {value!r}; choose from {', '.join(BOUNDARIES)}"
                )
        if self.episodes < 2 or self.agents < 1 or self.probe_trials < 1 or self.bootstrap < 0:
            raise ValueError("episodes >= 2, agents >= 1, probe_trials >= 1, bootstrap >= 0")
        for name in self.base:
            if name in (*FIT_OPTIONS.values(), "episodes", "agents", "timer", "representation"):
                raise ValueError(f"option {name!r} is set by the fit itself")
        for cell in self.cells:
            training_config(self.options(*cell), self.seed)  # every cell must be a valid run

    def options(
        self, sensors: int, frames: int, beta: float, boundary: str | None = None
    ) -> dict[str, Any]:
        """The resolved options of one grid cell (``boundary`` None: the task's default)."""
        return _fit_options(
            self.base, sensors, frames, beta, boundary, episodes=self.episodes, agents=self.agents
        )

    @property
    def cells(self) -> list[Cell]:
        """Grid cells (M, N, beta, boundary) in grid order."""
        return [
            (int(m), int(n), float(b), str(d))
            for m, n, b, d in itertools.product(self.sensors, self.frames, self.beta, self.boundary)
        ]

    @property
    def grid(self) -> list[Point]:
        """Fitted points (M, N, beta, boundary, lapse): every cell with every lapse rate."""
        return [(*cell, float(rate)) for cell in self.cells for rate in self.lapse]


def _fit_options(
    base: dict[str, Any],
    sensors: int,
    frames: int,
    beta: float,
    boundary: str | None,
    *,
    episodes: int,
    agents: int,
) -> dict[str, Any]:
    """Resolved options of GP-perceiving microstimulus agents with these parameters."""
    fitted = {"sensors": int(sensors), "frames": int(frames), "beta": float(beta)}
    if boundary is not None:
        fitted["boundary"] = str(boundary)  # type: ignore[assignment]
    return resolve(
        {
            **base,
            **{FIT_OPTIONS[name]: value for name, value in fitted.items()},
            "episodes": episodes,
            "agents": agents,
            "timer": "gp",
            "representation": "microstimuli",
        }
    )


@dataclass(frozen=True)
class _Task:
    """One worker's share of the grid: every trained cell of one M (they train in one
    batch, sharing the agents' worlds and calibrations) and the probes of every N."""

    cells: tuple[Cell, ...]
    options: tuple[dict[str, Any], ...]
    """Resolved options of each cell."""
    probes: tuple[dict[str, Any], ...]
    """Resolved options of one cell per probed (M, N): the probes' runs."""
    seed: int
    intervals_s: tuple[float, ...]
    probe_trials: int


def _run_task(task: _Task) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """The final weights of every cell [K, A, D] and the probe perceptions of every probed
    (M, N) [K, I, probe_trials] of ``task``."""
    from chronoception.learning.batched import train_batched_many
    from chronoception.learning.probe import probe_perceived_intervals_many

    configs = [training_config(o, task.seed) for o in task.options]
    weights = [r.weights for r in train_batched_many(configs)]
    probes = [training_config(o, task.seed) for o in task.probes]
    perceived = probe_perceived_intervals_many(
        probes, np.array(task.intervals_s), task.probe_trials
    )
    return weights, perceived


@dataclass(frozen=True)
class SimulatedGrid:
    """What :func:`simulate_grid` simulated: the counts of every cell and the measured
    precision of perception of every (M, N)."""

    n_long: Int64Array
    """Long choices per cell, agent and interval [cells, K, I]."""
    n_choice: Int64Array
    """Choices (Short or Long) per cell, agent and interval [cells, K, I]."""
    perceptual_weber: dict[tuple[int, int], float]
    """(M, N) -> Weber fraction of the agents' probe perceptions
    (:func:`~chronoception.analysis.identifiable.weber_fraction`)."""


def simulate_grid(
    settings: FitSettings,
    intervals_s: Sequence[float],
    *,
    engine: str = "local",
    workers: int = 2,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SimulatedGrid:
    """Train every cell and probe every (M, N) at ``intervals_s`` (module docstring,
    step 1); results do not depend on ``engine`` or ``workers``."""
    from chronoception.analysis.identifiable import weber_fraction
    from chronoception.learning.probe import probe_choices

    cells = settings.cells
    pairs = sorted({(c[0], c[1]) for c in cells})
    x = tuple(float(v) for v in intervals_s)
    # One task per M, the largest first: its cells train in one batch, the agents of one
    # index sharing one world and calibration in every cell (what each cell would build
    # for itself: the same seed, world and recipe), and its probes serve every beta and
    # boundary (perception depends on (M, N) only).
    tasks = []
    for m in sorted({c[0] for c in cells}, reverse=True):
        mine = tuple(c for c in cells if c[0] == m)
        probed = [p for p in pairs if p[0] == m]
        tasks.append(
            _Task(
                cells=mine,
                options=tuple(settings.options(*c) for c in mine),
                probes=tuple(
                    settings.options(mm, n, settings.beta[0], settings.boundary[0])
                    for mm, n in probed
                ),
                seed=settings.seed,
                intervals_s=x,
                probe_trials=settings.probe_trials,
            )
        )
    trained: dict[Cell, NDArray[np.float64]] = {}
    perceived: dict[tuple[int, int], NDArray[np.float64]] = {}
    if progress is not None:
        progress(0, len(tasks))
    done = 0
    for index, (weights, probes) in map_unordered(
        _run_task, tasks, engine=engine, workers=workers, scheduler=scheduler
    ):
        task = tasks[index]
        trained.update(zip(task.cells, weights, strict=True))
        m = task.cells[0][0]
        perceived.update(zip([p for p in pairs if p[0] == m], probes, strict=True))
        done += 1
        if progress is not None:
            progress(done, len(tasks))
    n_long = np.empty((len(cells), settings.agents, len(x)), dtype=np.int64)
    n_choice = np.empty_like(n_long)
    for c, cell in enumerate(cells):
        config = training_config(settings.options(*cell), settings.seed)
        choice = probe_choices(config, trained[cell], perceived[cell[:2]])
        n_long[c] = np.sum(choice == Action.LONG, axis=-1)
        n_choice[c] = np.sum((choice == Action.LONG) | (choice == Action.SHORT), axis=-1)
    weber = {pair: weber_fraction(tau, x) for pair, tau in perceived.items()}
    return SimulatedGrid(n_long, n_choice, weber)

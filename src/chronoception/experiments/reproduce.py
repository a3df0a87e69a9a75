"""``reproduce``: every result of the paper, regenerated from scratch, in one report.

Stages (each with its own progress bar):

1. hyperparameter recovery (:mod:`.hyperparameters`, OU model: the paper's table is
   simulated);
2. elapsed-time estimation (:mod:`.time_estimation`) in the chosen world, and in the
   other world side by side (full runs);
3. training (:mod:`.runs`): the main run (Microstimuli, GP perception) behind results
   3-6, the comparisons, and (OU full runs) a robot-world run side by side. It starts
   as soon as the learning robot's calibration is made, its worker processes training
   while this process runs stages 1 and 2 (every stage has its own random stream, so
   the order changes no number). If stage 1 or 2 fails (or is interrupted), training is
   stopped, its worker processes killed, before the error reaches the caller;
4. analyses (:mod:`.learning_curve`, :mod:`.incorrect_intervals`, :mod:`.psychometric`,
   :mod:`.td_error`, :mod:`.comparisons`): data only, the results.json fields. The page
   and its figures are :mod:`chronoception.report`'s, made from the very text of
   results.json, so ``chronoception report results.json`` rebuilds them byte for byte.

``results.json`` is identical bit for bit for the same seed and options, except
``run_time_s``, ``stage_times_s`` and ``software``.
"""

from __future__ import annotations

import json
import platform
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, wait
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import Progress

from .. import __version__
from ..io import atomic_write_text, json_ready
from ..learning import TrainingResult
from ..perception import Calibration
from ..progress import progress_bar
from ..report import note_fields, write_report
from .comparisons import run_comparisons
from .config import ReproduceConfig, stage_rng
from .exploration import measured_results
from .hyperparameters import run_hyperparameter_recovery
from .incorrect_intervals import run_incorrect_intervals
from .learning_curve import run_learning_curve
from .psychometric import psychometric_summary
from .runs import TrainingJob, plan_runs, run_all, subset_agents
from .td_error import run_td_error
from .time_estimation import RECIPES, calibrate_robot, run_time_estimation, task_robot_world

__all__ = ["REQUIRED_KEYS", "reproduce", "software_versions"]

#: top-level keys of results.json documented in the README
REQUIRED_KEYS = (
    "hyperparameters",
    "time_estimation",
    "learning",
    "incorrect_intervals",
    "psychometric",
    "td_error",
)

#: how long (seconds) a failed ``reproduce`` waits for the stopped training to end
_STOP_WAIT_S = 30.0


def software_versions() -> dict[str, str]:
    """Versions of Python and of the libraries the results depend on."""
    import importlib.metadata as md

    out = {"chronoception": __version__, "python": platform.python_version()}
    for name in ("numpy", "scipy", "numba", "matplotlib", "gymnasium", "mujoco", "joblib"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "not installed"
    out["platform"] = platform.platform()
    return out


class _Stages:
    """One rich progress bar per stage, and the time each stage took."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress
        self.times: dict[str, float] = {}

    def begin(self, name: str, total: float) -> tuple[Callable[[float], None], Callable[[], None]]:
        """Start stage ``name``: its ``advance`` and the ``done`` that ends it."""
        task = self.progress.add_task(name, total=total)
        start = time.perf_counter()

        def advance(n: float = 1) -> None:
            self.progress.advance(task, n)

        def done() -> None:
            self.progress.update(task, completed=total)
            self.times[name] = time.perf_counter() - start

        return advance, done

    @contextmanager
    def stage(self, name: str, total: float) -> Iterator[Callable[[float], None]]:
        advance, done = self.begin(name, total)
        yield advance
        done()


def reproduce(
    cfg: ReproduceConfig, out_dir: Path, console: Console | None = None
) -> dict[str, Any]:
    """Run every stage, write ``report.html``, ``results.json`` and the PNG figures.

    Training (stage 3) runs on worker processes in the background while this process
    runs stages 1 and 2. If one of those raises (or is interrupted), training is stopped
    first: its worker processes are killed (the ``stop`` of
    :func:`~chronoception.executor.map_unordered`) and its thread ends, within seconds;
    then the exception is raised unchanged, and nothing of ``reproduce`` is left running.

    Parameters
    ----------
    cfg
        The options (seed, world, quick or full run, workers ``n_jobs``, ...).
    out_dir
        Directory for the report, results.json and figures (made if missing).
    console
        Where the progress bars go (default: standard error).

    Returns
    -------
    dict
        The results, as written to ``results.json``.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"--out {out_dir} exists and is not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    console = console or Console(stderr=True)
    # the robot's calibrations: for agents that share one, and for the robot side run
    robot_needed = RECIPES[cfg.world].shared_calibration or cfg.robot_agents > 0
    other_world = None if cfg.quick else next(w for w in RECIPES if w != cfg.world)
    # the keys in their order (filled as the stages end)
    results: dict[str, Any] = {"config": cfg.to_dict(), "hyperparameters": None}
    background = ThreadPoolExecutor(max_workers=1)
    with progress_bar("{task.description:<28}", console=console) as bar:
        stages = _Stages(bar)
        task_cal, robot_cal = _robot_calibrations(cfg, stages, robot_needed, other_world)
        jobs = plan_runs(cfg, task_cal[0] if task_cal else None)
        total = sum(j.config.n_episodes * j.config.n_agents for j in jobs)
        # training's worker processes run while this process runs stages 1 and 2
        advance_training, training_done = stages.begin("3-6 training (all runs)", total)
        stop = threading.Event()
        training = background.submit(run_all, jobs, cfg.n_jobs, advance_training, stop)
        try:
            _perception_stages(cfg, stages, results, robot_cal, other_world)
            if task_cal is not None:
                results["task_robot_calibration"] = task_cal[1]
            runs = training.result()
            training_done()
        except BaseException:
            # otherwise training goes on for minutes after the error, and the process
            # cannot exit before it ends; a failed training has ended already
            stop.set()
            wait([training], timeout=_STOP_WAIT_S)
            raise
        finally:
            background.shutdown(wait=False, cancel_futures=True)
        with stages.stage("analysis and report", 2) as advance:
            _analyse_runs(cfg, runs, jobs, results)
            results = json_ready(results)
            results.update(note_fields(results))
            advance(1)
            results["software"] = software_versions()
            results["stage_times_s"] = dict(stages.times)
            results["run_time_s"] = time.perf_counter() - start
            text = json.dumps(results, indent=1, allow_nan=False) + "\n"
            # the page from the very text written: what `chronoception report` rebuilds
            write_report(json.loads(text), out_dir)
            atomic_write_text(out_dir / "results.json", text)
            advance(1)
    return results


#: a robot calibration and its summary (:func:`.time_estimation.calibrate_robot`)
_RobotCalibration = tuple[Calibration, dict[str, Any]]


def _robot_calibrations(
    cfg: ReproduceConfig, stages: _Stages, robot_needed: bool, other_world: str | None
) -> tuple[_RobotCalibration | None, _RobotCalibration | None]:
    """The learning robot's calibration (with its summary; None if no agent needs it) and
    the wandering robot's (None if no stage reads it), both in the stage "robot calibration"."""
    robot_cal = task_cal = None
    if robot_needed or other_world == "robot":
        with stages.stage("robot calibration", 2) as advance:
            # the learning robot's first: training waits for it alone
            if robot_needed:
                task_cal = calibrate_robot(
                    cfg, stage_rng(cfg.seed, "task_robot_calibration"), task_robot_world(cfg)
                )
            advance(1)
            robot_cal = calibrate_robot(cfg, stage_rng(cfg.seed, "robot_calibration"))
            advance(1)
    return task_cal, robot_cal


def _perception_stages(
    cfg: ReproduceConfig,
    stages: _Stages,
    results: dict[str, Any],
    robot_cal: _RobotCalibration | None,
    other_world: str | None,
) -> None:
    """Stages 1 (hyperparameter recovery) and 2 (time estimation, on ``cfg.world`` and
    ``other_world``), into ``results``."""
    with stages.stage("1 hyperparameters", 1) as advance:
        results["hyperparameters"] = run_hyperparameter_recovery(
            cfg, stage_rng(cfg.seed, "hyperparameters")
        )
        advance(1)
    n_int = len(cfg.time_intervals_s)
    with stages.stage(
        f"2 time estimation ({cfg.world})", n_int * (1 + (cfg.world == "robot"))
    ) as advance:
        te = run_time_estimation(
            cfg,
            cfg.world,
            stage_rng(cfg.seed, f"time_estimation_{cfg.world}"),
            robot_cal,
            advance,
        )
    if other_world is not None:
        with stages.stage(
            f"2 time estimation ({other_world})", n_int * (1 + (other_world == "robot"))
        ) as advance:
            te["other_world"] = run_time_estimation(
                cfg,
                other_world,
                stage_rng(cfg.seed, f"time_estimation_{other_world}"),
                robot_cal,
                advance,
            )
    results["time_estimation"] = te


def _analyse_runs(
    cfg: ReproduceConfig,
    runs: dict[str, TrainingResult],
    jobs: Sequence[TrainingJob],
    results: dict[str, Any],
) -> None:
    """Stages 3-6 from the training runs (learning curve, incorrect intervals,
    psychometric curve, TD error, the representations compared), into ``results``."""
    main = runs["main"]
    boundary_s = jobs[0].config.task.boundary_s
    results["learning"] = run_learning_curve(main, cfg.first_episode)
    results["incorrect_intervals"] = run_incorrect_intervals(main)
    psy = psychometric_summary(main, cfg.first_episode)
    psy["world"] = cfg.world
    psy["n_agents"] = main.n_agents
    if "robot" in runs:  # the robot side run beside the OU agents
        other = psychometric_summary(runs["robot"], cfg.first_episode)
        other["world"] = "robot"
        other["n_agents"] = runs["robot"].n_agents
        psy["other_world"] = other
    results["psychometric"] = psy
    results["td_error"] = run_td_error(main, cfg.td_stages, step_s=jobs[0].config.task.step_s)
    k = cfg.comparison_agents
    descriptions = {j.name: j.description for j in jobs}
    variants = {
        "microstimuli_gp": (descriptions["main"], subset_agents(main, k)),
        "csc_gp": (descriptions["csc"], runs["csc"]),
        "presence_gp": (descriptions["presence"], runs["presence"]),
        "microstimuli_ideal_clock": (descriptions["ideal"], runs["ideal"]),
    }
    results["comparisons"] = run_comparisons(variants, cfg.first_episode, boundary_s)
    results["exploration"] = measured_results()

"""The options a sweep or a fit may set, and the training run they describe.

Every ``chronoception train`` option (dashes as underscores) plus the parameters of
perception, world, representation, learner and task that the train command leaves at
their defaults. :func:`resolve` checks a partial assignment and fills in the defaults;
:func:`training_config` turns a resolved assignment and a seed into a
:class:`~chronoception.learning.TrainingConfig` (raising ``ValueError`` for values the
library refuses, e.g. ``frames = 2``).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any

from chronoception.learning.config import AgentConfig, TrainingConfig
from chronoception.learning.timers import CountingTiming, GPTiming, IdealTiming, TimingConfig
from chronoception.representation import (
    CompleteSerialCompound,
    Microstimuli,
    Presence,
    StimulusRepresentation,
)
from chronoception.tasks.interval_timing import TaskConfig
from chronoception.tasks.world_config import SyntheticWorld

__all__ = ["OPTIONS", "Option", "describe_options", "resolve", "training_config"]

Value = int | float | str | bool


@dataclass(frozen=True)
class Option:
    """One settable parameter: its type, default, allowed choices and meaning."""

    kind: type
    default: Value | None
    help: str
    choices: tuple[str, ...] = ()
    nullable: bool = False


OPTIONS: dict[str, Option] = {
    # the `chronoception train` options
    "episodes": Option(int, 7000, "episodes per agent (train --episodes)"),
    "agents": Option(int, 1, "independent agents K per cell (train --agents)"),
    "representation": Option(
        str, "microstimuli", "stimulus representation", ("microstimuli", "csc", "presence")
    ),
    "timer": Option(str, "gp", "how the interval is perceived", ("gp", "ideal", "counting")),
    "world": Option(str, "ou", "world behind the frames (synthetic OU)", ("ou",)),
    "td_errors": Option(bool, False, "record TD errors (not summarised; off by default)"),
    # perception (GP timer) and world
    "sensors": Option(int, 15, "M: sensors (beams) the world provides and GP perception uses"),
    "frames": Option(int, 60, "N: frames per elapsed-time estimate (GP timer)"),
    "calibration": Option(str, "fit", "GP timer calibration", ("fit", "known")),
    "calibration_s": Option(float, 30.0, "seconds of world recorded for calibration"),
    "tick_cv": Option(float, 0.0, "pacemaker noise of the counting timer"),
    "rate_hz": Option(float, 20.0, "world scan rate [Hz]"),
    "world_rate": Option(float, 0.65, "OU rate lambda of the world [1/s]"),
    "world_noise": Option(float, 0.2, "observation noise sigma of the world"),
    # representation
    "beta": Option(float, 0.1, "microstimulus width beta"),
    "xi": Option(float, 0.9, "microstimulus trace decay xi (per task step)"),
    "microstimuli": Option(int, 6, "microstimuli m per event"),
    "taps": Option(int, 16, "taps per event of the CSC representation"),
    # learner
    "alpha": Option(float, 0.2, "learning rate"),
    "gamma": Option(float, 0.1, "discount rate"),
    "eta": Option(float, 0.95, "trace decay eta"),
    "epsilon_start": Option(float, 0.3, "initial exploration rate"),
    "epsilon_decay": Option(float, 0.9995, "per-step epsilon decay"),
    "watkins": Option(bool, False, "Watkins trace cutting"),
    # task
    "boundary_interval": Option(
        str, "both", "category of the 1.5 s interval", ("both", "long", "short")
    ),
    "max_init_wait_steps": Option(int, 3, "idling limit in Init (null: none)", nullable=True),
    "response_window_steps": Option(int, 1, "steps to choose after the second tone"),
    # summary
    "first_episode": Option(
        int,
        None,
        "summaries use episodes from this one on (default min(1000, episodes-1))",
        nullable=True,
    ),
}


def describe_options() -> str:
    """One line per option: name, type, default, meaning (for docs and error messages)."""
    lines = []
    for name, opt in OPTIONS.items():
        kind = "|".join(opt.choices) if opt.choices else opt.kind.__name__
        lines.append(f"{name} ({kind}, default {opt.default!r}): {opt.help}")
    return "\n".join(lines)


def _unknown(name: str) -> ValueError:
    close = difflib.get_close_matches(name, list(OPTIONS), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ValueError(f"unknown option {name!r}{hint}; known: {', '.join(OPTIONS)}")


def check_value(name: str, value: Any) -> Value | None:
    """``value`` as option ``name``'s type, or ``ValueError`` naming both."""
    if name not in OPTIONS:
        raise _unknown(name)
    opt = OPTIONS[name]
    if value is None:
        if opt.nullable:
            return None
        raise ValueError(f"option {name!r} cannot be null")
    if opt.kind is bool:
        if isinstance(value, bool):
            return value
        raise ValueError(f"option {name!r} must be true or false, got {value!r}")
    if opt.kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ValueError(f"option {name!r} must be an integer, got {value!r}")
    if opt.kind is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            number = float(value)
            if math.isfinite(number):
                return number
        raise ValueError(f"option {name!r} must be a finite number, got {value!r}")
    if not isinstance(value, str):
        raise ValueError(f"option {name!r} must be a string, got {value!r}")
    key = value.strip().lower()
    if opt.choices and key not in opt.choices:
        raise ValueError(
            f"option {name!r}: unknown value {value!r}; choose one of: {', '.join(opt.choices)}"
        )
    return key


def resolve(assignment: dict[str, Any]) -> dict[str, Value | None]:
    """Every option, from ``assignment`` (checked) or its default, in ``OPTIONS`` order."""
    out: dict[str, Value | None] = {}
    for name in assignment:
        if name not in OPTIONS:
            raise _unknown(name)
    for name, opt in OPTIONS.items():
        out[name] = check_value(name, assignment[name]) if name in assignment else opt.default
    return out


def _representation(o: dict[str, Any]) -> StimulusRepresentation:
    if o["representation"] == "microstimuli":
        return Microstimuli(n_microstimuli=o["microstimuli"], width=o["beta"], decay=o["xi"])
    if o["representation"] == "csc":
        return CompleteSerialCompound(n_taps=o["taps"])
    return Presence()


def _timing(o: dict[str, Any]) -> TimingConfig:
    if o["timer"] == "gp":
        return GPTiming(
            n_frames=o["frames"], calibration=o["calibration"], calibration_s=o["calibration_s"]
        )
    if o["timer"] == "counting":
        if not o["tick_cv"] >= 0.0:
            raise ValueError(f"tick_cv must be >= 0, got {o['tick_cv']}")
        return CountingTiming(tick_cv=o["tick_cv"])
    return IdealTiming()


def training_config(options: dict[str, Any], seed: int) -> TrainingConfig:
    """The training run of resolved ``options`` (see :func:`resolve`) with run seed ``seed``."""
    o = options
    return TrainingConfig(
        n_episodes=o["episodes"],
        n_agents=o["agents"],
        seed=seed,
        representation=_representation(o),
        timing=_timing(o),
        world=SyntheticWorld(
            rate=o["world_rate"],
            noise=o["world_noise"],
            n_sensors=o["sensors"],
            rate_hz=o["rate_hz"],
        ),
        task=TaskConfig(
            boundary_interval=o["boundary_interval"],
            max_init_wait_steps=o["max_init_wait_steps"],
            response_window_steps=o["response_window_steps"],
        ),
        agent=AgentConfig(
            gamma=o["gamma"],
            eta=o["eta"],
            alpha=o["alpha"],
            epsilon_start=o["epsilon_start"],
            epsilon_decay=o["epsilon_decay"],
            watkins=o["watkins"],
        ),
        record_td_errors=o["td_errors"],
    )


def first_episode(options: dict[str, Any]) -> int:
    """The first episode the summaries use."""
    n = int(options["episodes"])
    chosen = options["first_episode"]
    first = min(1000, n - 1) if chosen is None else int(chosen)
    if not 0 <= first < n:
        raise ValueError(f"first_episode must be in [0, episodes), got {first} (episodes {n})")
    return first

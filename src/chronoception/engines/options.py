"""The options a sweep or a fit may set, and the training run they describe.

Every option is read from the library itself - its type, default and help from a config
dataclass field, its choices from a registry - so nothing here restates a default:

* ``episodes``, ``agents`` (``TrainingConfig.n_episodes`` / ``n_agents``), ``td_errors``
  (``record_td_errors``; off in sweeps, which do not summarise TD errors, so rows stay
  small) and ``first_episode`` (the summaries' first episode);
* ``representation``, ``timer``, ``world``: a name of ``REPRESENTATIONS``, ``TIMERS``,
  ``WORLDS`` (default: ``TrainingConfig``'s);
* the chosen components' own fields, prefixed by the kind: ``representation_width``,
  ``timer_n_frames``, ``world_n_sensors``, ... and ``world_sensor_step`` (read every k-th
  sensor of any world), so a world, timer or representation registered by user code has
  its options here too;
* every field of ``AgentConfig`` (``alpha``, ``gamma``, ...) and ``TaskConfig``
  (``boundary_interval``, ``step_s``, ...), by its own name.

:func:`resolve` checks a partial assignment and fills in the defaults (a prefixed option
must belong to the chosen component); :func:`training_config` turns a resolved assignment
and a seed into a :class:`~chronoception.learning.TrainingConfig` (raising ``ValueError``
for values the library refuses, e.g. ``timer_n_frames = 2``).
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from typing import Any

from chronoception.learning.config import AgentConfig, TrainingConfig
from chronoception.learning.timer_base import TIMERS
from chronoception.registry import ConfigField, Registry, config_fields, make_config
from chronoception.representation import REPRESENTATIONS
from chronoception.tasks.interval_timing import TaskConfig
from chronoception.worlds import WORLDS, make_world_config, world_fields

__all__ = [
    "KINDS",
    "Option",
    "check_value",
    "component_options",
    "describe_options",
    "first_episode",
    "known_options",
    "resolve",
    "training_config",
]

Value = bool | int | float | str | list[Any] | None
Option = ConfigField
"""One settable option: its type, default, allowed choices and meaning."""

#: The kinds of component a run chooses by name, and their registries.
KINDS: dict[str, Registry[Any]] = {
    "representation": REPRESENTATIONS,
    "timer": TIMERS,
    "world": WORLDS,
}


def _field(cls: type, name: str) -> ConfigField:
    return next(f for f in config_fields(cls) if f.name == name)


def _run_options() -> dict[str, Option]:
    """episodes, agents, the three choices and td_errors (the ``train`` command's options)."""
    defaults = TrainingConfig()
    out = {
        "episodes": dataclasses.replace(_field(TrainingConfig, "n_episodes"), name="episodes"),
        "agents": dataclasses.replace(_field(TrainingConfig, "n_agents"), name="agents"),
    }
    for kind, registry in KINDS.items():
        out[kind] = Option(
            kind,
            str,
            registry.name_of(getattr(defaults, kind)),
            f"{kind} (a name of {kind.upper()}S)",
            choices=registry.names(),
        )
    out["td_errors"] = dataclasses.replace(
        _field(TrainingConfig, "record_td_errors"),
        name="td_errors",
        default=False,
        help="Keep every time step's TD error (sweeps do not summarise them: off by default).",
    )
    return out


_FIRST_EPISODE = Option(
    "first_episode",
    int,
    None,
    "Summaries use episodes from this one on (default min(1000, episodes - 1)).",
    nullable=True,
)


def _plain_options() -> dict[str, Option]:
    """Options of one fixed meaning: run, choices, learner, task, first_episode."""
    out = _run_options()
    for cls in (AgentConfig, TaskConfig):
        out.update({f.name: f for f in config_fields(cls)})
    out["first_episode"] = _FIRST_EPISODE
    return out


def component_options(kind: str, name: str) -> dict[str, Option]:
    """The prefixed options of component ``name`` of ``kind`` (e.g. ``world_n_sensors``)."""
    fields = world_fields(name) if kind == "world" else KINDS[kind][name].fields
    return {f"{kind}_{f.name}": dataclasses.replace(f, name=f"{kind}_{f.name}") for f in fields}


def known_options() -> dict[str, Option]:
    """Every option of every registered component (prefixed options: as the first
    component that has the field declares it)."""
    out = _plain_options()
    for kind, registry in KINDS.items():
        for name in registry:
            for key, option in component_options(kind, name).items():
                out.setdefault(key, option)
    return out


def describe_options() -> str:
    """One line per option: name, type, default, meaning (for docs and error messages)."""
    lines = []
    for name, opt in known_options().items():
        lines.append(f"{name} ({opt.type_name}, default {opt.default!r}): {opt.help}")
    return "\n".join(lines)


def _unknown(name: str, plain: Mapping[str, Option], chosen: Mapping[str, str]) -> ValueError:
    """One line: the nearest option name, the plain options and the components' options."""
    for kind, component in chosen.items():
        if name.startswith(f"{kind}_"):
            own = list(component_options(kind, component))
            close = difflib.get_close_matches(name, own, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            return ValueError(
                f"option {name!r} is not an option of {kind} {component!r}{hint}; its "
                f"options: {', '.join(own) or 'none'}"
            )
    close = difflib.get_close_matches(name, list(known_options()), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    kinds = ", ".join(f"{kind}_<field>" for kind in KINDS)
    return ValueError(
        f"unknown option {name!r}{hint}; known: {', '.join(plain)} and the chosen "
        f"components' own ({kinds})"
    )


def _json_ready(value: Any) -> Value:
    return list(value) if isinstance(value, tuple) else value


def check_value(name: str, value: Any) -> Value:
    """``value`` as option ``name``'s type, or ``ValueError`` naming both.

    A prefixed option (``world_rate``) is checked against every registered component that
    has it; :func:`resolve` checks it again against the chosen one.
    """
    plain = _plain_options()
    if name in KINDS:
        if not isinstance(value, str):
            raise ValueError(f"option {name!r} must be a string, got {value!r}")
        return KINDS[name].canonical(value)
    if name in plain:
        return _json_ready(plain[name].check(value, f"option {name!r}"))
    errors = []
    for kind, registry in KINDS.items():
        for component in registry:
            option = component_options(kind, component).get(name)
            if option is None:
                continue
            try:
                return _json_ready(option.check(value, f"option {name!r}"))
            except ValueError as error:
                errors.append(error)
    if errors:
        raise errors[0]
    raise _unknown(name, plain, {})


def resolve(assignment: Mapping[str, Any]) -> dict[str, Value]:
    """Every option of the run ``assignment`` describes, from ``assignment`` (checked) or
    its default: the run options and choices, the chosen components' own options (a
    prefixed option must belong to the chosen component), the learner's and the task's."""
    plain = _plain_options()
    values = {
        name: check_value(name, assignment[name]) if name in assignment else _json_ready(o.default)
        for name, o in plain.items()
    }
    chosen = {kind: str(values[kind]) for kind in KINDS}
    own = {kind: component_options(kind, name) for kind, name in chosen.items()}
    for name in assignment:
        if name not in plain and not any(name in table for table in own.values()):
            raise _unknown(name, plain, chosen)
    run = _run_options()
    out: dict[str, Value] = {name: values[name] for name in run}
    for table in own.values():
        for name, opt in table.items():
            given = name in assignment
            value = opt.check(assignment[name], f"option {name!r}") if given else opt.default
            out[name] = _json_ready(value)
    out.update({name: value for name, value in values.items() if name not in run})
    return out


def _part(options: Mapping[str, Any], kind: str) -> dict[str, Any]:
    prefix = f"{kind}_"
    return {k[len(prefix) :]: v for k, v in options.items() if k.startswith(prefix)}


def training_config(options: Mapping[str, Any], seed: int) -> TrainingConfig:
    """The training run of resolved ``options`` (see :func:`resolve`) with run seed ``seed``."""
    o = options
    return TrainingConfig(
        n_episodes=o["episodes"],
        n_agents=o["agents"],
        seed=seed,
        representation=REPRESENTATIONS.make(o["representation"], _part(o, "representation")),
        timer=TIMERS.make(o["timer"], _part(o, "timer")),
        world=make_world_config(o["world"], _part(o, "world")),
        task=make_config(
            TaskConfig, {f.name: o[f.name] for f in config_fields(TaskConfig)}, "task"
        ),
        agent=make_config(
            AgentConfig, {f.name: o[f.name] for f in config_fields(AgentConfig)}, "agent"
        ),
        record_td_errors=o["td_errors"],
    )


def first_episode(options: Mapping[str, Any]) -> int:
    """The first episode the summaries use."""
    n = int(options["episodes"])
    chosen = options["first_episode"]
    first = min(1000, n - 1) if chosen is None else int(chosen)
    if not 0 <= first < n:
        raise ValueError(f"first_episode must be in [0, episodes), got {first} (episodes {n})")
    return first

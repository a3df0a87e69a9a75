"""``chronoception evaluate-agent`` and ``chronoception baselines``: thin typer layers.

Registered by ``chronoception.cli``. Everything heavy is imported inside the commands, so
``chronoception --help`` stays quick; every value is checked before any work starts (by
the option's type and range, or first thing in the command), one line and exit code 2.
"""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path
from typing import Annotated, Any

import typer

from chronoception.cli_options import output_dir, quick_option, seed_option
from chronoception.environments import ENV_SPECS, HIDDEN_CLOCK_ENV_ID, PAPER_ENV_ID

__all__ = ["baselines_command", "evaluate_agent_command", "load_policy"]

_ENV_IDS = tuple(spec.id for spec in ENV_SPECS)


def load_policy(spec: str) -> Any:
    """``MODULE:NAME``: a policy (``policy(observation) -> action``), or a class (called with
    no arguments to make one, e.g. a policy with memory)."""
    module_name, sep, name = spec.partition(":")
    if not sep or not module_name or not name:
        raise ValueError(f"--policy: expected MODULE:NAME, got {spec!r}")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        # the module itself (not one it imports) is missing: a console script does not
        # search the current directory, as `python -m` and `python script.py` do
        hint = (
            "; a module of your own must be installed or on PYTHONPATH (e.g. PYTHONPATH=.)"
            if exc.name is not None and module_name.split(".")[0] == exc.name.split(".")[0]
            else ""
        )
        raise ValueError(f"--policy: cannot import {module_name!r} ({exc}){hint}") from None
    try:
        target = getattr(module, name)
    except AttributeError:
        raise ValueError(f"--policy: {module_name!r} has no {name!r}") from None
    policy = target() if inspect.isclass(target) else target
    if not callable(policy):
        raise ValueError(f"--policy: {spec} is not callable (observation -> action)")
    return policy


def evaluate_agent_command(
    out: Annotated[Path, output_dir("Directory for evaluation.json.")],
    policy: Annotated[
        str | None,
        typer.Option(
            "--policy",
            metavar="MODULE:NAME",
            help="A policy callable (observation -> action, optional reset()) or a class "
            "making one, importable as MODULE:NAME.",
        ),
    ] = None,
    sb3: Annotated[
        Path | None,
        typer.Option(
            "--sb3",
            exists=True,
            dir_okay=False,
            help="A saved Stable-Baselines3 model (.zip; needs the sb3 extra).",
        ),
    ] = None,
    algo: Annotated[
        str,
        typer.Option("--algo", help="Its algorithm: auto, dqn, qrdqn, ppo, a2c or recurrent-ppo."),
    ] = "auto",
    env: Annotated[
        str, typer.Option("--env", help=f"A registered variant: {', '.join(_ENV_IDS)}.")
    ] = HIDDEN_CLOCK_ENV_ID,
    observation: Annotated[
        str,
        typer.Option(
            "--observation",
            help="The observation the policy takes: dict (the env's own), cue, "
            "cue-stack:K or flat (as it was trained with).",
        ),
    ] = "dict",
    world: Annotated[
        str | None, typer.Option("--world", help="World name (default: the variant's own).")
    ] = None,
    world_option: Annotated[
        list[str] | None,
        typer.Option(
            "--world-option",
            "-w",
            metavar="KEY=VALUE",
            help="A field of the world's config (repeatable; needs --world).",
        ),
    ] = None,
    intervals: Annotated[
        str | None,
        typer.Option(
            "--intervals", help="Probe intervals, comma-separated seconds (default: the mice's)."
        ),
    ] = None,
    trials: Annotated[
        int, typer.Option("--trials", min=1, help="Probe trials per interval.")
    ] = 250,
    seed: Annotated[int, seed_option("The environment's seed.")] = 0,
) -> None:
    """Evaluate any agent by probe trials at the mice's intervals: DIR/evaluation.json with
    the psychometric curve, its fit and the RMSE against the mice (reproduce's fields)."""
    from .evaluation import evaluate_agent, write_evaluation
    from .policies import SB3Policy, load_sb3_model

    # every value first (each error names its option), then how they combine
    env_kwargs, probes = _checked_evaluation_inputs(
        env, observation, algo, world, world_option, intervals
    )
    if (policy is None) == (sb3 is None):
        raise typer.BadParameter("give exactly one of --policy and --sb3", param_hint="--policy")
    agent = load_policy(policy) if policy is not None else SB3Policy(load_sb3_model(sb3, algo))  # type: ignore[arg-type]
    result = evaluate_agent(
        agent,
        env,
        env_kwargs=env_kwargs,
        observation=observation,
        intervals_s=probes,
        n_trials=trials,
        seed=seed,
    )
    path = write_evaluation(result, out)
    typer.echo(_evaluation_line(env, result))
    typer.echo(f"wrote {path}")


def _checked_evaluation_inputs(
    env: str,
    observation: str,
    algo: str,
    world: str | None,
    world_option: list[str] | None,
    intervals: str | None,
) -> tuple[dict[str, Any], tuple[float, ...]]:
    """evaluate-agent's values checked, each error naming its option: the env's keyword
    arguments (its world) and the probe intervals [s]."""
    import math

    from ..engines.cli import _floats  # comma-separated numbers, one-line errors
    from ..registry import parse_assignments
    from ..tasks.interval_timing import MOUSE_INTERVALS_S, TaskConfig
    from ..tasks.wrappers import observation_wrapper
    from ..worlds import make_world_config
    from .policies import SB3_ALGORITHMS

    if env not in _ENV_IDS:
        raise typer.BadParameter(
            f"unknown variant {env!r}; registered: {', '.join(_ENV_IDS)}", param_hint="--env"
        )
    try:
        observation_wrapper(observation)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--observation") from None
    if algo != "auto" and algo not in SB3_ALGORITHMS:
        raise typer.BadParameter(
            f"unknown algorithm {algo!r}; known: auto, {', '.join(SB3_ALGORITHMS)}",
            param_hint="--algo",
        )
    if world_option and world is None:
        raise typer.BadParameter("--world-option needs --world", param_hint="--world-option")
    kwargs: dict[str, Any] = {}
    if world is not None:
        options = parse_assignments(world_option or [], "--world-option")
        kwargs["world"] = make_world_config(world, options, text=True)
    probes = MOUSE_INTERVALS_S if intervals is None else _floats(intervals, "--intervals")
    if not all(math.isfinite(x) and x > 0 for x in probes):
        raise typer.BadParameter(
            f"must be positive seconds, got {intervals}", param_hint="--intervals"
        )
    if env == PAPER_ENV_ID:
        # the paper's task presents whole steps only (its env refuses any other probe,
        # but only once the policy is loaded and the env built): say so here, and how
        step = TaskConfig().step_s
        odd = [x for x in probes if round(x / step) < 1 or abs(round(x / step) * step - x) > 1e-9]
        if odd:
            own = ",".join(f"{k * step:g}" for k in TaskConfig().interval_steps)
            given = "the default (the mice's)" if intervals is None else "the given"
            raise typer.BadParameter(
                f"the paper's variant presents whole steps of {step:g} s only; "
                f"{', '.join(f'{x:g}' for x in odd)} s of {given} intervals are not: give "
                f"e.g. --intervals {own} (its own eight) or use --env {HIDDEN_CLOCK_ENV_ID}",
                param_hint="--intervals",
            )
    return kwargs, tuple(probes)


def _evaluation_line(env: str, result: dict[str, Any]) -> str:
    """One line: accuracy (SE), PSE and Weber fraction (or why there is none), RMSE."""
    import math

    from .evaluation import undetermined

    ps, ev = result["psychometric"], result["evaluation"]
    reason = undetermined(result["fits"]["no_lapse"])
    timing = (
        f"PSE {ps['pse_s']:.3f} s, Weber {ps['weber_fraction']:.3f}"
        if not reason
        else f"no PSE (the curve is {reason})"
    )
    rmse = ps["rmse_vs_mouse"]
    rmse_text = f"{rmse:.3f}" if math.isfinite(rmse) else "none"
    return (
        f"{env}: accuracy {ev['accuracy']:.3f} (SE {ev['accuracy_se']:.3f}, "
        f"{ev['n_episodes']} episodes), {timing}, RMSE vs mice {rmse_text}"
    )


def baselines_command(
    out: Annotated[Path, output_dir("Directory for baselines.json and baselines.md.")] = Path(
        "results/baselines"
    ),
    quick: Annotated[bool, quick_option("Tiny budgets (a smoke run of seconds).")] = False,
    variants: Annotated[
        str, typer.Option("--variants", help="Comma-separated: paper, hidden, hidden-robot.")
    ] = "paper,hidden",
    agents: Annotated[
        str,
        typer.Option(
            "--agents",
            help="Comma-separated: gp, ideal, step-counter, dqn-cue-stack, recurrent-ppo-cue, "
            "dqn-flat (the last three need the sb3 extra).",
        ),
    ] = "gp,ideal,step-counter,dqn-cue-stack",
    td_agents: Annotated[
        int | None,
        typer.Option("--td-agents", min=1, help="Independent TD agents (gp, ideal). [default: 3]"),
    ] = None,
    seed: Annotated[int, seed_option()] = 0,
    workers: Annotated[
        int,
        typer.Option(
            "--workers",
            min=1,
            help="Rows run in this many processes (the same rows whatever it is).",
        ),
    ] = 1,
) -> None:
    """Train and evaluate the baseline agents on the paper's task and the hidden clock:
    DIR/baselines.json (every evaluation) and DIR/baselines.md (the README's table)."""
    import dataclasses

    from .baselines import (
        AGENTS,
        VARIANTS,
        BaselineSizes,
        format_table,
        missing_sb3_modules,
        run_baselines,
    )

    chosen_variants = [v.strip() for v in variants.split(",") if v.strip()]
    chosen_agents = [a.strip() for a in agents.split(",") if a.strip()]
    for name in chosen_variants:
        if name not in VARIANTS:
            raise typer.BadParameter(
                f"unknown variant {name!r}; known: {', '.join(VARIANTS)}", param_hint="--variants"
            )
    for name in chosen_agents:
        if name not in AGENTS:
            raise typer.BadParameter(
                f"unknown agent {name!r}; known: {', '.join(AGENTS)}", param_hint="--agents"
            )
    for flag, chosen in (("--variants", chosen_variants), ("--agents", chosen_agents)):
        if not chosen:
            raise typer.BadParameter("give at least one", param_hint=flag)
    missing = missing_sb3_modules(chosen_agents)
    if missing:
        # before any row is trained (else a traceback when the first deep RL row starts)
        modules = sorted({m for ms in missing.values() for m in ms})
        rest = [a for a in chosen_agents if a not in missing]
        raise typer.BadParameter(
            f"{', '.join(missing)}: the sb3 extra is not installed (no {', '.join(modules)}): "
            "pip install torch==2.13.0 (CPU-only machines), then pip install -e '.[sb3]'"
            + (f"; or leave them out: --agents {','.join(rest)}" if rest else ""),
            param_hint="--agents",
        )
    sizes = BaselineSizes.quick() if quick else BaselineSizes()
    if td_agents is not None:
        sizes = dataclasses.replace(sizes, td_agents=td_agents)
    rows = run_baselines(
        out,
        variants=chosen_variants,
        agents=chosen_agents,
        sizes=sizes,
        seed=seed,
        workers=workers,
        progress=lambda what: typer.echo(f"training and evaluating: {what}", err=True),
    )
    typer.echo(format_table(rows))
    typer.echo(f"wrote {out / 'baselines.json'} and {out / 'baselines.md'}")

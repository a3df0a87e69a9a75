"""The ``chronoception`` command line: a thin layer over the library.

One Typer app; every stage's commands live in its own ``cli`` module and are registered
below. Each command module imports only configs and registries at the top (what ``--help``
shows) and its heavy dependencies inside the command, so that ``chronoception --help``
answers at once (``tests/test_cli_style.py`` checks the import graph).

Every command validates its input up front (typed options: ranges, existing input files,
writable output locations; then the library's own checks); any bad input ends with one
line on stderr and exit code 2 (:func:`main`), and no output file is left half-written.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn, TextIO

import numpy as np
import typer

from .benchmark.cli import baselines_command, evaluate_agent_command
from .cli_options import CLIError, output_dir, output_file, quick_option, seed_option
from .engines.cli import fit_command, fit_recovery_command, sweep_command
from .experiments.cli import perception_benchmark_command, reproduce_command
from .learning.cli import train_command
from .report.cli import report_command
from .worlds.cli import simulate_command

if TYPE_CHECKING:
    from .perception import Calibration, ElapsedTimeEstimate

app = typer.Typer(
    name="chronoception",
    help="A biologically inspired sense of elapsed time for robots and RL agents.",
    add_completion=False,
    pretty_exceptions_enable=False,
    # plain Click help: Typer's rich panels cost ~0.3 s per --help (rich.markdown, layout)
    rich_markup_mode=None,
)


def _version_callback(value: bool) -> None:
    if value:
        from . import __version__

        typer.echo(f"chronoception {__version__}")
        raise typer.Exit()


@app.callback(invoke_without_command=True)
def _root(
    ctx: typer.Context,
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version_callback, is_eager=True, help="Show the version."
        ),
    ] = False,
) -> None:
    """chronoception: perceive elapsed time from how much the sensed world changed."""
    if ctx.invoked_subcommand is None:  # no command: the help, and Click's usage exit code
        help_text = ctx.get_help()
        if help_text:
            typer.echo(help_text)
        raise typer.Exit(2)


# the help lists the commands in the order they are registered: simulate (worlds/cli.py)
# first, then calibrate, estimate, robot-study and bench (below), then the later stages'
app.command("simulate")(simulate_command)


def _print_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=2, allow_nan=False))


TopicOption = Annotated[
    str | None,
    typer.Option(
        help="ROS 2 bags: the sensor_msgs/msg/LaserScan topic to read (default: the only one)."
    ),
]


OutOfRangeOption = Annotated[
    str | None,
    typer.Option(
        "--out-of-range",
        help="ROS 2 bags: what a beam with no return (+inf, or beyond range_max) reads: "
        "'nan' (missing) or 'max' (range_max). [default: nan]",
    ),
]


CommandTopicOption = Annotated[
    str | None,
    typer.Option(
        "--command-topic",
        help="ROS 2 bags: the geometry_msgs/msg/Twist topic of the robot's velocity "
        "commands (default: the only one, if any).",
    ),
]


def _read(
    log: Path,
    topic: str | None,
    out_of_range: str | None = None,
    command_topic: str | None = None,
) -> Any:
    """Read any supported log; ``topic``, ``out_of_range`` and ``command_topic`` apply
    to a ROS 2 bag."""
    from .io import read_log, read_rosbag

    if out_of_range is not None and out_of_range not in ("nan", "max"):
        raise CLIError(f"--out-of-range must be 'nan' or 'max', got {out_of_range!r}")
    if topic is not None or out_of_range is not None or command_topic is not None:
        if not (log.is_dir() or log.suffix.lower() in (".mcap", ".db3")):
            given = " and ".join(
                flag
                for flag, value in (
                    ("--topic", topic),
                    ("--out-of-range", out_of_range),
                    ("--command-topic", command_topic),
                )
                if value is not None
            )
            raise CLIError(f"{given}: for ROS 2 bags only, and {log} is not one")
        return read_rosbag(
            log,
            topic=topic,
            out_of_range="max" if out_of_range == "max" else "nan",
            command_topic=command_topic,
        )
    return read_log(log)


def _three_numbers(text: str, flag: str, form: str) -> tuple[float, float, float]:
    """``text`` as three comma-separated numbers; a one-line error naming ``flag``."""
    try:
        a, b, c = (float(v) for v in text.split(","))
    except ValueError:
        raise CLIError(f"{flag} must be {form}, got {text!r}") from None
    return a, b, c


def _parse_lidar_mount(text: str | None) -> tuple[float, float, float]:
    """``--lidar-mount X,Y,YAW`` (m, m, rad)."""
    if text is None:
        return (0.0, 0.0, 0.0)
    from .lidar_mount import as_lidar_mount

    mount = _three_numbers(text, "--lidar-mount", "X,Y,YAW (metres, metres, radians)")
    try:
        return as_lidar_mount(mount, "--lidar-mount")
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def _parse_lidar(text: str | None) -> tuple[float, float, float] | None:
    """``--lidar ANGLE_MIN,ANGLE_MAX,RANGE_MAX`` (rad, rad, m)."""
    if text is None:
        return None
    a_min, a_max, r_max = _three_numbers(
        text, "--lidar", "ANGLE_MIN,ANGLE_MAX,RANGE_MAX (radians, metres)"
    )
    if not (np.isfinite([a_min, a_max, r_max]).all() and a_max > a_min and r_max > 0):
        raise CLIError(
            "--lidar needs finite angles, ANGLE_MAX > ANGLE_MIN and RANGE_MAX > 0 (a "
            "scanner whose angles decrease: its beam columns in reverse order and the two "
            "angles swapped)"
        )
    return a_min, a_max, r_max


def _selection_line(selection: dict[str, Any]) -> str:
    """What ``calibrate`` says of the kernel choice: the candidates' BICs, and on which
    sensors when the candidates did not keep the same ones."""
    cands = ", ".join(f"{k} {v['bic']:.1f}" for k, v in selection["candidates"].items())
    kept = {v.get("n_included") for v in selection["candidates"].values()}
    common = selection.get("sensors_compared")
    differ = common is not None and kept != {common}
    on = f"; on the {common} sensors all kept" if differ else ""
    return f"kernel chosen by BIC: {selection['chosen']} ({cands}{on})"


#: the families of perception.kernel_families.KERNEL_FAMILIES (written out so that --help does not
#: import the perception stack; tests/test_kernel_terms.py checks the two agree)
_KERNEL_FAMILIES_HELP = "ou (the paper's), ou2, matern32"


@app.command("calibrate")
def calibrate_command(
    log: Annotated[
        Path,
        typer.Argument(help="Sensor log with timestamps (column/array 't').", exists=True),
    ],
    out: Annotated[Path, output_file("Calibration JSON to write.")],
    kernel: Annotated[
        str,
        typer.Option(
            help="Kernel family: 'auto' (one or two OU terms, chosen by BIC) or a registered "
            f"family: {_KERNEL_FAMILIES_HELP}; 'ouJ' for J OU terms, 'kind+kind' for a sum "
            "of terms (e.g. ou+matern32)."
        ),
    ] = "auto",
    shared: Annotated[
        bool, typer.Option(help="One kernel for all sensors (means stay per sensor).")
    ] = False,
    topic: TopicOption = None,
    out_of_range: OutOfRangeOption = None,
    command_topic: CommandTopicOption = None,
    lidar: Annotated[
        str | None,
        typer.Option(
            "--lidar",
            help="ANGLE_MIN,ANGLE_MAX,RANGE_MAX of the LIDAR's beams (the log's columns), "
            "for logs with velocity commands that do not carry them (.csv; bags, .npz "
            "and .parquet written by chronoception do).",
        ),
    ] = None,
    lidar_mount: Annotated[
        str | None,
        typer.Option(
            "--lidar-mount",
            help="X,Y,YAW of the LIDAR on the base (m forward, m left, rad; ROS: base_link "
            "-> the scans' frame) for the efference-copy model; default: a bag's "
            "/tf_static or an .npz/.parquet log's lidar_mount, else 0,0,0 (at the "
            "centre of rotation, facing forward).",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the calibration as JSON.")] = False,
) -> None:
    """Fit the kernel (lambda, sigma, a) and mean of every sensor by restricted maximum
    likelihood; with velocity commands and a LIDAR, the scan-change (efference-copy) model too."""
    from .io import atomic_write_text
    from .perception import calibrate
    from .perception.kernel_families import get_kernel_family

    family = kernel.strip().lower()
    if family != "auto":
        try:
            family = get_kernel_family(family).name
        except ValueError as exc:
            raise CLIError(f"--kernel: {exc}") from None
    beams = _parse_lidar(lidar)
    mount = _parse_lidar_mount(lidar_mount)
    data = _read(log, topic, out_of_range, command_topic)
    if data.timestamps is None:
        raise CLIError(f"{log}: calibration needs timestamps (a 't' column or array)")
    beams = beams or data.lidar
    if lidar_mount is None and data.lidar_mount is not None:
        mount = data.lidar_mount  # the bag's /tf_static (or the log) says where it sits
    with_commands = data.commands is not None and beams is not None
    if data.commands is not None and beams is None:
        typer.echo(
            f"  {log} has velocity commands but no LIDAR beams: give --lidar "
            "ANGLE_MIN,ANGLE_MAX,RANGE_MAX for the efference-copy model",
            err=True,
        )
    try:
        cal = calibrate(
            data.frames,
            data.timestamps,
            shared=shared,
            kernel=family,
            commands=data.commands if with_commands else None,
            lidar=beams if with_commands else None,
            lidar_mount=mount if with_commands else (0.0, 0.0, 0.0),
        )
    except ValueError as exc:
        raise CLIError(f"{log}: {exc}") from None
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, cal.to_json())
    if as_json:
        _print_json(cal.to_dict())
        return
    rates = np.atleast_1d(np.asarray(cal.kernel.term_rates[0]))
    noise = np.atleast_1d(np.asarray(cal.kernel.noise_sd))
    use = [0] if cal.shared else cal.included
    typer.echo(
        f"calibrated {cal.included.size} of {cal.n_sensors} sensors on {cal.n_frames} frames "
        f"({cal.duration_s:.3g} s): kernel {cal.kernel_family}, lambda_1 median "
        f"{np.median(rates[use]):.4g} 1/s, sigma median {np.median(noise[use]):.4g}"
    )
    if cal.selection:
        typer.echo(f"  {_selection_line(cal.selection)}")
    acf = cal.acf_check
    if acf.get("lags_s"):
        verdict = "ok" if acf["ok"] else "MISSES the data: expect biased estimates"
        typer.echo(
            f"  autocorrelation check at {', '.join(f'{v:.2g}' for v in acf['lags_s'])} s: "
            f"max |empirical - model| = {acf['max_abs_diff']:.3f} "
            f"(tolerance {acf['tolerance']:.2f}, standard error {acf['standard_error']:.3f}): {verdict}"
        )
    for i, reason in sorted(cal.excluded.items()):
        typer.echo(f"  excluded sensor {i} ({data.sensor_names[i]}): {reason}")
    if cal.scan_change is not None:
        sc = cal.scan_change
        typer.echo(
            f"  efference-copy model: {sc.geometry.n_beams} beams, command gains "
            f"{sc.motion_noise.gain_v:.3f} (linear) {sc.motion_noise.gain_w:.3f} (angular), "
            f"world change {'on' if sc.change is not None else 'off (the robot never stood)'}; "
            "the default estimate of logs with commands"
        )
    typer.echo(f"wrote {out}")


@app.command("estimate")
def estimate_command(
    log: Annotated[
        Path,
        typer.Argument(
            help="Sensor log of one interval (timestamps, if any, are ignored).", exists=True
        ),
    ],
    calibration: Annotated[
        Path,
        typer.Option(
            "--calibration",
            help="Calibration JSON from 'calibrate'.",
            exists=True,
            dir_okay=False,
        ),
    ],
    sensors: Annotated[
        int | None,
        typer.Option(min=1, help="Use the K sensors with the most Fisher information about tau."),
    ] = None,
    prior: Annotated[
        str, typer.Option(help="uniform, log-uniform or gaussian:MEAN,SD (seconds).")
    ] = "uniform",
    frames: Annotated[
        int | None,
        typer.Option(
            "--frames", min=3, help="Keep N real frames nearest an even grid (never interpolated)."
        ),
    ] = None,
    topic: TopicOption = None,
    out_of_range: OutOfRangeOption = None,
    command_topic: CommandTopicOption = None,
    model: Annotated[
        str,
        typer.Option(
            "--model",
            help="'auto': the scan-change (efference-copy) model when the log has velocity "
            "commands and the calibration that model, else 'gp' (the kernel model).",
        ),
    ] = "auto",
    narrow: Annotated[
        bool,
        typer.Option(
            "--narrow",
            help="Scan-change model: let the calibration narrow the interval where its "
            "held-out windows erred less than the posterior said (right in the world it "
            "was calibrated in, too narrow where the world differs).",
        ),
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the estimate as JSON.")] = False,
) -> None:
    """Estimate how long the interval spanned by the log lasted, from the frames (and the
    robot's velocity commands, when the log has them) alone."""
    from .perception import estimate_elapsed_time

    cal = _read_calibration(calibration)
    if model not in ("auto", "gp", "scan-change"):
        raise CLIError(f"--model must be auto, gp or scan-change, got {model!r}")
    data = _read(log, topic, out_of_range, command_topic)
    use_commands = _uses_scan_change(model, data, cal, log, calibration)
    _warn_if_unevenly_stamped(data, log)
    y, commands = _chosen_frames(data, frames)
    if use_commands and sensors is not None:
        raise CLIError("--sensors applies to the gp model only (add --model gp)")
    if narrow and not use_commands:
        raise CLIError(
            "--narrow applies to the scan-change model only (a log with velocity commands "
            "and a calibration made with them)"
        )
    narrow_note = ""
    try:
        if use_commands:
            # the log's own LIDAR limit, where it says one: its misses are misses
            limit = None if data.lidar is None else float(data.lidar[2])
            est, narrow_note = _scan_change_estimate(
                y, commands, cal, limit, prior, narrow, explain=not as_json
            )
        else:
            est = estimate_elapsed_time(y, cal, prior=prior, sensors=sensors)
    except ValueError as exc:
        raise CLIError(f"{log}: {exc}") from None
    if as_json:
        _print_json(est.to_dict())
        return
    how = (
        "scan-change model with the robot's commands" + narrow_note
        if use_commands
        else f"Cramer-Rao sd {est.crb_sd:.3g} s; {est.sensors.size} sensors"
    )
    _echo_estimate(est, how)


def _read_calibration(path: Path) -> Calibration:
    """The calibration in the JSON file ``path``; a one-line error if it cannot be read."""
    from .perception import Calibration

    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CLIError(
            f"cannot read calibration {path}: {getattr(exc, 'strerror', None) or exc}"
        ) from None
    try:
        return Calibration.from_json(text)
    except ValueError as exc:
        raise CLIError(f"{path}: {exc}") from None


def _uses_scan_change(
    model: str, data: Any, cal: Calibration, log: Path, calibration: Path
) -> bool:
    """Whether ``estimate`` uses the scan-change model: with ``--model auto``, when the log
    has velocity commands and the calibration that model; ``--model scan-change`` needs
    both (a one-line error naming what lacks them); ``--model gp`` never."""
    if model == "scan-change" and data.commands is None:
        raise CLIError(f"{log}: --model scan-change needs the log's velocity commands")
    if model == "scan-change" and cal.scan_change is None:
        raise CLIError(f"{calibration}: --model scan-change needs a calibration with commands")
    return model != "gp" and data.commands is not None and cal.scan_change is not None


def _warn_if_unevenly_stamped(data: Any, log: Path) -> None:
    """Warn when the log's timestamps (two or more) space its frames unevenly."""
    from .perception import frame_spacing
    from .perception.spacing import warn_if_uneven

    if data.timestamps is not None and data.timestamps.size >= 2:
        warn_if_uneven(
            frame_spacing(data.timestamps),
            f"the frames of {log} (by its timestamps, which the estimate does not use)",
        )


def _chosen_frames(data: Any, frames: int | None) -> tuple[Any, Any]:
    """(frames, velocity commands or None) the estimate reads: the log's, or with
    ``--frames N`` the N real frames nearest an even grid and their commands."""
    from .perception import nearest_frames

    y = data.frames
    commands = data.commands
    if frames is not None:
        keep = nearest_frames(y.shape[0], frames)
        y = y[keep]
        commands = None if commands is None else commands[keep]
    return y, commands


def _scan_change_estimate(
    y: Any,
    commands: Any,
    cal: Calibration,
    limit: float | None,
    prior: str,
    narrow: bool,
    *,
    explain: bool,
) -> tuple[ElapsedTimeEstimate, str]:
    """(the scan-change model's estimate, what the text line adds of ``--narrow``).

    ``--narrow`` changes nothing where the calibration's held-out windows of this length
    erred no less than the posterior said (kappa >= 1, e.g. a calibration from too few
    windows) or outside its movement; to ``explain`` which, the default's interval is
    computed beside it (the window matched once). ``limit``: the LIDAR's range_max.
    """
    from .perception import estimate_elapsed_time

    if narrow and explain and cal.scan_change is not None:
        from .perception.scan_change import estimates_from_features, window_features

        feats = window_features(y, commands, cal.scan_change, limit)
        est, wide = estimates_from_features(feats, cal.scan_change, prior, narrow=(True, False))
        return est, _narrow_note(est, wide)
    est = estimate_elapsed_time(
        y, cal, prior=prior, commands=commands, range_max=limit, narrow=narrow
    )
    return est, ""


def _narrow_note(est: ElapsedTimeEstimate, wide: ElapsedTimeEstimate) -> str:
    """What ``--narrow`` did, for the text line: ``est`` narrowed, beside the default ``wide``."""
    if est.interval95 != wide.interval95:
        return " (narrowed at home)"
    return " (--narrow: not narrowed, " + (
        "the window's movement lies outside the calibration's)"
        if est.outside_calibration
        else "the calibration's held-out windows of this length erred no "
        "less than the posterior says)"
    )


def _echo_estimate(est: ElapsedTimeEstimate, how: str) -> None:
    """The estimate as one line of text (``how``: the model it used), and its warnings on
    stderr: an interval the search range bounds, a movement the calibration never saw."""
    lo, hi = est.interval95
    typer.echo(
        f"elapsed time: {est.map:.4g} s (MAP); posterior mean {est.mean:.4g} s, sd {est.sd:.3g} s, "
        f"95% interval [{lo:.4g}, {hi:.4g}] s; {how}, {est.n_frames} frames, {est.prior} prior"
    )
    if est.at_boundary:
        typer.echo(
            "chronoception: warning: the estimate or its 95% interval reaches the edge of the "
            "search range: the range, not the frames, bounds it (use more frames or sensors)",
            err=True,
        )
    if est.outside_calibration:
        typer.echo(
            "chronoception: warning: the robot moved unlike anything in the calibration log "
            "(speed, turn rate or standing); the interval is widened but not validated there "
            "(calibrate on a log with this movement)",
            err=True,
        )


@app.command("robot-study")
def robot_study(
    out: Annotated[Path, output_dir("Directory for robot_study.json and the figure.")] = Path(
        "results"
    ),
    seed: Annotated[int, seed_option("Random seed.")] = 0,
    quick: Annotated[bool, quick_option("A small run for a first look.")] = False,
) -> None:
    """Perception on the simulated robot: accuracy 2-30 s, a busier world, beam selection."""
    from .experiments.worlds_study import RobotStudyConfig, run_robot_study

    cfg = RobotStudyConfig.quick(seed) if quick else RobotStudyConfig(seed=seed)
    res = run_robot_study(cfg, out)
    cal = res["calibration"]
    typer.echo(
        f"calibrated {cal['n_beams']} beams on {cal['duration_s']:.0f} s: kernel {cal['kernel_family']}, "
        f"autocorrelation check {cal['acf_check']['max_abs_diff']:.3f}"
    )
    for r in res["time_estimation"]:
        typer.echo(
            f"  {r['true_s']:5.1f} s -> {r['mean_s']:6.2f} +- {r['sd_s']:.2f} s "
            f"(error {100 * r['rel_error']:+.1f} %, 95% coverage {r['coverage95']:.2f})"
        )
    for r in res["speed_effect"]:
        typer.echo(f"  speed x{r['speed_factor']:g}: {r['true_s']:g} s judged {r['mean_s']:.2f} s")
    for r in res["beam_selection"]:
        typer.echo(
            f"  {r['n_beams']:3d} beams: relative RMSE redundancy-aware {r['redundancy_aware_rel_rmse']:.3f}, "
            f"Fisher {r['fisher_rel_rmse']:.3f}, random {r['random_rel_rmse']:.3f}"
        )
    typer.echo(f"wrote {Path(out) / 'robot_study.json'} and {Path(out) / 'robot_study.png'}")


@app.command()
def bench(
    out: Annotated[Path, output_file("JSON file for the measurements.")] = Path(
        "results/bench.json"
    ),
    section: Annotated[
        list[str] | None,
        typer.Option(
            "--section",
            help="Run only this section (repeatable): perception, learning, worlds, engines, "
            "cli, or the slow ones run only when named: fit (fit on the mice), reproduce "
            "(full reproduce runs). [default: all but fit and reproduce]",
        ),
    ] = None,
    quick: Annotated[
        bool, quick_option("Fewer repeats and smaller peers (for a first look).")
    ] = False,
) -> None:
    """Speed benchmarks, one section per stage, each case beside its peer in the same run."""
    from .bench import ALL_SECTIONS, SECTIONS, format_table, run_benchmarks
    from .io import atomic_write_text

    chosen = tuple(dict.fromkeys(s.strip().lower() for s in section or SECTIONS))
    for name in chosen:
        if name not in ALL_SECTIONS:
            raise typer.BadParameter(
                f"unknown section {name!r}; choose from {', '.join(ALL_SECTIONS)}",
                param_hint="--section",
            )
    results = run_benchmarks(quick=quick, sections=chosen)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(results, indent=2))
    typer.echo(format_table(results))
    typer.echo(f"wrote {out}")


# The commands of the later stages, each defined in its stage's own ``cli`` module.
app.command("train")(train_command)
app.command("sweep")(sweep_command)
app.command("fit")(fit_command)
app.command("fit-recovery")(fit_recovery_command)
app.command("reproduce")(reproduce_command)
app.command("perception-benchmark")(perception_benchmark_command)
app.command("report")(report_command)
app.command("evaluate-agent")(evaluate_agent_command)
app.command("baselines")(baselines_command)


def _warning_line(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """Show a warning as one line on stderr (no source line, no Python banner)."""
    text = " ".join(str(message).split())
    if not category.__module__.startswith("chronoception"):
        text = f"{category.__name__}: {text}"
    typer.echo(f"chronoception: warning: {text}", err=True)


def _usage_line(error: typer.TyperException) -> str:
    """Click's message of a usage error, with the value it refused when Typer knows it."""
    message = " ".join(error.format_message().split())
    cause = error.__cause__
    errors = getattr(cause, "errors", None)
    if callable(errors):  # Typer's conversion errors (pydantic): name the refused input
        found = errors()
        if found and "input" in found[0]:
            message += f" (got {found[0]['input']!r})"
    return message


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app, turning every user error into one line and exit code 2.

    One mechanism for every command and option: the app runs with Click's
    ``standalone_mode`` off, so usage errors (a value Typer cannot convert or that is
    out of its declared range, an unknown option or command, a missing argument or file)
    reach this function as exceptions, as do the errors the library raises for bad input
    (``ValueError``, ``TypeError``, ``OSError`` and :class:`CLIError`), and running out of
    memory (a request too large to hold, ``MemoryError``); each is printed as
    ``chronoception: error: ...`` on one line of stderr, exit code 2, never a traceback.
    Warnings (e.g. frames that are not evenly spaced, a truncated bag) are printed as one
    line each on stderr. Always ends with :class:`SystemExit` (0 on success).
    """
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warning_line
            code = app(args=argv, prog_name="chronoception", standalone_mode=False)
    except typer.TyperException as exc:  # Click's usage errors
        _fail(_usage_line(exc))
    except typer.Abort:
        typer.echo("chronoception: aborted", err=True)
        sys.exit(1)
    except (CLIError, ValueError, TypeError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
            msg = f"{exc.filename}: {exc.strerror}"
        _fail(msg)
    except MemoryError as exc:  # e.g. simulate --duration 1e12: ask for less
        _fail(f"out of memory: {str(exc).splitlines()[0] if str(exc) else 'MemoryError'}")
    sys.exit(code if isinstance(code, int) else 0)


def _fail(message: str) -> NoReturn:
    typer.echo(f"chronoception: error: {message}", err=True)
    sys.exit(2)


if __name__ == "__main__":  # pragma: no cover
    main()

"""The headline: the paper's criteria as measured, the world of the run and why, and why
the perception parameters and the 1.5 s interval are what they are."""

from __future__ import annotations

import html
from typing import Any

from ..html import met_html, nan_if_none
from ..section import Results, Section

__all__ = ["SECTION", "perception_note", "world_choice"]

#: why the perception parameters and the boundary treatment are what they are
#: agents of the OU run (``ReproduceConfig().n_agents``; tested): robot runs had fewer once
_OU_DEFAULT_AGENTS = 12

_PERCEPTION_NOTE = """
<p><b>Perception parameters and the 1.5 s interval.</b> The paper's learning parameters are
kept (m = 6, beta = 0.1, xi = 0.9, gamma = 0.1, eta = 0.95, alpha = 0.2, epsilon_0 = 0.3,
Gamma = 0.9995, 7000 episodes) and so is its perception model (OU kernel, REML calibration,
MAP under a uniform prior from N = 60 frames). Two things the paper leaves open decide the
psychometric curve, and both are chosen from the paper's own results, not from the mice:</p>
<ul>
<li><b>How much independent sensory evidence the estimate rests on</b> (M). The Weber
fraction of the agents' curve follows the CV of the perceived interval at the boundary
(the learned policy adds little). The paper's robot curve has a Weber fraction of 0.21, so
its perception at 1.5 s had a CV of about 0.2; M = {ou_sensors} independent OU sensors give
that (CV about 0.22 at 1.5 s; {te_note}). The paper's "about 15 of 365 beams" are dependent
LIDAR beams: 15 <i>independent</i> sensors would give CV 0.13 and a curve twice as steep as
the paper's robot's. (The paper's own table of 2-30 s estimates, commented out in its source,
has CV 0.4-0.5, which its psychometric curve rules out at 1.5 s.)</li>
<li><b>The category of the 1.5 s interval</b>: {boundary} (<code>boundary_interval=
"{boundary}"</code>: "long" means longer than 1.5 s). The paper's error histogram has its
two largest bars at 1.8 s (116) and 1.5 s (84), few errors at 1.2 s (33): errors at 1.5 s
mean the interval was graded, and a learned criterion between 1.5 and 1.8 s (1.5 s short)
is the only one that makes 1.5 and 1.8 s the hardest intervals. ("both" makes 1.5 s never
an error; "long" puts the criterion between 1.2 and 1.5 s, where the paper has few
errors.)</li>
</ul>
<p>The exploration that shows these two effects ({n_agents} agents x {n_episodes} episodes,
seed {seed}, measured once with <code>{command}</code>, not recomputed by
this run): PSE [s] / Weber fraction / RMSE vs mice:</p>
{table}
"""


def _headline_rows(results: Results) -> list[tuple[str, str, str]]:
    ps = results["psychometric"]
    crit = ps["criteria"]
    te = results["time_estimation"]
    worst = max(abs(r["rel_bias"]) for r in te["rows"])
    lc = results["learning"]
    inc = results["incorrect_intervals"]
    td = results["td_error"]
    return [
        (
            f"Psychometric RMSE vs mice ({ps['world']} agents) at most {crit['rmse_max']}",
            f"{ps['rmse_vs_mouse']:.3f} (paper's robot: {ps['paper_robot']['rmse_vs_mouse']:.3f})",
            met_html(crit["rmse_ok"]),
        ),
        (
            f"PSE within {crit['pse_tolerance_s']} s of the mice's ({ps['mouse']['pse_s']:.2f} s)",
            f"{ps['pse_s']:.3f} s",
            met_html(crit["pse_ok"]),
        ),
        (
            "Weber fraction (mice / paper's robot)",
            f"{ps['weber_fraction']:.3f} ({ps['mouse']['weber_fraction']:.3f} / "
            f"{ps['paper_robot']['weber_fraction']:.3f})",
            "",
        ),
        (
            f"Time estimation ({te['world']}): largest |relative bias|, 2-30 s",
            f"{worst:.3f}",
            "",
        ),
        (
            "Incorrectly classified per agent: total, mean, median (paper: 327, 1.65 s, 1.8 s)",
            f"{inc['total_per_agent']:.0f}, {inc['mean_s']:.2f} s, {inc['median_s']:.2f} s",
            "",
        ),
        (
            "Episode from which epsilon < 0.01 (paper: ~650)",
            str(lc["epsilon_below_001_episode"]),
            "",
        ),
        (
            "Reward-time |TD error|, last 500 / first 500 episodes",
            f"{nan_if_none(td['ratio_last500_first500']):.3f}",
            "",
        ),
    ]


def _exploration_table(exploration: dict[str, Any]) -> str:
    cells = {(r["n_sensors"], r["boundary_interval"]): r for r in exploration["rows"]}
    sensors = sorted({m for m, _ in cells})
    boundaries = list(dict.fromkeys(b for _, b in cells))
    head = "".join(f"<th>M = {m}</th>" for m in sensors)
    body = ""
    for boundary in boundaries:
        row = "".join(
            "<td>{:.2f} / {:.2f} / {:.3f}</td>".format(
                cells[(m, boundary)]["pse_s"],
                cells[(m, boundary)]["weber_fraction"],
                cells[(m, boundary)]["rmse_vs_mouse"],
            )
            for m in sensors
        )
        body += f"<tr><th class='l'>1.5 s: {boundary}</th>{row}</tr>"
    return f"<table><tr><th></th>{head}</tr>{body}</table>"


def perception_note(results: Results) -> str:
    """The perceptual CV at the shortest and longest intervals of the OU time estimation
    (the run's own evidence for the choice of M)."""
    te = results["time_estimation"]
    te = te if te["world"] == "ou" else te.get("other_world", te)
    rows = te["rows"]
    return "in this run: CV {:.2f} at {:.0f} s, {:.2f} at {:.0f} s".format(
        nan_if_none(rows[0]["cv"]),
        rows[0]["true_s"],
        nan_if_none(rows[-1]["cv"]),
        rows[-1]["true_s"],
    )


def _side_by_side(results: Results) -> list[str]:
    """The other world's time estimation and agents beside this run's, when measured."""
    ps = results["psychometric"]
    other = ps.get("other_world")
    te = results["time_estimation"]
    parts = []
    if te.get("other_world") is not None:
        ou, rb = (te, te["other_world"]) if te["world"] == "ou" else (te["other_world"], te)
        parts.append(
            "Time estimation at 2 s: OU world CV {:.2f}, robot world CV {:.2f} (bias {:+.0%}); "
            "at 30 s: OU {:.2f}, robot {:.2f} (bias {:+.0%}).".format(
                *(
                    nan_if_none(v)
                    for v in (
                        ou["rows"][0]["cv"],
                        rb["rows"][0]["cv"],
                        rb["rows"][0]["rel_bias"],
                        ou["rows"][-1]["cv"],
                        rb["rows"][-1]["cv"],
                        rb["rows"][-1]["rel_bias"],
                    )
                )
            )
        )
    if other is not None:
        parts.append(
            "Robot-world agents ({} agent(s), same task and learner; the robot stands and "
            "scans its room by turning in place while it waits, GP perception with one "
            "calibration of that robot): PSE {:.2f} s, Weber fraction {:.2f}, RMSE vs "
            "mice {:.3f}; criteria {}.".format(
                other["n_agents"],
                nan_if_none(other["pse_s"]),
                nan_if_none(other["weber_fraction"]),
                nan_if_none(other["rmse_vs_mouse"]),
                "met"
                if other["criteria"]["rmse_ok"] and other["criteria"]["pse_ok"]
                else "not met",
            )
        )
    return parts


def world_choice(results: Results) -> str:
    """Why the run's world is (or is not) the default, with the evidence of this run."""
    ps = results["psychometric"]
    parts = [f"This run's learning experiments use the <b>{html.escape(ps['world'])}</b> world."]
    parts += _side_by_side(results)
    if ps["world"] == "ou":
        parts.append(
            "The default is the OU world, the paper's own model of the sensor data (eq. (4)). "
            "The robot of the time-estimation rows wanders its room; a few moving things "
            "drive all its beams, and how busy its view is changes from one moment to the "
            "next. Its estimate's coefficient of variation is about 0.5 at 2 s (the rows "
            "above) and larger at the task's shorter intervals (0.3-2.4 s): several times "
            "the mice's Weber fraction, so agents trained on that robot give curves far "
            "flatter than the mice's (RMSE about 0.19 in a run with one such agent). A robot "
            "that stands and turns in "
            "place while it waits sees its whole room sweep past at a steady pace; that "
            "robot is the learning agents' robot. <code>--world robot</code> runs every "
            "learning result on it, with as many agents as the OU default."
        )
    else:
        text = (
            "The learning agents' robot stands and scans its room by turning in place while "
            "it waits; the time-estimation rows use the robot that wanders its room."
        )
        if ps["n_agents"] < _OU_DEFAULT_AGENTS:  # runs made when robot agents were fewer
            text += (
                " Robot runs are costly (the MuJoCo scene is stepped for every agent at "
                "every step), so the main run has fewer agents than the OU default."
            )
        parts.append(text)
    return " ".join(parts)


def body(results: Results) -> str:
    rows = "".join(
        f"<tr><td class='l'>{html.escape(a)}</td><td>{html.escape(b)}</td><td>{c}</td></tr>"
        for a, b, c in _headline_rows(results)
    )
    cfg = results["config"]
    exploration = results["exploration"]
    return (
        "<table><tr><th class='l'>result</th><th>measured</th>"
        f"<th>criterion</th></tr>{rows}</table>"
        f"<p class='note'>{world_choice(results)}</p>"
        + _PERCEPTION_NOTE.format(
            ou_sensors=cfg["ou_sensors"],
            boundary=html.escape(cfg["boundary_interval"]),
            te_note=html.escape(perception_note(results)),
            n_agents=exploration["n_agents"],
            n_episodes=exploration["n_episodes"],
            seed=exploration["seed"],
            command=html.escape(exploration["command"]),
            table=_exploration_table(exploration),
        )
    )


SECTION = Section("Headline", body)

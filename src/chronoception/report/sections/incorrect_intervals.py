"""Result 4: incorrectly classified intervals (paper figure fig:MS_8a)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..figures import label_axes, png_bytes, pyplot
from ..html import nan_if_none, table_html
from ..section import Figure, Results, Section

__all__ = ["SECTION", "incorrect_note"]


def draw(results: Results) -> bytes:
    plt = pyplot()
    inc = results["incorrect_intervals"]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    x = np.array(inc["intervals_s"])
    ax.bar(
        x - 0.06,
        inc["count_per_agent"],
        width=0.12,
        color="tab:blue",
        label=f"ours (per agent; total {inc['total_per_agent']:.0f}, mean "
        f"{inc['mean_s']:.2f} s, median {inc['median_s']:.2f} s)",
    )
    p = inc["paper"]
    ax.bar(
        np.array(p["intervals_s"]) + 0.06,
        p["counts"],
        width=0.12,
        color="tab:red",
        alpha=0.7,
        label=f"paper (total {p['total']}, mean {p['mean_s']} s, median {p['median_s']} s)",
    )
    ax.set_xticks(np.round(np.arange(0.3, 3.01, 0.3), 1))
    label_axes(
        ax,
        "interval [s]",
        "incorrectly classified",
        f"Incorrectly classified intervals ({inc['n_episodes']} episodes per agent)",
        legend="best",
    )
    return png_bytes(fig)


def incorrect_note(inc: dict[str, Any], boundary: str) -> str:
    """How the paper's own error counts read, given the run's treatment of 1.5 s."""
    p = inc["paper"]
    text = (
        f"The paper's figure source lists {p['histogram_total']} errors (mean "
        f"{p['histogram_mean_s']:.2f} s, median {p['histogram_median_s']:.1f} s), close to its "
        "caption, with 84 of them at 1.5 s and some at 2.7-3.0 s, longer than the task's "
        "longest interval (2.4 s)."
    )
    if boundary == "short":
        text += (
            " Here 1.5 s is short, as the shape of the paper's histogram implies (see "
            "Perception parameters); the paper's totals are not consistent with its own curve "
            "(P(Long) = 0.53 at 1.5 s, drawn in 1/10 of the episodes, would alone give about "
            "370 errors in 7000 episodes), so the counts are compared in shape, not in size."
        )
    if boundary == "both":
        text += (
            " Here the 1.5 s interval is rewarded either way, so it is never an error; the "
            "paper's own numbers are not consistent with any single treatment of that interval "
            "(graded, it would be drawn in about 1/8 of the episodes and, at P(Long) = 0.53, "
            "give about 400 errors there alone)."
        )
    return text


def body(results: Results) -> str:
    inc = results["incorrect_intervals"]
    return (
        f"<p>Per agent over {inc['n_episodes']} episodes: total {inc['total_per_agent']:.1f} "
        f"(sd over agents {nan_if_none(inc['total_per_agent_sd']):.1f}), mean "
        f"{inc['mean_s']:.2f} s, median {inc['median_s']:.2f} s; from episode 1000 on "
        f"{inc['late_total_per_agent']:.1f}. Paper: 327, 1.65 s, 1.8 s.</p>"
        + table_html(
            [
                {"interval": x, "ours": c}
                for x, c in zip(inc["intervals_s"], inc["count_per_agent"], strict=True)
            ],
            [("interval", "interval [s]"), ("ours", "errors per agent")],
            1,
        )
        + f"<p class='note'>{incorrect_note(inc, results['config']['boundary_interval'])}</p>"
    )


_CAPTION = (
    "Episodes that ended in a wrong Short/Long choice, by interval, per agent over all "
    "episodes (blue), beside the paper's histogram (red)."
)


SECTION = Section(
    "4. Incorrectly classified intervals",
    body,
    Figure(
        "incorrect_intervals",
        "Incorrectly classified intervals (paper figure fig:MS_8a)",
        _CAPTION,
        draw,
    ),
)

"""Comparisons none of the paper's figures make: representations and clocks, same seeds."""

from __future__ import annotations

import html

from ..figures import label_axes, label_number, png_bytes, pyplot
from ..html import table_html
from ..section import Figure, Results, Section

__all__ = ["SECTION"]


def draw(results: Results) -> bytes:
    plt = pyplot()
    comp = results["comparisons"]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    m = results["psychometric"]["mouse"]
    ax.plot(m["intervals_s"], m["p_long"], "s", color="tab:red", label="mice")
    for name, c in comp.items():
        if c["p_long"]:
            ax.plot(
                c["intervals_s"],
                c["p_long"],
                "o-",
                ms=4,
                label=f"{name}: PSE {label_number(c['pse_s'])} s, RMSE {c['rmse_vs_mouse']:.3f}, "
                f"correct far {c['correct_far_from_boundary']:.2f}",
            )
    ax.set_ylim(-0.02, 1.02)
    label_axes(
        ax,
        "interval duration [s]",
        "P(Long)",
        "Representations and clocks (same seeds)",
        legend="upper left",
    )
    return png_bytes(fig)


def body(results: Results) -> str:
    comp = results["comparisons"]
    out = table_html(
        [{"name": k, **v} for k, v in comp.items()],
        [
            ("name", "variant"),
            ("n_agents", "agents"),
            ("correct_far_from_boundary", "correct >= 0.45 s from 1.5 s"),
            ("late_fraction_4", "4-point episodes"),
            ("pse_s", "PSE [s]"),
            ("weber_fraction", "Weber"),
            ("rmse_vs_mouse", "RMSE vs mice"),
        ],
    )
    return (
        out
        + "<ul>"
        + "".join(
            f"<li><b>{html.escape(k)}</b>: {html.escape(v['description'])}</li>"
            for k, v in comp.items()
        )
        + "</ul>"
    )


_CAPTION = (
    "Psychometric curves of Microstimuli, complete serial compound (CSC) and presence "
    "features with GP perception, and of Microstimuli with an ideal clock; the same "
    "agents (random streams) in every variant."
)


SECTION = Section(
    "Comparisons: representations and clocks",
    body,
    Figure("comparisons", "Comparisons on the same seeds (no paper figure)", _CAPTION, draw),
)

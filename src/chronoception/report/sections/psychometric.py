"""Result 5: psychometric curves of the agents against the mice (paper figure fig:MS_8b)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..figures import label_axes, png_bytes, pyplot
from ..html import table_html
from ..section import Figure, Results, Section

__all__ = ["SECTION", "cumulative_gaussian"]


def cumulative_gaussian(x: NDArray[np.float64], pse: float, weber: float) -> NDArray[np.float64]:
    """The package's fitted curve (no guess or lapse rate) from results.json's PSE and
    Weber fraction: Phi((x - PSE) / (Weber x PSE))."""
    from ...analysis import psychometric_function

    return psychometric_function(x, pse, weber * pse)


def _fit_line(ax: Any, grid: NDArray[np.float64], curve: Results, **style: Any) -> None:
    """A curve's cumulative-Gaussian fit, from its PSE and Weber fraction."""
    ax.plot(grid, cumulative_gaussian(grid, curve["pse_s"], curve["weber_fraction"]), **style)


def _agents(ax: Any, curve: Results, shift_s: float, **style: Any) -> None:
    """Agents' P(Long) by interval with their Wilson 95 % intervals as error bars."""
    x, p = np.array(curve["intervals_s"]), np.array(curve["p_long"])
    ci = np.array(curve["ci95"])
    ax.errorbar(
        x + shift_s,
        p,
        yerr=[p - ci[:, 0], ci[:, 1] - p],
        label=f"{curve['world']} agents (PSE {curve['pse_s']:.2f} s, Weber "
        f"{curve['weber_fraction']:.2f}, RMSE {curve['rmse_vs_mouse']:.3f})",
        **style,
    )


def draw(results: Results) -> bytes:
    plt = pyplot()
    ps = results["psychometric"]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    grid = np.linspace(0.2, 2.6, 200)
    m, pr = ps["mouse"], ps["paper_robot"]
    # the references: (curve, marker, style, label, style of its fitted curve or None)
    references: tuple[tuple[Results, str, dict[str, Any], str, dict[str, Any] | None], ...] = (
        (
            m,
            "s",
            {"color": "tab:red"},
            f"mice (PSE {m['pse_s']:.2f} s, Weber {m['weber_fraction']:.2f})",
            {"color": "tab:red", "lw": 1, "alpha": 0.6},
        ),
        (
            pr,
            "^",
            {"color": "0.5", "mfc": "none"},
            f"paper's robot (RMSE vs mice {pr['rmse_vs_mouse']:.3f})",
            None,
        ),
    )
    for curve, marker, style, label, fit_style in references:
        ax.plot(curve["intervals_s"], curve["p_long"], marker, label=label, **style)
        if fit_style is not None:
            _fit_line(ax, grid, curve, **fit_style)
    _agents(ax, ps, 0.0, fmt="o", color="tab:blue", capsize=3)
    _fit_line(ax, grid, ps, color="tab:blue", lw=1)
    other = ps.get("other_world")
    if other:
        _agents(ax, other, 0.02, fmt="D", ms=4, color="tab:green", capsize=2)
    ax.axvline(1.5, color="0.7", ls=":", lw=1)
    ax.axhline(0.5, color="0.7", ls=":", lw=1)
    ax.set_xlim(0.2, 2.6)
    ax.set_ylim(-0.02, 1.02)
    label_axes(ax, "interval duration [s]", "P(Long)", "Psychometric curves", legend="upper left")
    return png_bytes(fig)


def caption(results: Results) -> str:
    return (
        "P(Long) by interval of the agents' choices after exploration (from episode "
        f"{results['config']['first_episode']} on; error bars: Wilson 95 % intervals), with "
        "cumulative-Gaussian fits (binomial ML), against the mice of Soares et al. (2016) and "
        "the paper's robot. RMSE: the agents' curve interpolated at the mice's intervals."
    )


def body(results: Results) -> str:
    ps = results["psychometric"]
    rows = [
        {"x": x, "p": p, "n": n, "lo": c[0], "hi": c[1]}
        for x, p, n, c in zip(
            ps["intervals_s"], ps["p_long"], ps["n_trials"], ps["ci95"], strict=True
        )
    ]
    out = table_html(
        rows,
        [
            ("x", "interval [s]"),
            ("p", "P(Long)"),
            ("n", "choices"),
            ("lo", "95% low"),
            ("hi", "95% high"),
        ],
    )
    return out + (
        f"<p>Fit: PSE {ps['pse_s']:.3f} s, sigma {ps['sigma_s']:.3f} s, Weber fraction "
        f"{ps['weber_fraction']:.3f}; mice {ps['mouse']['pse_s']:.3f} s, "
        f"{ps['mouse']['weber_fraction']:.3f}; the paper's robot {ps['paper_robot']['pse_s']:.3f}"
        f" s, {ps['paper_robot']['weber_fraction']:.3f}. Per-agent PSE: "
        + ", ".join(f"{v:.2f}" for v in ps["pse_per_agent_s"])
        + " s.</p>"
    )


SECTION = Section(
    "5. Psychometric curves",
    body,
    Figure("psychometric", "Psychometric curves (paper figure fig:MS_8b)", caption, draw),
)

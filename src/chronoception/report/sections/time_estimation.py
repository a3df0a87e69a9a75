"""Result 2: elapsed-time estimation, 2-30 s (paper figure fig:time_estimate)."""

from __future__ import annotations

import numpy as np

from ..figures import column, estimate_band, label_axes, png_bytes, pyplot
from ..html import table_html
from ..section import Figure, Results, Section

__all__ = ["COLUMNS", "SECTION"]

#: the table's columns: (row field, header)
COLUMNS = [
    ("true_s", "true [s]"),
    ("mean_s", "mean [s]"),
    ("sd_s", "sd [s]"),
    ("cv", "CV"),
    ("rel_bias", "rel. bias"),
    ("rel_error_boot_se", "s.e."),
    ("crb_sd_s", "Cramer-Rao sd [s]"),
    ("coverage95", "95% coverage"),
    ("coverage95_boot_se", "s.e."),
    ("counting_clock_mean_s", "counting clock [s]"),
    ("n_trials", "trials"),
    ("paper_mean_s", "paper mean [s]"),
    ("paper_sd_s", "paper sd [s]"),
]

_COLOURS = {"ou": "tab:blue", "robot": "tab:green"}


def draw(results: Results) -> bytes:
    plt = pyplot()
    te = results["time_estimation"]
    blocks = [te] + [te[k] for k in ("other_world",) if k in te]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    hi = max(r["true_s"] for r in te["rows"])
    ax1.plot([0, hi], [0, hi], color="0.6", ls="--", lw=1, label="identity")
    for b in blocks:
        rows, world = b["rows"], b["world"]
        c = _COLOURS[world]
        estimate_band(ax1, rows, f"{world} world: mean estimate", f"{world}: +-1 sd", c)
        x, m, s = column(rows, "true_s"), column(rows, "mean_s"), column(rows, "sd_s")
        ax2.plot(x, s / m, "o-", color=c, label=f"{world}: CV of the estimate")
        ax2.plot(
            x,
            column(rows, "crb_sd_s") / x,
            "s--",
            color=c,
            alpha=0.6,
            ms=4,
            label=f"{world}: Cramer-Rao sd / tau",
        )
        if "efference_copy" in b:
            e = b["efference_copy"]["rows"]
            ex, em, es = column(e, "true_s"), column(e, "mean_s"), column(e, "sd_s")
            ax1.plot(ex, em, "^:", color=c, ms=4, label=f"{world}: efference copy, mean")
            ax2.plot(ex, es / em, "^:", color=c, ms=4, label=f"{world}: efference copy, CV")
    paper = [(r["true_s"], r["paper_mean_s"], r["paper_sd_s"]) for r in te["rows"]]
    paper = [p for p in paper if p[1] is not None and np.isfinite(p[1])]
    if paper:
        px, pm, ps = (np.array(v) for v in zip(*paper, strict=True))
        ax1.errorbar(px, pm, ps, fmt="x", color="tab:red", capsize=2, label="paper (mean +-1 sd)")
        ax2.plot(px, ps / pm, "x", color="tab:red", label="paper: CV")
    label_axes(
        ax1,
        "simulated interval [s]",
        "estimated interval [s]",
        "Estimated vs simulated interval",
        legend="upper left",
    )
    ax2.set_ylim(bottom=0)
    label_axes(
        ax2, "simulated interval [s]", "coefficient of variation", "Scalar property", legend="best"
    )
    return png_bytes(fig)


_SE_NOTE = (
    "<p class='note'>s.e.: standard errors by a bootstrap over the recordings the windows "
    "were cut from (windows of one recording share its room and how busy it was); "
    "- with a single recording.</p>"
)


#: the efference-copy table's columns (no Cramer-Rao bound for that model, no paper rows)
EFFERENCE_COLUMNS = [c for c in COLUMNS if c[0] not in ("crb_sd_s", "paper_mean_s", "paper_sd_s")]


def _efference(block: Results) -> str:
    """The library's default on a robot that knows its commands, beside the paper's model."""
    if "efference_copy" not in block:
        return ""
    e = block["efference_copy"]
    out = (
        f"<p>The same robot and protocol with the library's default for a robot whose "
        f"velocity commands are known: the scan-change model with efference copy "
        f"(all M = {e['n_sensors']} beams; calibrated on {e['calibration']['runs']} runs of "
        f"{e['calibration']['duration_s'] / e['calibration']['runs']:g} s of their own). "
        f"Time is read off how far the scans moved for the motion the commands ask "
        f"for; no timestamps or frame counts enter.</p>"
    )
    return out + table_html(e["rows"], EFFERENCE_COLUMNS)


def body(results: Results) -> str:
    te = results["time_estimation"]
    out = f"<p>World <code>{te['world']}</code>, M = {te['n_sensors']} sensors.</p>"
    out += table_html(te["rows"], COLUMNS) + _efference(te)
    if "other_world" in te:
        o = te["other_world"]
        out += f"<p>World <code>{o['world']}</code>, M = {o['n_sensors']} beams read ("
        out += f"{o['calibration'].get('n_beams_used', '?')} kept by the calibration).</p>"
        out += table_html(o["rows"], COLUMNS) + _efference(o)
    return out + _SE_NOTE


_CAPTION = (
    "Left: MAP estimate of the interval from N = 60 real frames (mean, band +-1 sd) "
    "against the simulated interval, with the paper's own table (its source, beside the "
    "figure). Right: coefficient of variation (constant = the scalar property) and the "
    "Cramer-Rao bound."
)


SECTION = Section(
    "2. Elapsed-time estimation",
    body,
    Figure(
        "time_estimation",
        "Elapsed-time estimation (paper figure fig:time_estimate)",
        _CAPTION,
        draw,
    ),
)

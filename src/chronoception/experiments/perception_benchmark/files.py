"""The benchmark's files: the figure, the CSV table and the JSON, each written atomically."""

from __future__ import annotations

import csv
import io as _io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...io import atomic_write_bytes, atomic_write_text, json_ready
from .coverage import coverage_summary
from .run import (
    ROW_FIELDS,
    TABLE_FIELDS,
    BenchmarkResult,
)

__all__ = ["benchmark_figure", "benchmark_table", "write_benchmark"]


# ----------------------------------------------------------------------------- figure
def benchmark_figure(rows: Sequence[dict[str, Any]]) -> bytes:
    """PNG: per estimator, mean relative error and 95 % coverage against the interval for
    every variant (matched: solid; held-out: dashed), with their bootstrap standard errors."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["estimator"] for r in rows if r["estimator"] != "counting"))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    # a held-out-only world (HELDOUT_SUITE) has no matched line to carry its label
    labelled = {r["variant"] for r in rows if r["matched"]}
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, max(len(variants), 2)))
    fig, axes = plt.subplots(
        2, max(len(names), 1), figsize=(4.2 * max(len(names), 1), 7.0), squeeze=False
    )
    for col, name in enumerate(names):
        for key, row_ax, label in (
            ("rel_error", axes[0, col], "mean relative error"),
            ("coverage95", axes[1, col], "95 % coverage"),
        ):
            for v, colour in zip(variants, colours, strict=False):
                for matched, style in ((True, "-"), (False, "--")):
                    cell = [
                        r
                        for r in rows
                        if r["estimator"] == name and r["variant"] == v and r["matched"] == matched
                    ]
                    if not cell:
                        continue
                    x = np.array([r["true_s"] for r in cell], dtype=np.float64)
                    y = np.array([r[key] for r in cell], dtype=np.float64)
                    e = np.array([r[f"{key}_boot_se"] for r in cell], dtype=np.float64)
                    row_ax.errorbar(
                        x * (1.0 + 0.02 * variants.index(v)),
                        y,
                        yerr=np.where(np.isfinite(e), e, 0.0),
                        fmt="o" + style,
                        ms=3,
                        lw=1,
                        color=colour,
                        label=v if matched or v not in labelled else None,
                    )
            row_ax.set_xscale("log")
            ticks = sorted({float(r["true_s"]) for r in rows})
            row_ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
            row_ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
            row_ax.set_xlabel("interval [s]")
            row_ax.set_ylabel(label)
            if key == "rel_error":
                row_ax.axhspan(-0.1, 0.1, color="0.9", zorder=0)
                row_ax.axhline(0, color="0.5", lw=0.8)
                # a robot that stood through a short window it was never calibrated to
                # stand in is judged several times too long: keep the scale readable
                row_ax.set_ylim(-0.5, 0.5)
                row_ax.set_title(f"{name} (error axis clipped at +-50 %)")
            else:
                row_ax.axhspan(0.90, 0.97, color="0.9", zorder=0)
                row_ax.set_ylim(0, 1.02)
    # one legend beside the panels: inside one, 40-odd worlds hide its lines
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(
            handles, labels, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7,
            ncol=2 if len(labels) > 24 else 1, title="world",
        )  # fmt: skip
    fig.suptitle("Perception benchmark: matched (solid) and held-out (dashed) calibrations")
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def benchmark_table(rows: Sequence[dict[str, Any]]) -> str:
    """CSV text of the rows, columns :data:`TABLE_FIELDS` (NaN as an empty cell)."""
    buf = _io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(TABLE_FIELDS)
    for row in rows:
        cells = []
        for k in TABLE_FIELDS:
            v = row[k]
            if isinstance(v, float):
                cells.append("" if not math.isfinite(v) else f"{v:.6g}")
            else:
                cells.append(str(v))
        writer.writerow(cells)
    return buf.getvalue()


def write_benchmark(result: BenchmarkResult, out_dir: Path) -> None:
    """``perception_benchmark.json`` (rows, estimates, fit times, config, the coverage read
    by its standard errors, :func:`.coverage.coverage_summary`; strict JSON, NaN as
    null), ``perception_benchmark.csv`` (the table) and ``perception_benchmark.png``,
    each written atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / "perception_benchmark.png", benchmark_figure(result.rows))
    atomic_write_text(out_dir / "perception_benchmark.csv", benchmark_table(result.rows))
    payload = {
        "row_fields": list(ROW_FIELDS),
        "rows": result.rows,
        "estimates": result.estimates,
        "fit_s": result.fit_s,
        "task_s": result.task_s,
        "config": result.config,
        "run_time_s": result.run_time_s,
        "between_world_log_bias_sd": result.between_world_log_bias_sd,
        "coverage_summary": coverage_summary(result.rows),
    }
    text = json.dumps(json_ready(payload), indent=1, default=str, allow_nan=False)
    atomic_write_text(out_dir / "perception_benchmark.json", text)

"""The benchmark's files: the figure, the CSV table, the Markdown tables and the JSON,
each written atomically."""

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

__all__ = ["benchmark_figure", "benchmark_markdown", "benchmark_table", "write_benchmark"]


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


# ----------------------------------------------------------------------------- markdown
MARKDOWN_CELL_KEY = (
    "Cells: mean error % (its bootstrap standard error) / CV / 95 % coverage (its "
    "bootstrap standard error) [share of windows flagged `outside_calibration`, when any]."
)


def _finite(v: Any) -> bool:
    # rows read back from the JSON carry NaN as null
    return isinstance(v, (int, float)) and math.isfinite(v)


def _percent(v: Any, fmt: str) -> str:
    return format(100.0 * v, fmt) if _finite(v) else "n/a"


def _number(v: Any, fmt: str) -> str:
    return format(v, fmt) if _finite(v) else "n/a"


def _markdown_cell(row: dict[str, Any]) -> str:
    text = (
        f"{_percent(row['rel_error'], '+.1f')} ({_percent(row['rel_error_boot_se'], '.1f')})"
        f" / {_number(row['cv'], '.3f')} / {_number(row['coverage95'], '.2f')}"
        f" ({_number(row['coverage95_boot_se'], '.2f')})"
    )
    share: Any = row.get("outside_calibration_share")
    if _finite(share) and round(100 * share) >= 1:
        text += f" [{100 * share:.0f}%]"
    return text


def _pairs(rows: Sequence[dict[str, Any]], matched: bool) -> list[tuple[str, str]]:
    """(calibrated_on, variant) in the rows' order, matched or held out."""
    return list(
        dict.fromkeys((r["calibrated_on"], r["variant"]) for r in rows if r["matched"] == matched)
    )


def _estimator_table(rows: Sequence[dict[str, Any]], name: str, matched: bool) -> list[str]:
    intervals = sorted({float(r["true_s"]) for r in rows})
    by_cell = {
        (r["calibrated_on"], r["variant"], float(r["true_s"])): r
        for r in rows
        if r["estimator"] == name and r["matched"] == matched
    }
    lines = [
        "| calibrated on -> tested on | " + " | ".join(f"{t:g} s" for t in intervals) + " |",
        "|---" * (len(intervals) + 1) + "|",
    ]
    for cal, variant in _pairs(rows, matched):
        cells = [by_cell.get((cal, variant, t)) for t in intervals]
        if all(c is None for c in cells):
            continue
        lines.append(
            f"| {cal} -> {variant} | "
            + " | ".join("" if c is None else _markdown_cell(c) for c in cells)
            + " |"
        )
    return lines


def benchmark_markdown(rows: Sequence[dict[str, Any]], comparison_s: float = 10.0) -> str:
    """Markdown tables of the rows: for every estimator with an interval, its matched and
    its held-out cells at every interval; then every estimator side by side at
    ``comparison_s`` (the interval nearest it in the rows), matched cells first."""
    names = list(dict.fromkeys(r["estimator"] for r in rows))
    lines = ["# Perception benchmark", "", MARKDOWN_CELL_KEY]
    for name in names:
        if name == "counting":  # a clock: no interval to tabulate
            continue
        for matched, title in ((True, "matched"), (False, "held out")):
            table = _estimator_table(rows, name, matched)
            if len(table) > 2:
                lines += ["", f"## {name}: {title}", "", *table]
    if rows:
        intervals = sorted({float(r["true_s"]) for r in rows})
        at = min(intervals, key=lambda t: (abs(t - comparison_s), t))
        lines += [
            "",
            f"## Every estimator at {at:g} s",
            "",
            "Cells: mean error % (its bootstrap standard error), CV, 95 % coverage.",
            "",
            "| calibrated on -> tested on | " + " | ".join(names) + " |",
            "|---" * (len(names) + 1) + "|",
        ]
        by_cell = {
            (r["calibrated_on"], r["variant"], r["estimator"]): r
            for r in rows
            if float(r["true_s"]) == at
        }
        for cal, variant in _pairs(rows, True) + _pairs(rows, False):
            found = [by_cell.get((cal, variant, name)) for name in names]
            if all(r is None for r in found):
                continue
            cells = [
                ""
                if r is None
                else f"{_percent(r['rel_error'], '+.1f')} "
                f"({_percent(r['rel_error_boot_se'], '.1f')}), cv {_number(r['cv'], '.2f')}"
                f", cov {_number(r['coverage95'], '.2f')}"
                for r in found
            ]
            lines.append(f"| {cal} -> {variant} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_benchmark(result: BenchmarkResult, out_dir: Path) -> None:
    """``perception_benchmark.json`` (rows, estimates, fit times, config, the coverage read
    by its standard errors, :func:`.coverage.coverage_summary`; strict JSON, NaN as
    null), ``perception_benchmark.csv`` (the table), ``perception_benchmark.md``
    (:func:`benchmark_markdown`) and ``perception_benchmark.png``, each written atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out_dir / "perception_benchmark.png", benchmark_figure(result.rows))
    atomic_write_text(out_dir / "perception_benchmark.csv", benchmark_table(result.rows))
    atomic_write_text(out_dir / "perception_benchmark.md", benchmark_markdown(result.rows))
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

"""Drawing helpers shared by the sections' figures (matplotlib, Agg backend).

Every figure is drawn from the results.json fields alone and saved without a timestamp
or version in its metadata, so the same results give the same PNG bytes in any process.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["column", "estimate_band", "label_axes", "label_number", "png_bytes", "pyplot"]


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (imported on first use: the CLI stays fast)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_bytes(fig: Any, dpi: int = 100) -> bytes:
    """The figure laid out (``tight_layout``) as PNG bytes; the figure is closed."""
    fig.tight_layout()
    buf = io.BytesIO()
    # no software version or timestamp in the metadata: the same results, the same bytes
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    pyplot().close(fig)
    return buf.getvalue()


def column(rows: Sequence[dict[str, Any]], key: str) -> NDArray[np.float64]:
    """One field of table rows as a float array (null -> NaN)."""
    return np.array([r[key] for r in rows], dtype=np.float64)


def estimate_band(
    ax: Any,
    rows: Sequence[dict[str, Any]],
    label: str,
    band_label: str,
    colour: str | None = None,
    alpha: float = 0.18,
) -> None:
    """Mean estimate against the true interval, with a +-1 sd band: the picture of a
    time-estimation table (rows of the time-estimation study: ``true_s``, ``mean_s``,
    ``sd_s``), used by the report and by ``robot-study``."""
    x, m, s = column(rows, "true_s"), column(rows, "mean_s"), column(rows, "sd_s")
    style = {} if colour is None else {"color": colour}
    ax.plot(x, m, "o-", label=label, **style)
    ax.fill_between(x, m - s, m + s, alpha=alpha, label=band_label, **style)


def label_number(value: float | None) -> str:
    """A number for a legend or title: two decimals, or "-" when missing."""
    return "-" if value is None or not np.isfinite(value) else f"{value:.2f}"


def label_axes(ax: Any, xlabel: str, ylabel: str, title: str, legend: str | None = None) -> None:
    """An axes' x label, y label and title, and the report's small legend at ``legend``
    (a matplotlib ``loc``: "best", "upper left", ...; None: no legend)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if legend is not None:
        ax.legend(fontsize=7, loc=legend)

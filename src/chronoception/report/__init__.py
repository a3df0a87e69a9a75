"""The reproduction report: figures (matplotlib, Agg) and one self-contained HTML page."""

from .figures import FIGURES, render_figures
from .html import build_report

__all__ = ["FIGURES", "build_report", "render_figures"]

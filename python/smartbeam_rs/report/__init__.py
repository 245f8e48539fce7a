"""Figures and documents of a reproduction run: PNG figures analogous to the paper's
Figures 3–19, the comparison table in Markdown and JSON, and a self-contained HTML
report embedding the figures."""

from .document import comparison_markdown, html_report, table_columns
from .figures import (
    plot_bode_magnitudes,
    plot_box_points,
    plot_free_end,
    plot_histogram,
    plot_load,
    plot_mode_shapes,
    plot_nodal_response,
    plot_sigma,
    plot_voltages,
)

__all__ = [
    "comparison_markdown",
    "html_report",
    "plot_bode_magnitudes",
    "plot_box_points",
    "plot_free_end",
    "plot_histogram",
    "plot_load",
    "plot_mode_shapes",
    "plot_nodal_response",
    "plot_sigma",
    "plot_voltages",
    "table_columns",
]

"""The comparison table as Markdown and as a self-contained HTML report."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

#: Columns of the comparison table: ``(key in a row dict, header, format)``.
TABLE_COLUMNS = (
    ("controller", "controller", "{}"),
    ("order", "order", "{}"),
    ("closed_loop_norm", "‖T_zw‖∞ (weighted)", "{:.4g}"),
    ("gamma", "γ", "{:.4g}"),
    ("design_time_s", "design time (s)", "{:.2f}"),
    ("load", "load", "{}"),
    ("peak_reduction_pct", "free-end peak reduction (%)", "{:.1f}"),
    ("rms_reduction_pct", "free-end RMS reduction (%)", "{:.1f}"),
    ("max_voltage_v", "max |V| (V)", "{:.3g}"),
)


def table_columns() -> tuple[tuple[str, str, str], ...]:
    """The table's columns: key, header, format."""
    return TABLE_COLUMNS


def format_cell(value, fmt: str) -> str:
    """A table cell: ``—`` for missing values, ``fmt`` otherwise."""
    if value is None:
        return "—"
    if isinstance(value, str):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return "—" if math.isnan(value) else "∞"
    return fmt.format(value)


def comparison_markdown(rows: list[dict]) -> str:
    """The comparison table in GitHub Markdown."""
    headers = [header.replace("|", "\\|") for _, header, _ in TABLE_COLUMNS]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in rows:
        cells = [format_cell(row.get(key), fmt) for key, _, fmt in TABLE_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def html_report(title: str, rows: list[dict], figures: list[tuple[str, Path]], notes: list[str]) -> str:
    """A self-contained HTML page: notes, the comparison table and the figures inlined."""
    head = "".join(f"<th>{html.escape(header)}</th>" for _, header, _ in TABLE_COLUMNS)
    body_rows = []
    for row in rows:
        cells = "".join(
            f"<td>{html.escape(format_cell(row.get(key), fmt))}</td>" for key, _, fmt in TABLE_COLUMNS
        )
        body_rows.append(f"<tr>{cells}</tr>")
    images = []
    for caption, path in figures:
        data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
        images.append(
            f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
    note_items = "".join(f"<li>{html.escape(note)}</li>" for note in notes)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 70rem; margin: 2rem auto; padding: 0 1rem; }}
table {{ border-collapse: collapse; font-size: 0.9rem; }}
th, td {{ border: 1px solid #bbb; padding: 0.25rem 0.5rem; text-align: right; }}
th {{ background: #eee; }}
figure {{ margin: 1.5rem 0; }} img {{ max-width: 100%; }}
figcaption {{ font-size: 0.85rem; color: #444; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<ul>{note_items}</ul>
<h2>Comparison</h2>
<table id="comparison"><thead><tr>{head}</tr></thead><tbody>
{"".join(body_rows)}
</tbody></table>
<h2>Figures</h2>
{"".join(images)}
</body></html>
"""

"""Markdown and terminal reports of run metrics.

``write_report`` writes ``report.md`` for one run: a title, a metrics table whose unit
column comes from the metric name's suffix (``_s``, ``_mps``, ``_mps2``, ``_m``, ...),
notes, and the plots embedded with links relative to the report.

``format_comparison_table`` / ``print_comparison_rich`` put several runs side by side
with the figures the paper reports, as Markdown or as a rich table. Both share one
column layout, so the terminal and the file never disagree.

Pure formatting: no metric is computed here.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from urllib.parse import quote

from rich.console import Console
from rich.table import Table

__all__ = [
    "format_comparison_table",
    "format_value",
    "print_comparison_rich",
    "unit_for_metric",
    "write_report",
]

REPORT_FILE_NAME = "report.md"

MetricValue = float | int | str | bool | list | dict | None

# Longest suffix first: "_mps2" must win over "_mps", "_mps" over "_s".
_UNIT_BY_SUFFIX: tuple[tuple[str, str], ...] = (
    ("_mps2", "m/s²"),
    ("_mps", "m/s"),
    ("_rad_s", "rad/s"),
    ("_rad", "rad"),
    ("_deg", "°"),
    ("_hz", "Hz"),
    ("_ms", "ms"),
    ("_pct", "%"),
    ("_m", "m"),
    ("_s", "s"),
)

SIGNIFICANT_DIGITS = 4
MISSING = "—"

# (key in a row, key of the paper's figure, column heading)
COMPARISON_METRICS: tuple[tuple[str, str, str], ...] = (
    ("avoidance_time_s", "paper_avoidance_time_s", "avoidance time (s)"),
    ("max_avoidance_speed_mps", "paper_max_avoidance_speed_mps", "max avoidance speed (m/s)"),
    ("max_tracking_error_m", "paper_max_tracking_error_m", "max tracking error (m)"),
)


def unit_for_metric(name: str) -> str:
    """Unit implied by a metric name's suffix; "" for counts and unitless names."""
    lower = name.lower()
    for suffix, unit in _UNIT_BY_SUFFIX:
        if lower.endswith(suffix):
            return unit
    return ""


def format_value(value: object) -> str:
    """Human rounding: ints exact, floats to 4 significant digits, lists/dicts per item."""
    if value is None:
        return MISSING
    if hasattr(value, "tolist") and not isinstance(value, str):
        value = value.tolist()  # numpy scalars and arrays -> Python numbers and lists
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return _format_float(float(value))
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {format_value(v)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def _format_float(x: float) -> str:
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    if x == 0.0:
        return "0"
    magnitude = math.floor(math.log10(abs(x)))
    if magnitude < -4 or magnitude >= 9:
        return f"{x:.{SIGNIFICANT_DIGITS}g}"
    decimals = max(0, SIGNIFICANT_DIGITS - 1 - magnitude)
    text = f"{x:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _md_cell(text: str) -> str:
    """Make text safe inside a Markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]], align: Sequence[str]) -> str:
    rule = {"l": ":---", "r": "---:", "c": ":---:"}
    lines = [
        "| " + " | ".join(_md_cell(h) for h in header) + " |",
        "| " + " | ".join(rule[a] for a in align) + " |",
    ]
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _plot_link(plot: Path, out_dir: Path) -> str:
    """Link to ``plot`` relative to the report in ``out_dir``, URL-quoted, '/' separated.

    A bare file name (no directory part) is taken to be inside ``out_dir``; any other
    relative path is relative to the working directory, as usual.
    """
    plot = Path(plot)
    if not plot.is_absolute() and plot.parent == Path("."):
        plot = out_dir / plot
    rel = os.path.relpath(plot.resolve(), out_dir.resolve())
    return quote(Path(rel).as_posix())


def write_report(
    out_dir: Path,
    *,
    scenario: str,
    method: str,
    metrics: Mapping[str, MetricValue],
    plots: Sequence[Path],
    notes: Sequence[str] = (),
) -> Path:
    """Write ``out_dir/report.md`` for one run and return its path.

    Metric units are derived from the names (see :func:`unit_for_metric`); values
    are rounded by :func:`format_value`. ``plots`` are embedded in the given order,
    alt text = file stem.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    parts = [
        f"# {scenario} — {method}\n",
        f"- scenario: `{scenario}`\n- method: `{method}`\n",
        "## Metrics\n",
    ]
    if metrics:
        rows = [[name, format_value(v), unit_for_metric(name)] for name, v in metrics.items()]
        parts.append(_md_table(["metric", "value", "unit"], rows, ["l", "r", "l"]))
    else:
        parts.append("_No metrics recorded._\n")
    if notes:
        parts.append("## Notes\n")
        parts.append("\n".join(f"- {note}" for note in notes) + "\n")
    if plots:
        parts.append("## Plots\n")
        for plot in plots:
            parts.append(f"![{Path(plot).stem}]({_plot_link(Path(plot), out_dir)})\n")
    path = out_dir / REPORT_FILE_NAME
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def _comparison_cells(rows: Sequence[Mapping[str, object]]) -> tuple[list[str], list[list[str]]]:
    """Header and cell text shared by the Markdown and rich renderings."""
    header = ["scenario", "method"] + [
        f"{title} ours / paper" for _, _, title in COMPARISON_METRICS
    ]
    body: list[list[str]] = []
    for row in rows:
        cells = [str(row["scenario"]), str(row["method"])]
        for ours_key, paper_key, _ in COMPARISON_METRICS:
            ours = format_value(row.get(ours_key))
            paper = format_value(row.get(paper_key))
            cells.append(f"{ours} / {paper}")
        body.append(cells)
    return header, body


def format_comparison_table(rows: Sequence[Mapping[str, object]]) -> str:
    """Markdown table of our metrics next to the paper's, one line per (scenario, method).

    Each row needs ``scenario``, ``method`` and the three metrics in
    :data:`COMPARISON_METRICS`; the ``paper_*`` figures are optional and shown as "—"
    when absent.
    """
    header, body = _comparison_cells(rows)
    return _md_table(header, body, ["l", "l"] + ["r"] * len(COMPARISON_METRICS))


def print_comparison_rich(
    rows: Sequence[Mapping[str, object]], console: Console | None = None
) -> Table:
    """Print the comparison table with rich (same columns as the Markdown one)."""
    header, body = _comparison_cells(rows)
    table = Table(title="ours vs paper", show_lines=False)
    for k, heading in enumerate(header):
        table.add_column(heading, justify="left" if k < 2 else "right", overflow="fold")
    for cells in body:
        table.add_row(*cells)
    (console or Console()).print(table)
    return table

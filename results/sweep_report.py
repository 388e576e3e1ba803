"""The files of a sweep: sweep.json, sweep.csv, summary.md (also printed), the
distribution plots and the failing worlds' list."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from results.writer import json_ready

CSV_FIELDS = (
    "collisions",
    "safety_violations",
    "completed",
    "stuck_at_end",
    "stuck_s",
    "filter_active_s",
    "infeasible_s",
    "max_tracking_error_m",
    "mean_tracking_error_m",
    "final_slot_error_m",
    "min_separation_m",
    "min_obstacle_clearance_m",
    "max_tracker_error_m",
    "max_tracker_error_near_m",
    "max_clearance_lost_m",
    "max_separation_lost_m",
    "avoidance_time_s",
    "vehicles",
    "obstacles",
    "moving_obstacles",
    "sim_time_s",
    "wall_time_s",
    "setup_time_s",
)
SUMMARY_ROWS = (
    ("worlds", "worlds", "{:.0f}"),
    ("collision-free", "collision_free_pct", "{:.1f} %"),
    ("zone-free", "zone_free_pct", "{:.1f} %"),
    ("completed", "completed_pct", "{:.1f} %"),
    ("stuck at the end", "stuck_pct", "{:.1f} %"),
    ("max tracking error, median", "tracking_error_median_m", "{:.3f} m"),
    ("max tracking error, p95", "tracking_error_p95_m", "{:.3f} m"),
    ("tracker error near a zone, max", "tracker_error_near_max_m", "{:.3f} m"),
    ("obstacle clearance lost to the tracker, max", "clearance_lost_max_m", "{:.3f} m"),
    ("separation lost to the trackers, max", "separation_lost_max_m", "{:.3f} m"),
    ("wall time", "wall_time_s", "{:.1f} s"),
    ("cost per vehicle-second", "ms_per_vehicle_second", "{:.2f} ms"),
    ("cost per vehicle-second and obstacle", "ms_per_vehicle_second_per_obstacle", "{:.2f} ms"),
)


def _fmt(fmt: str, value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return fmt.format(value)


def summary_markdown(summary: dict[str, Any], title: str) -> str:
    lines = [f"# {title}", "", "| | |", "| :--- | ---: |"]
    lines += [f"| {label} | {_fmt(fmt, summary.get(key))} |" for label, key, fmt in SUMMARY_ROWS]
    failing = summary.get("failing", [])
    lines += ["", f"Failing worlds ({len(failing)}):" if failing else "No failing world."]
    lines += [f"- {p}" for p in failing]
    return "\n".join(lines) + "\n"


def write_sweep_outputs(out_dir: Path, sweep: dict[str, Any], console: Console) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "sweep.json").write_text(json.dumps(json_ready(sweep), indent=2) + "\n")
    with (out_dir / "sweep.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scenario", "seed", *CSV_FIELDS])
        for row in sweep["worlds"]:
            m = row["metrics"]
            w.writerow([row["scenario"], row["seed"], *(m.get(k) for k in CSV_FIELDS)])
    s = sweep["summary"]
    rows = sweep["worlds"]
    first = rows[0]["metrics"] if rows else {}
    title = (
        f"sweep: {s['worlds']} worlds, {first.get('method', '?')}, "
        f"safety {'on' if first.get('safety') else 'off'}"
    )
    (out_dir / "summary.md").write_text(summary_markdown(s, title))
    (out_dir / "failing.txt").write_text("".join(f"{p}\n" for p in s.get("failing", [])))
    table = Table(title=title)
    table.add_column("")
    table.add_column("", justify="right")
    for label, key, fmt in SUMMARY_ROWS:
        table.add_row(label, _fmt(fmt, s.get(key)))
    Console().print(table)
    if s.get("failing"):
        Console().print("failing worlds:\n" + "\n".join(f"  {p}" for p in s["failing"]))
    _plots(out_dir, rows)


def _plots(out_dir: Path, rows: list[dict[str, Any]]) -> None:
    """Histograms of the per-world figures, and wall time against size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ms = [r["metrics"] for r in rows]

    def col(key: str) -> list[float]:
        return [float(m[key]) for m in ms if m.get(key) is not None]

    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, key, label in zip(
        axes.flat[:5],
        (
            "max_tracking_error_m",
            "min_obstacle_clearance_m",
            "min_separation_m",
            "stuck_s",
            "final_slot_error_m",
        ),
        (
            "max tracking error [m]",
            "min obstacle clearance [m]",
            "min separation [m]",
            "stuck time [s]",
            "final slot error [m]",
        ),
        strict=True,
    ):
        ax.hist(col(key), bins=30)
        ax.set_xlabel(label)
        ax.set_ylabel("worlds")
    ax = axes.flat[5]
    ax.scatter(
        [m["vehicles"] * m["sim_time_s"] for m in ms],
        col("wall_time_s"),
        c=[m["obstacles"] for m in ms],
        s=12,
    )
    ax.set_xlabel("vehicle-seconds")
    ax.set_ylabel("wall time [s] (colour: obstacles)")
    fig.tight_layout()
    fig.savefig(out_dir / "sweep_distributions.png", dpi=90)
    plt.close(fig)

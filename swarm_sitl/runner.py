"""`swarm-sitl run` and `swarm-sitl compare`: the whole swarm in one process.

The shell around the pure core: loads the scenario, drives `simulate` with a
progress bar, measures wall time, writes metrics.json, trajectory.npz, the
plots and report.md into the output folder.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from results.metrics import compute_metrics
from results.report import format_comparison_table, print_comparison_rich
from results.writer import json_ready, metric_params, write_outputs
from swarm_sitl.swarm import simulate
from world.scenario import Scenario, load_scenario


def run_one(
    scenario: str | Scenario,
    method: str,
    out_dir: Path | None,
    *,
    duration_s: float | None = None,
    plots: bool = True,
    console: Console | None = None,
    progress: bool = True,
    safety: bool = True,
) -> dict[str, Any]:
    """Simulate one scenario with one method, with or without the safety filter;
    write the outputs if out_dir is given."""
    scn = load_scenario(scenario) if isinstance(scenario, str) else scenario
    total = scn.duration_s if duration_s is None else duration_s
    console = console or Console(stderr=True)
    t0 = time.perf_counter()
    with Progress(
        TextColumn(f"[bold]{scn.name}[/] {method}{'' if safety else ' (safety off)'}"),
        BarColumn(),
        TextColumn("{task.completed:.1f}/{task.total:.0f} s sim"),
        TimeElapsedColumn(),
        console=console,
        disable=not progress,
        transient=True,
    ) as bar:
        task = bar.add_task("sim", total=total)
        last = [0.0]

        def tick(t_s: float) -> None:
            if t_s - last[0] >= 1.0:
                bar.update(task, completed=t_s)
                last[0] = t_s

        rec = simulate(scn, method, duration_s=total, progress=tick, safety=safety)
    wall = time.perf_counter() - t0
    traj = rec.trajectory(scn)
    metrics: dict[str, Any] = {"scenario": scn.name, "method": method, "safety": safety}
    metrics.update(compute_metrics(traj, metric_params(scn)).as_dict())
    metrics["wall_time_s"] = wall
    metrics["real_time_factor"] = metrics["sim_time_s"] / wall if wall > 0 else math.inf
    if out_dir is not None:
        write_outputs(out_dir, scn, method, traj, metrics, plots)
    return metrics


COMPARE_RUNS = (
    ("proposed", False, "proposed"),
    ("proposed", True, "proposed + filter"),
    ("apf", False, "apf"),
)
"""compare's rows: (method, safety filter, row label): the paper's law exactly,
the paper's law with the safety filter, and the APF baseline (as the paper's)."""


def compare(
    scenario: str,
    out_dir: Path | None,
    *,
    plots: bool = True,
    console: Console | None = None,
    safety: bool = True,
) -> list[dict[str, Any]]:
    """The paper's law, the law with the safety filter (unless `safety` is off)
    and APF on one scenario; the Table 2/3 comparison beside the paper's."""
    scn = load_scenario(scenario)
    console = console or Console()
    rows = []
    for method, filtered, label in COMPARE_RUNS:
        if filtered and not safety:
            continue
        folder = method + ("-filter" if filtered else "")
        sub = out_dir / folder if out_dir is not None else None
        m = run_one(scn, method, sub, plots=plots, safety=filtered)
        paper = scn.paper_results.get(method, {})
        row = dict(m)
        row["method"] = label
        for k, v in paper.items():
            row[f"paper_{k}"] = v
        rows.append(row)
    print_comparison_rich(rows, console)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "comparison.md").write_text(format_comparison_table(rows) + "\n")
        (out_dir / "comparison.json").write_text(json.dumps(json_ready(rows), indent=2) + "\n")
    return rows

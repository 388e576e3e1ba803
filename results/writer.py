"""The files of one run, written in one place: trajectory.npz, metrics.json,
the PNG plots and report.md (used by the in-process runner and the ground
station)."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from results.metrics import MetricParams
from results.plots import write_plots
from results.report import write_report
from results.trajectory import Trajectory
from world.scenario import Scenario


def metric_params(scn: Scenario) -> MetricParams:
    g = scn.formation
    return MetricParams(
        body_radius_m=scn.vehicle.airframe.body_radius_m,
        vehicle_prohibited_m=g.vehicle_zone.prohibited_m,
        obstacle_prohibited_m=g.obstacle_zone.prohibited_m,
        obstacle_avoidance_m=g.obstacle_zone.avoidance_m,
        tracking_start_s=scn.tracking_start_s,
    )


def json_ready(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_ready(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def write_outputs(
    out_dir: Path,
    scn: Scenario,
    method: str,
    traj: Trajectory,
    metrics: dict[str, Any],
    plots: bool = True,
    log: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True),
) -> dict[str, str]:
    """The files of one run: trajectory.npz and metrics.json first (the results
    themselves), then the PNG plots and report.md. A plot or the report that
    fails is named through `log` and returned ({file name: why}); it never
    loses the files before it, and never the other plots."""
    out_dir.mkdir(parents=True, exist_ok=True)
    traj.save(out_dir / "trajectory.npz")
    (out_dir / "metrics.json").write_text(json.dumps(json_ready(metrics), indent=2) + "\n")
    pngs: list[Path] = []
    failed: dict[str, str] = {}
    if plots:
        try:
            pngs, failed = write_plots(traj, out_dir, title=f"{scn.name} ({method})")
        except Exception as exc:  # a trajectory the plots cannot read at all
            failed["plots"] = f"{type(exc).__name__}: {exc}"
    paper = scn.paper_results.get(method, {})
    notes = [
        "Metric definitions: results/metrics.py (and README, 'Metrics').",
        "Disturbances are accelerations (m/s^2, rad/s^2): see paper-notes item 6.",
    ]
    if paper:
        notes.append(
            "Paper (Table 2/3): " + ", ".join(f"{k} = {v}" for k, v in sorted(paper.items()))
        )
    notes += [f"Not drawn: {name} ({why})" for name, why in failed.items()]
    try:
        write_report(
            out_dir, scenario=scn.name, method=method, metrics=metrics, plots=pngs, notes=notes
        )
    except Exception as exc:
        failed["report.md"] = f"{type(exc).__name__}: {exc}"
    for name, why in failed.items():
        log(f"swarm-sitl: {out_dir / name} not written: {why} (the run's results are)")
    return failed

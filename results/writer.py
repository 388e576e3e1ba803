"""The files of one run, written in one place: trajectory.npz, metrics.json,
the PNG plots and report.md (used by the in-process runner and the ground
station)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from results.metrics import MetricParams
from results.plots import write_plots
from results.report import write_report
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
    traj: Mapping[str, np.ndarray],
    metrics: dict[str, Any],
    plots: bool = True,
) -> None:
    """The files of one run: metrics.json, trajectory.npz, PNG plots, report.md."""
    out_dir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out_dir / "trajectory.npz", **traj)  # type: ignore[arg-type]
    (out_dir / "metrics.json").write_text(json.dumps(json_ready(metrics), indent=2) + "\n")
    pngs = write_plots(traj, out_dir, title=f"{scn.name} ({method})") if plots else []
    paper = scn.paper_results.get(method, {})
    notes = [
        "Metric definitions: results/metrics.py (and README, 'Metrics').",
        "Disturbances are accelerations (m/s^2, rad/s^2): see paper-notes item 6.",
    ]
    if paper:
        notes.append(
            "Paper (Table 2/3): " + ", ".join(f"{k} = {v}" for k, v in sorted(paper.items()))
        )
    write_report(
        out_dir, scenario=scn.name, method=method, metrics=metrics, plots=pngs, notes=notes
    )

"""The ground station's results: the trajectory rebuilt from the telemetry it
received, its metrics and the run's own figures (clock, latency, CPU, lost
vehicles, dropped input), written by results.writer."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from gcs.station import StationError
from results.metrics import compute_metrics
from results.writer import metric_params, write_outputs

if TYPE_CHECKING:
    from gcs.station import GroundStation


def write_station_results(gs: GroundStation, wall_time_s: float) -> dict[str, Any]:
    """metrics.json, trajectory.npz, plots and report.md from the telemetry."""
    until = gs.recorded_until_ms
    if gs.mission_t0 is not None and until is not None:
        gs.recorder.resample(round(gs.leader_period_s * 1000), until)
    # a vehicle lost during the mission is left out of the arrays and metrics
    traj = gs.recorder.trajectory(gs.scenario, until, vids=gs.active())
    metrics: dict[str, Any] = {
        "scenario": gs.scenario.name,
        "method": gs.method,
        "source": "mavlink telemetry",
    }
    failure = None
    try:
        metrics.update(compute_metrics(traj, metric_params(gs.scenario)).as_dict())
    except Exception as exc:  # e.g. no telemetry at all: the files still get written
        failure = f"the metrics could not be computed ({type(exc).__name__}: {exc})"
        metrics["error"] = failure
    metrics["wall_time_s"] = wall_time_s
    metrics["real_time_factor"] = (
        metrics.get("sim_time_s", 0.0) / wall_time_s if wall_time_s > 0 else math.inf
    )
    metrics["rejected_payloads"] = gs.rejected
    metrics["clock"] = "lockstep" if gs.mission_t0 is None else f"realtime x{gs.speed:g}"
    if gs.mission_t0 is not None:
        reports = gs.recorder.reports
        vals = [r for r in reports.values() if "LDR_P50" in r]
        metrics["leader_latency_p50_ms"] = max((r["LDR_P50"] for r in vals), default=math.nan)
        metrics["leader_latency_p99_ms"] = max((r["LDR_P99"] for r in vals), default=math.nan)
        metrics["max_clock_lag_ms"] = max(
            (r.get("LAG_MAX", math.nan) for r in vals), default=math.nan
        )
        if gs.realtime_wall_s:
            metrics["real_time_factor"] = gs.scenario.duration_s / gs.realtime_wall_s
        # each vehicle process's CPU share over the mission (every thread),
        # without start-up and landing: what a larger fleet would need per vehicle
        cpu = [r["CPU_PCT"] for r in vals if math.isfinite(r.get("CPU_PCT", math.nan))]
        metrics["vehicle_cpu_mean_pct"] = sum(cpu) / len(cpu) if cpu else math.nan
        metrics["vehicle_cpu_max_pct"] = max(cpu, default=math.nan)
        # how much CPU the whole host had left over the mission (None off Linux)
        metrics["host_cpu_idle_fraction"] = gs.host_idle
    metrics["bad_mavlink_datagrams"] = gs.hub.bad_datagrams
    metrics["dropped_mavlink"] = gs.hub.faults.as_dict()
    metrics["dropped_mavlink_total"] = gs.hub.faults.total
    metrics["lost_vehicles"] = {str(v): t for v, t in sorted(gs.lost.items())}
    metrics["landed"] = gs.landed
    metrics["signing_rejections"] = gs.hub.signing_rejections()
    phases = gs.phase_wall_s
    if phases is not None:
        # lockstep: wall time of each phase; the mission's is the clock's speed
        metrics["phase_wall_s"] = phases
        metrics["mission_real_time_factor"] = gs.scenario.duration_s / max(
            phases["mission"], 1e-9
        )
    if gs.out_dir is not None:
        write_outputs(gs.out_dir, gs.scenario, gs.method, traj, metrics, log=gs.log)
    if failure is not None:
        raise StationError(f"{failure}; trajectory.npz and metrics.json were written")
    return metrics


"""`swarm-sitl bench core`: speed of the pure core on this machine.

Prints the machine, vehicle-steps per second (physics steps of one vehicle,
control and formation included, as in a scenario), the wall time of each paper
scenario with the paper's law, the law with the safety filter and APF, the
filter's share of a vehicle tick (the extra wall time of the filtered run over
its total) and its ratio to the unfiltered run, and the nearest-point query cost
on 500 to 50,000 face meshes. All figures come from one run, so ratios between
them are fair.

Each scenario's three runs take turns, ROUNDS times (once with --quick), and
each figure is the fastest of its rounds: on a shared VM a run can be slowed by
a third by its neighbours, and the fastest round is the one least disturbed.
"""

from __future__ import annotations

import time
from typing import Any

from rich.console import Console
from rich.table import Table

from swarm_sitl.bench import machine_description
from swarm_sitl.bench.obstacles import bench_nearest_query, bench_scan_vs_tree
from swarm_sitl.swarm import simulate
from world.scenario import load_scenario

ROUNDS = 3
"""Turns of each scenario's three runs; the fastest of each is reported."""
METHODS = (
    ("proposed", False, "proposed"),
    ("proposed", True, "proposed + filter"),
    ("apf", False, "apf"),
)


def bench_core(quick: bool = False, console: Console | None = None) -> dict[str, object]:
    con = console or Console()
    con.print(f"[bold]swarm-sitl bench core[/] on {machine_description()}")
    results: dict[str, object] = {"machine": machine_description()}
    rounds = "one round" if quick else f"fastest of {ROUNDS} rounds"
    table = Table(title=f"paper scenarios, whole swarm in one process ({rounds})")
    for col in (
        "scenario",
        "method",
        "vehicles",
        "sim s",
        "wall s",
        "x real time",
        "vehicle-steps/s",
        "filter share",
        "x unfiltered",
    ):
        table.add_column(col, justify="right")
    runs = []
    for name in ("paper-static", "paper-dynamic"):
        scn = load_scenario(name)
        duration = 10.0 if quick else scn.duration_s
        best = [float("inf")] * len(METHODS)
        for _ in range(1 if quick else ROUNDS):
            for k, (method, safety, _label) in enumerate(METHODS):
                t0 = time.perf_counter()
                simulate(scn, method, duration_s=duration, safety=safety)
                best[k] = min(best[k], time.perf_counter() - t0)
        plain_s = best[0]
        for (_method, safety, label), wall in zip(METHODS, best, strict=True):
            share = ratio = ""
            if safety:
                share = f"{100.0 * max(0.0, wall - plain_s) / wall:.0f} %"
                ratio = f"{wall / plain_s:.2f}x"
            steps = scn.n_vehicles * duration * scn.vehicle.rates.physics_hz
            runs.append(
                {
                    "scenario": name,
                    "method": label,
                    "safety": safety,
                    "sim_s": duration,
                    "wall_s": wall,
                    "vehicle_steps_per_s": steps / wall,
                    "rounds": 1 if quick else ROUNDS,
                }
            )
            table.add_row(
                name,
                label,
                str(scn.n_vehicles),
                f"{duration:.0f}",
                f"{wall:.2f}",
                f"{duration / wall:.1f}",
                f"{steps / wall:,.0f}",
                share,
                ratio,
            )
    con.print(table)
    results["scenarios"] = runs
    q = Table(title="nearest surface point + signed distance, one query")
    for col in ("faces", "fcl median us", "fcl p99 us", "trimesh median us", "speed-up"):
        q.add_column(col, justify="right")
    rows = bench_nearest_query((500, 5000, 50000), n_queries=300 if quick else 2000)
    for r in rows:
        q.add_row(
            f"{r['n_faces']:,.0f}",
            f"{r['nearest_median_us']:.1f}",
            f"{r['nearest_p99_us']:.1f}",
            f"{r['trimesh_median_us']:.0f}",
            f"{r['trimesh_median_us'] / r['nearest_median_us']:.0f}x",
        )
    con.print(q)
    results["nearest_query"] = rows
    results["scan_vs_tree"] = _scan_table(con, quick)
    con.print(
        "Targets (issue 2): each paper scenario <= 5 s wall (>= 20x real time); "
        "nearest-point query < 20 us at 50,000 faces. Issue 16: the filtered run "
        "<= 1.3x the paper's law's wall time."
    )
    return results


def _scan_table(con: Console, quick: bool) -> list[dict[str, Any]]:
    """Print and return the scan-against-tree rows (swarm_sitl.bench.obstacles)."""
    g = Table(title="the generated shapes: a scan of every face against fcl's tree")
    for col in ("shape", "faces", "scan us", "fcl us", "speed-up"):
        g.add_column(col, justify="right")
    scans = bench_scan_vs_tree(n_queries=500 if quick else 5000, rounds=1 if quick else 3)
    for shape in scans:
        g.add_row(
            str(shape["shape"]),
            f"{shape['n_faces']:.0f}",
            f"{shape['scan_us']:.2f}",
            f"{shape['fcl_us']:.2f}",
            f"{shape['fcl_us'] / shape['scan_us']:.1f}x",
        )
    con.print(g)
    return scans

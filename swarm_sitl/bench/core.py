"""`swarm-sitl bench core`: speed of the pure core on this machine.

Prints the machine, vehicle-steps per second (physics steps of one vehicle,
control and formation included, as in a scenario), the wall time of each paper
scenario with the paper's law, the law with the safety filter and APF, the
filter's share of a vehicle tick (the extra wall time of the filtered run over
its total), and the nearest-point query cost on 500 to 50,000 face meshes. All
figures come from one run, so ratios between them are fair.
"""

from __future__ import annotations

import time

from rich.console import Console
from rich.table import Table

from swarm_sitl.bench import machine_description
from swarm_sitl.bench.obstacles import bench_nearest_query
from swarm_sitl.swarm import simulate
from world.scenario import load_scenario


def bench_core(quick: bool = False, console: Console | None = None) -> dict[str, object]:
    con = console or Console()
    con.print(f"[bold]swarm-sitl bench core[/] on {machine_description()}")
    results: dict[str, object] = {"machine": machine_description()}
    table = Table(title="paper scenarios, whole swarm in one process")
    for col in (
        "scenario",
        "method",
        "vehicles",
        "sim s",
        "wall s",
        "x real time",
        "vehicle-steps/s",
        "filter share",
    ):
        table.add_column(col, justify="right")
    runs = []
    for name in ("paper-static", "paper-dynamic"):
        scn = load_scenario(name)
        duration = 10.0 if quick else scn.duration_s
        plain_s = 0.0
        for method, safety, label in (
            ("proposed", False, "proposed"),
            ("proposed", True, "proposed + filter"),
            ("apf", False, "apf"),
        ):
            t0 = time.perf_counter()
            simulate(scn, method, duration_s=duration, safety=safety)
            wall = time.perf_counter() - t0
            share = ""
            if method == "proposed" and not safety:
                plain_s = wall
            elif safety:
                share = f"{100.0 * max(0.0, wall - plain_s) / wall:.0f} %"
            steps = scn.n_vehicles * duration * scn.vehicle.rates.physics_hz
            runs.append(
                {
                    "scenario": name,
                    "method": label,
                    "safety": safety,
                    "sim_s": duration,
                    "wall_s": wall,
                    "vehicle_steps_per_s": steps / wall,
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
    con.print(
        "Targets (issue 2): each paper scenario <= 5 s wall (>= 20x real time); "
        "nearest-point query < 20 us at 50,000 faces. Issue 16: the filtered run "
        "<= 1.3x the paper's law's wall time."
    )
    return results



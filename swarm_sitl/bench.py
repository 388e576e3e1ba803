"""`swarm-sitl bench core`: speed of the pure core on this machine.

Prints the machine, vehicle-steps per second (physics steps of one vehicle,
control and formation included, as in a scenario), the wall time of each paper
scenario with each method, and the nearest-point query cost on 500 to 50,000
face meshes. All figures come from one run, so ratios between them are fair.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from swarm_sitl.bench_obstacles import bench_nearest_query
from vehicle_sim.scenario import load_scenario
from vehicle_sim.swarm import simulate


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} logical cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}, {platform.system()} {platform.release()}"
    )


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
    ):
        table.add_column(col, justify="right")
    runs = []
    for name in ("paper-static", "paper-dynamic"):
        scn = load_scenario(name)
        duration = 10.0 if quick else scn.duration_s
        for method in ("proposed", "apf"):
            t0 = time.perf_counter()
            simulate(scn, method, duration_s=duration)
            wall = time.perf_counter() - t0
            steps = scn.n_vehicles * duration * scn.vehicle.rates.physics_hz
            runs.append(
                {
                    "scenario": name,
                    "method": method,
                    "sim_s": duration,
                    "wall_s": wall,
                    "vehicle_steps_per_s": steps / wall,
                }
            )
            table.add_row(
                name,
                method,
                str(scn.n_vehicles),
                f"{duration:.0f}",
                f"{wall:.2f}",
                f"{duration / wall:.1f}",
                f"{steps / wall:,.0f}",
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
        "nearest-point query < 20 us at 50,000 faces."
    )
    return results


def bench_sitl(quick: bool = False, console: Console | None = None) -> dict[str, object]:
    """Lockstep paper-dynamic with real processes beside the in-process run.

    The real-time part (largest swarm that holds real time) needs the real-time
    ground station, which is not built yet; this prints what is measured now.
    """
    import json
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from protocol.ports import free_port_offset

    con = console or Console()
    con.print(f"[bold]swarm-sitl bench sitl[/] on {machine_description()}")
    scn = load_scenario("paper-dynamic")
    duration = 20.0 if quick else scn.duration_s
    t0 = time.perf_counter()
    simulate(scn, "proposed", duration_s=duration)
    in_process_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        text = scn.source.read_text().replace(
            f"duration_s = {scn.duration_s}", f"duration_s = {duration}"
        )
        mesh_dir = scn.source.parent.parent / "meshes"
        text = text.replace('mesh = "', f'mesh = "{mesh_dir}/')
        path = Path(tmp) / "bench.toml"
        path.write_text(text)
        out = Path(tmp) / "out"
        cmd = [
            sys.executable,
            "-m",
            "swarm_sitl.cli",
            "launch",
            str(path),
            "--clock",
            "lockstep",
            "--out",
            str(out),
            "--port-offset",
            str(free_port_offset(scn.n_vehicles)),
        ]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        launch_s = time.perf_counter() - t0
        metrics = json.loads((out / "metrics.json").read_text())
    table = Table(title=f"paper-dynamic, {scn.n_vehicles} vehicles, {duration:.0f} s simulated")
    for col in ("run", "wall s", "x real time"):
        table.add_column(col, justify="right")
    table.add_row(
        "in-process (swarm-sitl run)", f"{in_process_s:.2f}", f"{duration / in_process_s:.1f}"
    )
    table.add_row(
        "lockstep, 5 processes, ground-station loop",
        f"{metrics['wall_time_s']:.2f}",
        f"{duration / metrics['wall_time_s']:.1f}",
    )
    table.add_row(
        "lockstep, whole launch incl. start-up, landing, plots",
        f"{launch_s:.2f}",
        f"{duration / launch_s:.1f}",
    )
    con.print(table)
    con.print(
        "Targets (issue 3): lockstep >= 5x real time with 4 vehicles; >= 32 vehicles in real time "
        "(real-time ground station not built yet)."
    )
    return {
        "in_process_s": in_process_s,
        "lockstep_loop_s": metrics["wall_time_s"],
        "launch_s": launch_s,
    }

"""`swarm-sitl sweep`: fly N random worlds (world.generate) in process, in parallel,
and measure them.

The unit of work is `fly_world`, a function of (seed, world index, method,
safety) that draws the world, writes it to a private temporary folder, loads it
with the same loader as `run`, flies it with `simulate` and returns the world's
files and its metrics. It needs no shared disk, so the same tasks run on a
process pool over this machine's cores (the default) or on a Dask cluster
(`--scheduler tcp://HOST:8786`, the optional `dask` extra) whose workers have
swarm-sitl installed. The client writes every world as a scenario TOML (and its
generated meshes) into DIR/worlds/, so any world can be replayed with `run` or
`launch` and watched in the browser, then the outputs (results.sweep_report).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from results.metrics import compute_metrics
from results.sweep_report import write_sweep_outputs
from results.writer import json_ready, metric_params
from swarm_sitl.swarm import simulate
from world.generate import GeneratedWorld, generate_world


class WorldTask(NamedTuple):
    seed: int
    world: int
    method: str
    safety: bool
    duration_s: float | None = None
    """Fly at most this long (None: the world's duration)."""


def write_world(world: GeneratedWorld, folder: Path) -> Path:
    """The world's scenario TOML and generated meshes (STL) in `folder`."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    for name, (vertices, faces) in world.meshes.items():
        trimesh.Trimesh(vertices, faces, process=False).export(folder / name)
    path = folder / f"{world.name}.toml"
    path.write_text(world.toml_text, encoding="utf-8")
    return path


def fly_world(task: WorldTask) -> dict[str, Any]:
    """Draw, fly and measure one world: {"world": GeneratedWorld, "metrics": ...}."""
    from world.scenario import load_scenario

    t0 = time.perf_counter()
    world = generate_world(task.seed, task.world)
    with tempfile.TemporaryDirectory(prefix="swarm-sitl-world-") as tmp:
        scn = load_scenario(str(write_world(world, Path(tmp))))
    t1 = time.perf_counter()
    duration = scn.duration_s if task.duration_s is None else min(task.duration_s, scn.duration_s)
    rec = simulate(scn, task.method, safety=task.safety, duration_s=duration)
    traj = rec.trajectory(scn)
    metrics: dict[str, Any] = {
        "scenario": scn.name,
        "method": task.method,
        "safety": task.safety,
    }
    metrics.update(compute_metrics(traj, metric_params(scn)).as_dict())
    metrics["wall_time_s"] = time.perf_counter() - t1
    metrics["setup_time_s"] = t1 - t0
    metrics["vehicles"] = scn.n_vehicles
    metrics["obstacles"] = len(scn.obstacles)
    metrics["moving_obstacles"] = sum(1 for o in scn.obstacles if any(o.motion.vel_enu_mps))
    metrics["trap_reasons"] = {str(k + 1): r for k, r in sorted(rec.trap_reasons.items())}
    return {"world": world, "metrics": json_ready(metrics)}


def _pool_results(tasks: list[WorldTask], workers: int) -> Iterator[dict[str, Any]]:
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(fly_world, t) for t in tasks]
        for fut in as_completed(futures):
            yield fut.result()


def _dask_results(tasks: list[WorldTask], scheduler: str) -> Iterator[dict[str, Any]]:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise RuntimeError(
            "--scheduler needs dask.distributed: pip install 'swarm-sitl[dask]'"
        ) from None
    with Client(scheduler, timeout="30s") as client:
        futures = client.map(fly_world, tasks, pure=False)
        for fut in dask_completed(futures):
            yield fut.result()


def run_sweep(
    worlds: int,
    seed: int,
    out_dir: Path,
    *,
    method: str = "proposed",
    safety: bool = True,
    duration_s: float | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    console: Console | None = None,
    results: Callable[[list[WorldTask]], Iterator[dict[str, Any]]] | None = None,
) -> dict[str, Any]:
    """Fly `worlds` worlds of seed `seed`; write DIR's files; return sweep.json's content."""
    console = console or Console(stderr=True)
    tasks = [WorldTask(seed, k, method, safety, duration_s) for k in range(worlds)]
    workers = workers or os.cpu_count() or 1
    if results is None:
        results = (
            (lambda ts: _dask_results(ts, scheduler))
            if scheduler
            else (lambda ts: _pool_results(ts, workers))
        )
    world_dir = out_dir / "worlds"
    world_dir.mkdir(parents=True, exist_ok=True)
    partial = (out_dir / "sweep.partial.jsonl").open("w")  # a stopped sweep keeps its worlds
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    with Progress(
        TextColumn(f"[bold]sweep[/] seed {seed} {method} safety {'on' if safety else 'off'}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[note]}"),
        TimeElapsedColumn(),
        console=console,
        disable=not progress,
    ) as bar:
        job = bar.add_task("worlds", total=len(tasks), note="")
        failures = 0
        for res in results(tasks):
            world: GeneratedWorld = res["world"]
            path = write_world(world, world_dir)
            m = res["metrics"]
            rows.append({"scenario": str(path), "seed": world.seed, "metrics": m})
            partial.write(json.dumps(json_ready(rows[-1])) + "\n")
            partial.flush()
            failures += int(bool(m["collisions"] or m["safety_violations"] or not m["completed"]))
            bar.update(job, advance=1, note=f"{failures} failing")
    partial.close()
    (out_dir / "sweep.partial.jsonl").unlink()
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: r["scenario"])
    sweep = {
        "worlds": rows,
        "summary": summarise(rows, wall, workers if not scheduler else None, scheduler),
    }
    write_sweep_outputs(out_dir, sweep, console)
    return sweep


def summarise(
    rows: list[dict[str, Any]], wall_s: float, workers: int | None, scheduler: str | None
) -> dict[str, Any]:
    """The sweep's figures (README 'Sweep'): shares of worlds, tracking error,
    wall time, and the cost model fitted over the worlds."""
    ms = [r["metrics"] for r in rows]
    n = len(ms)

    def pct(flag: Callable[[dict[str, Any]], bool]) -> float:
        return 100.0 * sum(1 for m in ms if flag(m)) / n if n else float("nan")

    track = np.asarray(
        [m["max_tracking_error_m"] for m in ms if m["max_tracking_error_m"] is not None]
    )
    def worst(key: str) -> float:
        """The largest over the worlds that measured it (0.0: none came near a
        zone; NaN: none measured it, or one measured NaN)."""
        got = np.asarray([m[key] for m in ms if m.get(key) is not None], dtype=float)
        return float(got.max()) if got.size else float("nan")

    fly = np.asarray([m["wall_time_s"] for m in ms])
    veh_s = np.asarray([m["vehicles"] * m["sim_time_s"] for m in ms])
    obst = np.asarray([m["obstacles"] for m in ms])
    cost: dict[str, float] = {}
    if n >= 3:
        # wall = a * vehicle-seconds + b * vehicle-seconds * obstacles (least squares)
        design = np.stack([veh_s, veh_s * obst], axis=1)
        (a, b), *_ = np.linalg.lstsq(design, fly, rcond=None)
        cost = {
            "ms_per_vehicle_second": 1e3 * float(a),
            "ms_per_vehicle_second_per_obstacle": 1e3 * float(b),
        }
    return {
        "worlds": n,
        "collision_free_pct": pct(lambda m: m["collisions"] == 0),
        "zone_free_pct": pct(lambda m: m["safety_violations"] == 0),
        "completed_pct": pct(lambda m: bool(m["completed"])),
        "stuck_pct": pct(lambda m: bool(m["stuck_at_end"])),
        "tracking_error_median_m": float(np.median(track)) if track.size else float("nan"),
        "tracking_error_p95_m": float(np.percentile(track, 95)) if track.size else float("nan"),
        "tracker_error_near_max_m": worst("max_tracker_error_near_m"),
        "clearance_lost_max_m": worst("max_clearance_lost_m"),
        "separation_lost_max_m": worst("max_separation_lost_m"),
        "wall_time_s": wall_s,
        "flight_time_sum_s": float(fly.sum()),
        "vehicle_seconds": float(veh_s.sum()),
        "workers": workers,
        "scheduler": scheduler,
        "failing": [
            r["scenario"]
            for r in rows
            if r["metrics"]["collisions"]
            or r["metrics"]["safety_violations"]
            or not r["metrics"]["completed"]
        ],
        **cost,
    }

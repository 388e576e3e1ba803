"""`swarm-sitl bench sitl`: lockstep paper-dynamic with real processes beside the
in-process run, then real-time launches of growing fleets and the largest that
holds real time, with the host's stalls set apart by an idle sleep probe, and the
browser view's cost (swarm_sitl.bench.web)."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from swarm_sitl.bench import machine_description
from swarm_sitl.bench.web import bench_web
from swarm_sitl.launch import cli_command
from swarm_sitl.swarm import simulate
from world.fleets import fleet_scenario_text
from world.scenario import Scenario, load_scenario


def bench_sitl(quick: bool = False, console: Console | None = None) -> dict[str, object]:
    """Lockstep paper-dynamic with real processes beside the in-process run,
    then real-time launches of growing fleets and the largest that holds real
    time (RTF >= 0.99 and no vehicle clock more than 50 ms behind)."""
    con = console or Console()
    con.print(f"[bold]swarm-sitl bench sitl[/] on {machine_description()}")
    scn = load_scenario("paper-dynamic")
    duration = 20.0 if quick else scn.duration_s
    in_process_s, launch_s, metrics = _bench_lockstep(scn, duration, con)
    phases = metrics.get("phase_wall_s", {})
    sizes = (4, 16) if quick else (4, 8, 16, 24, 32)
    runs = 1 if quick else 3
    rows = bench_realtime_scaling(sizes, 10.0 if quick else 15.0, con, runs=runs)
    best = largest_holding(rows)
    _print_largest(best, rows, con)
    web = bench_web(32, 100 if quick else 200, console=con)
    con.print(
        "Targets (issue 3): lockstep >= 5x real time with 4 vehicles; >= 32 vehicles in real time; "
        "the web view updating 32 vehicles at >= 20 Hz without slowing the simulation."
    )
    return {
        "in_process_s": in_process_s,
        "lockstep_loop_s": metrics["wall_time_s"],
        "lockstep_mission_s": phases.get("mission", math.nan),
        "launch_s": launch_s,
        "realtime": rows,
        "largest_realtime": best["vehicles"] if best is not None else 0,
        "web": web,
    }


def _bench_lockstep(
    scn: Scenario, duration: float, con: Console
) -> tuple[float, float, dict[str, Any]]:
    """paper-dynamic in one process, then as a lockstep launch of real
    processes; prints the table, returns (in-process s, launch s, its metrics)."""
    import json
    import subprocess
    import tempfile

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
        cmd = _launch_cmd(path, out, "lockstep", scn.n_vehicles)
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
    phases = metrics.get("phase_wall_s", {})
    if "mission" in phases:
        table.add_row(
            "lockstep, 5 processes, the mission's ticks",
            f"{phases['mission']:.2f}",
            f"{duration / phases['mission']:.1f}",
        )
    table.add_row(
        "lockstep, ground-station loop incl. arming and landing",
        f"{metrics['wall_time_s']:.2f}",
        f"{duration / metrics['wall_time_s']:.1f}",
    )
    table.add_row(
        "lockstep, whole launch incl. start-up, landing, plots",
        f"{launch_s:.2f}",
        f"{duration / launch_s:.1f}",
    )
    con.print(table)
    return in_process_s, launch_s, metrics


def _print_largest(
    best: dict[str, float] | None, rows: list[dict[str, float]], con: Console
) -> None:
    """The largest fleet that held real time, with the figures of its worst holding run."""
    if best is None:
        con.print("Largest swarm that holds real time: none of the sizes tried.")
    else:
        n = best["vehicles"]
        tally = _tally([r for r in rows if r["vehicles"] == n])
        con.print(
            f"Largest swarm that holds real time: {n:.0f} vehicles "
            f"({tally}; figures of its worst holding run), "
            f"CPU {best['cpu_per_vehicle_pct']:.1f} % of a core per vehicle "
            f"({best['mission_cpu_per_vehicle_pct']:.1f} % during the mission), leader latency "
            f"p50 {best['p50_ms']:.1f} ms / p99 {best['p99_ms']:.1f} ms."
        )


def _report_run(
    n: int, row: dict[str, float], run_no: int, runs: int, table: Table, con: Console
) -> None:
    """One real-time launch: its table row and its line."""
    table.add_row(
        str(n),
        f"{row['rtf']:.3f}",
        f"{row['lag_ms']:.0f}",
        f"{row['p50_ms']:.1f}",
        f"{row['p99_ms']:.1f}",
        f"{row['cpu_per_vehicle_pct']:.1f}",
        f"{row['mission_cpu_per_vehicle_pct']:.1f}",
        f"{row['host_idle_pct']:.0f}",
        "stall" if row["host_stall"] else "yes" if row["holds"] else "no",
    )
    con.print(
        f"{n} vehicles{f' (run {run_no})' if runs > 1 else ''}: "
        f"RTF {row['rtf']:.3f}, worst lag {row['lag_ms']:.0f} ms, "
        f"CPU/vehicle {row['cpu_per_vehicle_pct']:.1f} % "
        f"(mission {row['mission_cpu_per_vehicle_pct']:.1f} %); an idle 100 Hz "
        f"sleep loop beside it woke up to {row['probe_late_ms']:.0f} ms late"
        + (" (the host stalled: not counted)" if row["host_stall"] else "")
    )


def _counted(rows: list[dict[str, float]]) -> list[dict[str, float]]:
    """The runs that count: those in which the host did not stall (HOST_STALL_MS)."""
    return [r for r in rows if not r.get("host_stall")]


def _tally(size_rows: list[dict[str, float]]) -> str:
    """'held in k of m runs' (+ the launches the host's stalls voided)."""
    counted = _counted(size_rows)
    held = sum(int(r["holds"]) for r in counted)
    stalls = len(size_rows) - len(counted)
    return f"held in {held} of {len(counted)} runs" + (
        f", {stalls} more launched when the host stalled" if stalls else ""
    )


def largest_holding(rows: list[dict[str, float]]) -> dict[str, float] | None:
    """Of the largest size that holds, its holding run with the worst clock lag
    (None: no size holds)."""
    held = [r for r in _counted(rows) if r.get("size_holds", r["holds"]) and r["holds"]]
    if not held:
        return None
    n = max(r["vehicles"] for r in held)
    return max((r for r in held if r["vehicles"] == n), key=lambda r: r["lag_ms"])


def _launch_cmd(scenario: Path, out: Path, clock: str, n_vehicles: int) -> list[str]:
    """A benchmark launch: this swarm-sitl, free ports, no web view (the view's
    own cost is measured by bench_web)."""
    from protocol.ports import free_port_offset

    return [
        *cli_command(),
        "launch",
        str(scenario),
        "--clock",
        clock,
        "--out",
        str(out),
        "--port-offset",
        str(free_port_offset(n_vehicles)),
        "--no-web",
    ]


class SleepProbe:
    """A 100 Hz sleep loop on a thread of the (otherwise waiting) bench
    process: how late it wakes over the mission is how late the machine woke
    an idle loop then (scheduling, and the hypervisor on a VM), beside which
    a vehicle's clock lag can be read.

        with SleepProbe() as probe:
            ...  # probe.start_window() when the mission starts
        probe.worst_late_ms(duration_s)
    """

    def __init__(self, period_s: float = 0.01) -> None:
        import threading

        self.period_s = period_s
        self.samples: list[tuple[float, float]] = []
        """(monotonic wake-up time [s], lateness [ms])."""
        self.window_start_s: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sleep-probe", daemon=True)

    def _run(self) -> None:
        due = time.monotonic() + self.period_s
        while not self._stop.is_set():
            time.sleep(max(0.0, due - time.monotonic()))
            now = time.monotonic()
            self.samples.append((now, (now - due) * 1000.0))
            due = max(due + self.period_s, now)  # no catch-up burst

    def start_window(self) -> None:
        self.window_start_s = time.monotonic()

    def worst_late_ms(self, duration_s: float) -> float:
        """The worst lateness within `duration_s` of the window's start (NaN: no window)."""
        t0 = self.window_start_s
        if t0 is None:
            return math.nan
        return max((late for t, late in self.samples if t0 <= t <= t0 + duration_s), default=0.0)

    def __enter__(self) -> SleepProbe:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


HOST_STALL_MS = 50.0
"""A run during which the bench's idle sleep loop woke more than this late
(the real-time lag bound) saw the host stall: it cannot tell whether the fleet
holds, and is shown but not counted."""
MAX_LAUNCHES_PER_RUN = 2
"""Launches allowed per counted run of a size (host stalls are launched again)."""


def size_verdict(holds: list[bool], runs: int, launches: int = 0) -> bool | None:
    """Whether a fleet size holds real time after the counted runs so far
    (`holds`, without the host's stalls) and `launches` in all: it holds when a
    majority of `runs` counted runs held (True), not when a majority missed or
    the launches ran out first (False); None while that is undecided. One run
    decides a single-run size; with three, two equal results do."""
    need = runs // 2 + 1
    if sum(holds) >= need:
        return True
    if len(holds) - sum(holds) >= need or len(holds) >= runs:
        return False
    if launches >= MAX_LAUNCHES_PER_RUN * runs:
        return False
    return None


def _realtime_run(n: int, duration_s: float) -> tuple[dict[str, float], str]:
    """One real-time launch of an n-vehicle line formation: its row (RTF, worst
    clock lag, leader latency, CPU per vehicle, host idle, the sleep probe's
    lateness and whether it held), or a failed row and the launch's last lines."""
    import json
    import resource
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"fleet-{n}.toml"
        path.write_text(fleet_scenario_text(n, duration_s))
        out = Path(tmp) / "out"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        cmd = _launch_cmd(path, out, "realtime", n)
        with (
            SleepProbe() as probe,
            subprocess.Popen(
                cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
            ) as proc,
        ):
            assert proc.stdout is not None
            lines = []
            for line in proc.stdout:  # the mission starts with this line
                if "armed in formation mode" in line:
                    probe.start_window()
                lines.append(line)
            returncode = proc.wait()
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if returncode != 0:
            tail = "".join(lines).strip().splitlines()[-3:]
            return {"vehicles": n, "holds": 0.0, "failed": 1.0}, (
                f"exit {returncode}: {' / '.join(tail)}"
            )
        m = json.loads((out / "metrics.json").read_text())
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    row = {
        "vehicles": n,
        "rtf": m["real_time_factor"],
        "lag_ms": m["max_clock_lag_ms"],
        "p50_ms": m["leader_latency_p50_ms"],
        "p99_ms": m["leader_latency_p99_ms"],
        "cpu_per_vehicle_pct": 100.0 * cpu_s / m["wall_time_s"] / n,
        "mission_cpu_per_vehicle_pct": m.get("vehicle_cpu_mean_pct", math.nan),
        "host_idle_pct": (
            math.nan
            if m.get("host_cpu_idle_fraction") is None
            else 100.0 * m["host_cpu_idle_fraction"]
        ),
        "probe_late_ms": probe.worst_late_ms(duration_s),
    }
    row["holds"] = float(row["rtf"] >= 0.99 and row["lag_ms"] <= 50.0)
    row["host_stall"] = float(row["probe_late_ms"] > HOST_STALL_MS)
    return row, ""


def bench_realtime_scaling(
    sizes: tuple[int, ...] = (4, 8, 16, 24, 32),
    duration_s: float = 15.0,
    console: Console | None = None,
    runs: int = 1,
) -> list[dict[str, float]]:
    """Real-time launches of growing fleets: real-time factor, worst clock lag,
    leader latency and CPU per vehicle; a run holds when RTF >= 0.99 and its
    worst lag <= 50 ms. Each size is launched until `size_verdict` over `runs`
    decides it, a run in which the host stalled (`host_stall`, see
    HOST_STALL_MS) not counted; every launch is a row, with `size_holds` (the
    size's verdict) and `run` (1, 2, ...)."""
    con = console or Console()
    rows: list[dict[str, float]] = []
    table = Table(title=f"real-time launches, {duration_s:.0f} s each")
    for col in (  # short headers: nine columns in an 80-column terminal
        "vehicles",
        "RTF",
        "lag ms",
        "p50 ms",
        "p99 ms",
        "CPU %",
        "flying %",
        "idle %",
        "holds",
    ):
        table.add_column(col, justify="right")
    for n in sizes:
        size_rows: list[dict[str, float]] = []
        verdict: bool | None = None
        while verdict is None:
            row, failure = _realtime_run(n, duration_s)
            row["run"] = float(len(size_rows) + 1)
            size_rows.append(row)
            counted = [bool(r["holds"]) for r in _counted(size_rows)]
            verdict = size_verdict(counted, runs, len(size_rows))
            if failure:
                con.print(f"{n} vehicles: the launch failed ({failure})")
                table.add_row(str(n), "-", "-", "-", "-", "-", "-", "-", "failed")
                continue
            _report_run(n, row, len(size_rows), runs, table, con)
        for row in size_rows:
            row["size_holds"] = float(bool(verdict))
        if runs > 1:
            con.print(
                f"{n} vehicles {'hold' if verdict else 'do not hold'} real time: {_tally(size_rows)}"
            )
        rows += size_rows
    con.print(table)
    con.print(
        "lag: the worst vehicle clock lag; p50/p99: leader-to-vehicle zenoh latency "
        "(worst vehicle); CPU: the launch's whole CPU (start-up, landing, the ground "
        "station's share) per vehicle, % of a core; flying: each vehicle process's "
        "own over the mission, as it reports it (mean); idle: the whole machine's "
        "idle CPU share over the mission."
        + (
            f" A size holds when a majority of {runs} counted runs held; it is "
            "launched until that is decided. 'stall': the bench's idle 100 Hz sleep "
            f"loop woke over {HOST_STALL_MS:.0f} ms late in that run (the host, not "
            "the fleet), which is launched again and not counted."
            if runs > 1
            else ""
        )
    )
    return rows

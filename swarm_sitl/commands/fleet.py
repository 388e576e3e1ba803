"""`swarm-sitl vehicle`, `gcs` and `launch`: the processes that fly over the network.

`vehicle` is one simulated quadrotor speaking MAVLink 2 over UDP (its process
is vehicle_sim/node/); `gcs` is the ground station (gcs/station.py) with its
browser view; `launch` starts a ground station and one vehicle process per
vehicle of the scenario and watches them (swarm_sitl/launch.py).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from swarm_sitl import cli_args as ca
from swarm_sitl import cli_types as ct
from swarm_sitl.cli_args import Subparsers
from swarm_sitl.cli_checks import check_api_unsigned, checked_plan, out_dir


def add_vehicle(sub: Subparsers) -> None:
    v = sub.add_parser("vehicle", help="one simulated quadrotor speaking MAVLink 2 over UDP")
    v.add_argument(
        "--id", type=ct.vehicle_id, required=True, help="vehicle id = MAVLink system id (1..244)"
    )
    v.add_argument(
        "--start", type=ct.start_enu, default=(0.0, 0.0, 0.0), help="start position x,y,z ENU m"
    )
    v.add_argument("--home", type=ct.home, help="geodetic origin lat,lon,alt (deg, deg, m)")
    ca.add_port_offset_arg(v)
    v.add_argument(
        "--host",
        type=ct.ipv4,
        default="127.0.0.1",
        help="IPv4 address this vehicle binds (default 127.0.0.1)",
    )
    v.add_argument(
        "--gcs-host",
        type=ct.ipv4,
        help="IPv4 address of the ground station (its MAVLink port and zenoh router); "
        "default: --host",
    )
    v.add_argument(
        "--api-host",
        type=ct.ipv4,
        help="IPv4 address the API link (MAVSDK, MAVProxy) sends to; default: --host",
    )
    v.add_argument(
        "--fleet", type=ct.fleet, help="zenoh fleet name; without it the vehicle flies alone"
    )
    ca.add_clock_args(v, help_text=None)
    ca.add_signing_arg(v, "sign both links and accept only signed, fresh messages")
    ca.add_api_unsigned_arg(v)
    ca.add_link_args(v, "the vehicle")
    v.add_argument(
        "--safety",
        type=ct.safety_switch,
        default=None,
        metavar="on|off",
        help="the safety filter whatever the ground station says (default: as its "
        "scenario config says, on unless `gcs --safety off`)",
    )
    v.set_defaults(func=_cmd_vehicle)


def _cmd_vehicle(args: argparse.Namespace) -> int:
    from protocol.frames import Home
    from protocol.impair import Impairment
    from protocol.ports import PortPlan
    from swarm_sitl.port_check import bound_checked, vehicle_ports
    from vehicle_sim.node.cli import run_vehicle_cli

    key = ca.signing_key(args)
    impairment = (
        Impairment(args.link_loss, args.link_delay_ms / 1000.0, seed=args.link_seed)
        if ca.link_impaired(args)
        else None
    )
    home = Home(*args.home) if args.home else Home()
    plan = PortPlan(
        args.port_offset, host=args.host, gcs_host=args.gcs_host or "", api_host=args.api_host or ""
    )
    api_host = plan.vehicle_api_remote(args.id)[0]
    check_api_unsigned(args.api_unsigned_loopback, key is not None, plan.host, api_host)
    return bound_checked(
        vehicle_ports(plan, args.id),
        "vehicle",
        lambda: run_vehicle_cli(
            args.id,
            plan,
            args.fleet,
            args.clock,
            args.speed,
            home,
            args.start,
            signing_key=key,
            impairment=impairment,
            api_accepts_unsigned=args.api_unsigned_loopback,
            safety=args.safety,
        ),
    )


def add_gcs(sub: Subparsers) -> None:
    g = sub.add_parser("gcs", help="the ground station for a multi-process run")
    g.add_argument("scenario")
    ca.add_method_arg(g)
    g.add_argument("--out", help="output folder (default runs/SCENARIO-gcs)")
    ca.add_port_offset_arg(g)
    g.add_argument(
        "--host",
        type=ct.ipv4,
        default="127.0.0.1",
        help="IPv4 address for the MAVLink port and the zenoh router (0.0.0.0: every "
        "interface, for vehicles on other hosts)",
    )
    g.add_argument("--fleet", type=ct.fleet, help="zenoh fleet name (default fleetP, P the offset)")
    ca.add_clock_args(g)
    ca.add_signing_arg(g, "sign every command and accept only signed vehicle messages")
    ca.add_web_args(g)
    ca.add_safety_arg(g, "sent to the vehicles with the scenario")
    g.set_defaults(func=_cmd_gcs)


def _cmd_gcs(args: argparse.Namespace) -> int:
    import time

    from gcs.station import GroundStation, StationError
    from gcs.status import STATUS_FILE, StatusFile
    from protocol.ports import PortPlan
    from protocol.session import use_single_worker_runtime
    from swarm_sitl.port_check import bound_checked, station_ports
    from world.scenario import load_scenario

    # the router's work is many small samples: one worker thread keeps its
    # wake-ups off a machine that the vehicle processes share (a 32-vehicle
    # fleet on two cores holds real time this way, not with zenoh's pools)
    use_single_worker_runtime()
    key = ca.signing_key(args)
    scn = load_scenario(args.scenario)
    out = out_dir(args.out, Path("runs") / f"{Path(args.scenario).stem}-gcs")
    fleet = args.fleet or f"fleet{args.port_offset}"
    plan = checked_plan(PortPlan(args.port_offset, host=args.host), scn.n_vehicles)
    gs = bound_checked(
        station_ports(plan),
        "gcs",
        lambda: GroundStation.open(
            scn, args.method, plan, fleet, out, signing_key=key, safety=args.safety
        ),
    )
    if key is not None:
        print("gcs: MAVLink 2 signing: all sent is signed, unsigned input refused", flush=True)
    status = StatusFile(out / STATUS_FILE, args.clock, args.speed, scn.duration_s)
    web = _start_web(gs, args)
    t0 = time.perf_counter()
    try:
        with _gcs_progress(scn.duration_s, args.clock) as show:

            def progress(t_s: float) -> None:
                show(t_s)
                status.progress(t_s)

            if args.clock == "lockstep":
                gs.run_lockstep(progress=progress)
            else:
                gs.run_realtime(args.speed, progress=progress)
        status.phase("results")
        m = gs.write_results(time.perf_counter() - t0)
        status.phase("done", results_written=True)
        _print_gcs_results(out, m, args.clock)
        if web is not None and args.keep_open:
            status.phase("keep-open")
            web.keep_open()
    except StationError as exc:
        status.phase("failed", reason=str(exc))
        print(f"swarm-sitl gcs: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if web is not None:
            web.close()
        gs.close()
    return 0


def _start_web(gs: Any, args: argparse.Namespace) -> Any:
    """The browser view (gcs/web/view.py) unless --no-web; None if it cannot start."""
    if args.no_web:
        return None
    from gcs.web.view import start_web
    from protocol.ports import PortPlan

    port = args.web_port if args.web_port is not None else PortPlan(args.port_offset).web_port
    try:
        return start_web(gs, args.web_host, port, lockstep=args.clock == "lockstep")
    except (OSError, RuntimeError) as exc:
        print(f"gcs: web view not started ({exc}); flying without it", file=sys.stderr)
        return None


def _print_gcs_results(out: Path, m: dict[str, Any], clock: str) -> None:
    print(
        f"gcs: results in {out} (max tracking error {m['max_tracking_error_m']:.3f} m, "
        f"min separation {m['min_separation_m']:.3f} m, wall {m['wall_time_s']:.1f} s)",
        flush=True,
    )
    if clock == "realtime":
        print(
            f"gcs: real-time factor {m['real_time_factor']:.4f}; leader-to-vehicle zenoh latency "
            f"p50 {m['leader_latency_p50_ms']:.2f} ms, p99 {m['leader_latency_p99_ms']:.2f} ms "
            f"(worst vehicle); worst vehicle clock lag {m['max_clock_lag_ms']:.1f} ms",
            flush=True,
        )
        print(
            f"gcs: CPU per vehicle process over the mission {m['vehicle_cpu_mean_pct']:.1f} % "
            f"of a core (mean), {m['vehicle_cpu_max_pct']:.1f} % (max)"
            + (
                f"; the host {100.0 * m['host_cpu_idle_fraction']:.0f} % idle"
                if m.get("host_cpu_idle_fraction") is not None
                else ""
            ),
            flush=True,
        )


@contextlib.contextmanager
def _gcs_progress(total_s: float, clock: str) -> Iterator[Callable[[float], None]]:
    """Mission progress: a live bar (simulated time, real-time factor) on a
    terminal, a line every 10 s of simulated time otherwise (logs, CI)."""
    import time

    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    wall0 = time.perf_counter()
    if not console.is_terminal:
        next_s = [0.0]

        def line(t_s: float) -> None:
            if t_s + 1e-9 >= next_s[0]:
                rtf = t_s / max(time.perf_counter() - wall0, 1e-9)
                print(
                    f"gcs: t = {t_s:5.1f} / {total_s:.0f} s ({clock}, x{rtf:.2f} real time)",
                    flush=True,
                )
                next_s[0] += 10.0

        yield line
        return
    with Progress(
        TextColumn(f"[bold]gcs[/] {clock}"),
        BarColumn(),
        TextColumn("{task.completed:5.1f}/{task.total:.0f} s sim"),
        TextColumn("x{task.fields[rtf]:.2f} real time"),
        TimeElapsedColumn(),
        console=console,
    ) as bar:
        task = bar.add_task("mission", total=total_s, rtf=0.0)

        def update(t_s: float) -> None:
            rtf = t_s / max(time.perf_counter() - wall0, 1e-9)
            bar.update(task, completed=t_s, rtf=rtf)

        yield update


def add_launch(sub: Subparsers) -> None:
    from swarm_sitl.launch import EXIT_STATUS_TEXT

    la = sub.add_parser(
        "launch",
        help="ground station + one process per vehicle",
        description="The ground station and one process per vehicle. A child that ends "
        "early is named, with its signal or exit status and the mission time; after "
        "the ground station's end the vehicles fly their own failsafes (hold, land, "
        "disarm) before they are stopped.",
        epilog=EXIT_STATUS_TEXT,
    )
    la.add_argument("scenario")
    ca.add_method_arg(la)
    ca.add_clock_args(la)
    la.add_argument("--out", help="output folder (default runs/SCENARIO-launch)")
    ca.add_port_offset_arg(la)
    ca.add_signing_arg(la, "the ground station and every vehicle sign and require signatures")
    ca.add_api_unsigned_arg(la)
    ca.add_link_args(la, "every vehicle (seed S + vehicle id)")
    ca.add_web_args(la)
    ca.add_safety_arg(la, "sent to the vehicles with the scenario")
    la.set_defaults(func=_cmd_launch)


def _cmd_launch(args: argparse.Namespace) -> int:
    from swarm_sitl.launch import launch

    out = Path(args.out) if args.out else Path("runs") / f"{Path(args.scenario).stem}-launch"
    ca.signing_key(args)  # refused here, before any process starts
    # a launch binds loopback
    check_api_unsigned(
        args.api_unsigned_loopback, args.signing_key is not None, "127.0.0.1", "127.0.0.1"
    )
    key_file = Path(args.signing_key).resolve() if args.signing_key else None
    link: list[str] = []
    if ca.link_impaired(args):
        link = ["--link-loss", repr(args.link_loss), "--link-delay-ms", repr(args.link_delay_ms)]
    return launch(
        args.scenario,
        method=args.method,
        clock=args.clock,
        speed=args.speed,
        out=out,
        port_offset=args.port_offset,
        web_args=ca.web_argv(args),
        signing_key_file=key_file,
        link_args=link,
        link_seed=args.link_seed,
        safety=args.safety,
        api_unsigned_loopback=args.api_unsigned_loopback,
    )

"""The `swarm-sitl` command: one entry point, one subcommand per job.

Bad input (a broken scenario or mesh, a signing key file that cannot be used,
nonsense link settings, a value out of its range, a port in use) prints one
line naming the file, the field or the port and exits with status 2; no
traceback. The value types and their ranges are in swarm_sitl/cli_types.py,
the port check in swarm_sitl/port_check.py.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from swarm_sitl import cli_types as ct
from swarm_sitl.cli_checks import check_api_unsigned, checked_plan, out_dir
from swarm_sitl.cli_types import InputError
from world.scenario import ScenarioError, builtin_scenarios

EXIT_BAD_INPUT = 2
_duration, _ipv4, _triple = ct.duration, ct.ipv4, ct.start_enu
_probability, _milliseconds = ct.probability, ct.milliseconds


def _cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from swarm_sitl.runner import run_one

    out = out_dir(args.out, Path("runs") / f"{Path(args.scenario).stem}-{args.method}")
    m = run_one(
        args.scenario,
        args.method,
        out,
        duration_s=args.duration,
        plots=not args.no_plots,
        progress=not args.quiet,
        safety=args.safety,
    )
    con = Console()
    filt = "safety filter on" if args.safety else "safety filter off"
    con.print(f"[bold]{m['scenario']}[/] ({args.method}, {filt}) -> {out}")
    for key in (
        "avoidance_time_s",
        "max_avoidance_speed_mps",
        "max_tracking_error_m",
        "min_separation_m",
        "min_obstacle_clearance_m",
        "collisions",
        "safety_violations",
        "filter_active_s",
        "stuck_s",
        "completed",
        "sim_time_s",
        "wall_time_s",
    ):
        v = m[key]
        con.print(f"  {key:26s} {v:.3f}" if isinstance(v, float) else f"  {key:26s} {v}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from swarm_sitl.runner import compare

    out = out_dir(args.out, Path("runs") / f"{Path(args.scenario).stem}-compare")
    compare(args.scenario, out, plots=not args.no_plots, safety=args.safety)
    print(f"comparison written to {out}/comparison.md")
    return 0


def _add_safety_arg(p: argparse.ArgumentParser, note: str = "") -> None:
    p.add_argument(
        "--safety",
        type=ct.safety_switch,
        default=True,
        metavar="on|off",
        help="the safety filter onboard each vehicle (default on; off: the paper's law "
        "exactly)" + (f"; {note}" if note else ""),
    )


def _cmd_sweep(args: argparse.Namespace) -> int:
    from swarm_sitl.sweep import run_sweep

    tag = f"sweep-{args.seed}-{args.method}-{'on' if args.safety else 'off'}"
    out = Path(args.out) if args.out else Path("runs") / tag
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "inproc://")):
        raise InputError(f"--scheduler must be an address like tcp://HOST:8786, got {args.scheduler!r}")
    try:
        run_sweep(
            args.worlds,
            args.seed,
            out,
            method=args.method,
            safety=args.safety,
            duration_s=args.duration,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.quiet,
        )
    except (RuntimeError, OSError) as exc:
        raise InputError(str(exc)) from None
    print(f"sweep written to {out}/ (sweep.json, sweep.csv, summary.md, worlds/)")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from swarm_sitl.bench.core import bench_core

    if args.what == "core":
        bench_core(quick=args.quick)
        return 0
    if args.what == "sitl":
        from swarm_sitl.bench.sitl import bench_sitl

        bench_sitl(quick=args.quick)
        return 0
    print(f"unknown benchmark {args.what!r}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _signing_key(args: argparse.Namespace) -> bytes | None:
    """The key of --signing-key (protocol.signing.load_key), None without the flag."""
    if args.signing_key is None:
        return None
    from protocol.signing import SigningKeyError, load_key

    try:
        return load_key(args.signing_key)
    except SigningKeyError as exc:
        raise InputError(str(exc)) from None


def _link_impaired(args: argparse.Namespace) -> bool:
    """--link-loss or --link-delay-ms given (and refused with the lockstep clock)."""
    impaired = args.link_loss > 0.0 or args.link_delay_ms > 0.0
    if impaired and args.clock == "lockstep":
        raise InputError(
            "--link-loss and --link-delay-ms need --clock realtime: a lockstep vehicle "
            "waits for every clock tick, and a lost one is not sent again"
        )
    return impaired


def _add_signing_arg(p: argparse.ArgumentParser, who: str) -> None:
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help=f"MAVLink 2 signing: {who} (FILE: 32 raw bytes or 64 hex characters, mode "
        "600; see `swarm-sitl keygen`)",
    )


def _add_api_unsigned_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--api-unsigned-loopback",
        action="store_true",
        help="with --signing-key: the API link (MAVSDK's) also takes unsigned messages, "
        "which MAVSDK needs (it cannot sign); allowed only on an API link bound to "
        "127.0.0.1, so only this machine's processes reach it. It still signs what it "
        "sends and refuses wrongly signed and replayed messages; the ground-station "
        "link stays signed-only",
    )


def _add_link_args(p: argparse.ArgumentParser, who: str) -> None:
    p.add_argument(
        "--link-loss",
        type=ct.probability,
        default=0.0,
        metavar="P",
        help=f"drop each message {who} receives (zenoh and both MAVLink links) with "
        "probability P, 0 <= P < 1 (real time only)",
    )
    p.add_argument(
        "--link-delay-ms",
        type=ct.milliseconds,
        default=0.0,
        metavar="D",
        help=f"deliver what {who} receives D ms late (real time only)",
    )
    p.add_argument(
        "--link-seed",
        type=ct.seed,
        default=0,
        metavar="S",
        help="seed of the random drops, 0..2**32-1 (the same seed drops the same messages)",
    )


def _cmd_vehicle(args: argparse.Namespace) -> int:
    from protocol.frames import Home
    from protocol.impair import Impairment
    from protocol.ports import PortPlan
    from swarm_sitl.port_check import bound_checked, vehicle_ports
    from vehicle_sim.node.cli import run_vehicle_cli

    key = _signing_key(args)
    impairment = (
        Impairment(args.link_loss, args.link_delay_ms / 1000.0, seed=args.link_seed)
        if _link_impaired(args)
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
    key = _signing_key(args)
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


def _cmd_launch(args: argparse.Namespace) -> int:
    from swarm_sitl.launch import launch

    out = Path(args.out) if args.out else Path("runs") / f"{Path(args.scenario).stem}-launch"
    _signing_key(args)  # refused here, before any process starts
    # a launch binds loopback
    check_api_unsigned(
        args.api_unsigned_loopback, args.signing_key is not None, "127.0.0.1", "127.0.0.1"
    )
    key_file = Path(args.signing_key).resolve() if args.signing_key else None
    link: list[str] = []
    if _link_impaired(args):
        link = ["--link-loss", repr(args.link_loss), "--link-delay-ms", repr(args.link_delay_ms)]
    return launch(
        args.scenario,
        method=args.method,
        clock=args.clock,
        speed=args.speed,
        out=out,
        port_offset=args.port_offset,
        web_args=_web_argv(args),
        signing_key_file=key_file,
        link_args=link,
        link_seed=args.link_seed,
        safety=args.safety,
        api_unsigned_loopback=args.api_unsigned_loopback,
    )


def _cmd_keygen(args: argparse.Namespace) -> int:
    from protocol.signing import SigningKeyError, key_from_passphrase, write_key

    key = None
    if args.from_passphrase:
        passphrase = _read_passphrase()
        key = key_from_passphrase(passphrase)
    try:
        write_key(args.file, key)
    except SigningKeyError as exc:
        raise InputError(str(exc)) from None
    except OSError as exc:
        raise InputError(f"{args.file}: cannot write the key ({exc.strerror})") from None
    f = args.file
    print(f"wrote a MAVLink 2 signing key to {f} (mode 600); give the same file to every process:")
    print(f"  swarm-sitl launch SCENARIO --signing-key {f}")
    print(
        f"  swarm-sitl vehicle --id I --signing-key {f} / swarm-sitl gcs SCENARIO --signing-key {f}"
    )
    print(
        "pymavlink: conn.setup_signing(bytes.fromhex(open(" + repr(str(f)) + ").read()), "
        "sign_outgoing=True)"
    )
    if args.from_passphrase:
        print("MAVProxy: module load signing, then: signing key <the passphrase>")
    else:
        print(
            "MAVProxy takes a passphrase (its key is sha256(passphrase)): for MAVProxy, "
            "make the file with `swarm-sitl keygen FILE --from-passphrase`"
        )
    return 0


def _read_passphrase() -> str:
    """One line from stdin (a hidden prompt on a terminal): ASCII, no spaces, as
    MAVProxy's `signing key PASSPHRASE` takes it."""
    if sys.stdin.isatty():
        import getpass

        text = getpass.getpass("passphrase: ")
    else:
        text = sys.stdin.readline().rstrip("\r\n")
    if not text or not text.isascii() or not text.isprintable() or any(c.isspace() for c in text):
        raise InputError(
            "the passphrase must be one word of printable ASCII (as MAVProxy takes it)"
        )
    return text


def _web_argv(args: argparse.Namespace) -> list[str]:
    """The web flags of `launch`, passed on to its ground station."""
    if args.no_web:
        return ["--no-web"]
    out = ["--web-host", args.web_host]
    if args.web_port is not None:
        out += ["--web-port", str(args.web_port)]
    return out + (["--keep-open"] if args.keep_open else [])


def _add_web_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--web-host", default="127.0.0.1", help="address of the browser view (default 127.0.0.1)"
    )
    p.add_argument(
        "--web-port",
        type=ct.tcp_port,
        help="TCP port of the browser view (default 8080; not shifted by --port-offset)",
    )
    p.add_argument("--no-web", action="store_true", help="no browser view")
    p.add_argument(
        "--keep-open",
        action="store_true",
        help="after the mission (results written) keep the vehicles, links and view "
        "running until Ctrl-C",
    )


def _cmd_replay(args: argparse.Namespace) -> int:
    from protocol.ports import PortPlan
    from swarm_sitl.replay import ReplayError, serve_replay

    port = args.web_port if args.web_port is not None else PortPlan().web_port
    try:
        return serve_replay(
            Path(args.run_dir),
            host=args.web_host,
            port=port,
            speed=args.speed,
            scenario=args.scenario,
        )
    except ReplayError as exc:
        print(f"swarm-sitl replay: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _cmd_conform(args: argparse.Namespace) -> int:
    from swarm_sitl.conform.link import EndpointError
    from swarm_sitl.conform.run import conform

    try:
        return conform(
            args.endpoint,
            sysid=args.sysid,
            report=args.report,
            allow_flight=args.allow_flight,
            wait_s=args.wait,
            only=args.rule or (),
        )
    except EndpointError as exc:
        raise InputError(str(exc)) from None


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from world.scenario import load_scenario

    for name in builtin_scenarios():
        scn = load_scenario(name)
        print(
            f"{name:16s} {scn.n_vehicles} vehicles, {len(scn.obstacles)} obstacles, "
            f"{scn.duration_s:.0f} s  {scn.description}"
        )
    return 0


_PORT_OFFSET_HELP = (
    f"shift every port by this much (protocol.ports; {int(ct.port_offset.lo)}.."
    f"{int(ct.port_offset.hi)} keeps them all in 1024..65535)"
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-sitl",
        description="SITL ground station and simulator for quadrotor formation flight",
    )
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="simulate a scenario in one process and write results")
    r.add_argument("scenario", help="built-in name (paper-static, paper-dynamic) or .toml path")
    r.add_argument("--method", choices=("proposed", "apf"), default="proposed")
    r.add_argument("--out", help="output folder (default runs/SCENARIO-METHOD)")
    r.add_argument("--duration", type=ct.duration, help="override the scenario's duration [s]")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_safety_arg(r)
    r.set_defaults(func=_cmd_run)

    c = sub.add_parser("compare", help="run both methods; Table 2/3 beside the paper's")
    c.add_argument("scenario")
    c.add_argument("--out", help="output folder (default runs/SCENARIO-compare)")
    c.add_argument("--no-plots", action="store_true")
    _add_safety_arg(
        c, "on: three rows (the paper's law, the law with the safety filter, APF); off: the "
        "paper's two"
    )
    c.set_defaults(func=_cmd_compare)

    b = sub.add_parser("bench", help="benchmarks that print figures for this machine")
    b.add_argument("what", choices=("core", "sitl"))
    b.add_argument("--quick", action="store_true", help="shorter runs (for CI smoke)")
    b.set_defaults(func=_cmd_bench)

    v = sub.add_parser("vehicle", help="one simulated quadrotor speaking MAVLink 2 over UDP")
    v.add_argument(
        "--id", type=ct.vehicle_id, required=True, help="vehicle id = MAVLink system id (1..244)"
    )
    v.add_argument(
        "--start", type=ct.start_enu, default=(0.0, 0.0, 0.0), help="start position x,y,z ENU m"
    )
    v.add_argument("--home", type=ct.home, help="geodetic origin lat,lon,alt (deg, deg, m)")
    v.add_argument("--port-offset", type=ct.port_offset, default=0, help=_PORT_OFFSET_HELP)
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
    v.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime")
    v.add_argument("--speed", type=ct.speed, default=1.0, help="real-time factor (realtime clock)")
    _add_signing_arg(v, "sign both links and accept only signed, fresh messages")
    _add_api_unsigned_arg(v)
    _add_link_args(v, "the vehicle")
    v.add_argument(
        "--safety",
        type=ct.safety_switch,
        default=None,
        metavar="on|off",
        help="the safety filter whatever the ground station says (default: as its "
        "scenario config says, on unless `gcs --safety off`)",
    )
    v.set_defaults(func=_cmd_vehicle)

    g = sub.add_parser("gcs", help="the ground station for a multi-process run")
    g.add_argument("scenario")
    g.add_argument("--method", choices=("proposed", "apf"), default="proposed")
    g.add_argument("--out", help="output folder (default runs/SCENARIO-gcs)")
    g.add_argument("--port-offset", type=ct.port_offset, default=0, help=_PORT_OFFSET_HELP)
    g.add_argument(
        "--host",
        type=ct.ipv4,
        default="127.0.0.1",
        help="IPv4 address for the MAVLink port and the zenoh router (0.0.0.0: every "
        "interface, for vehicles on other hosts)",
    )
    g.add_argument("--fleet", type=ct.fleet, help="zenoh fleet name (default fleetP, P the offset)")
    g.add_argument(
        "--clock",
        choices=("realtime", "lockstep"),
        default="realtime",
        help="realtime: the wall clock (x --speed), to watch and fly with; lockstep: "
        "deterministic, as fast as the processes go",
    )
    g.add_argument("--speed", type=ct.speed, default=1.0, help="real-time factor")
    _add_signing_arg(g, "sign every command and accept only signed vehicle messages")
    _add_web_args(g)
    _add_safety_arg(g, "sent to the vehicles with the scenario")
    g.set_defaults(func=_cmd_gcs)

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
    la.add_argument("--method", choices=("proposed", "apf"), default="proposed")
    la.add_argument(
        "--clock",
        choices=("realtime", "lockstep"),
        default="realtime",
        help="realtime: the wall clock (x --speed), to watch and fly with; lockstep: "
        "deterministic, as fast as the processes go",
    )
    la.add_argument("--speed", type=ct.speed, default=1.0, help="real-time factor")
    la.add_argument("--out", help="output folder (default runs/SCENARIO-launch)")
    la.add_argument("--port-offset", type=ct.port_offset, default=0, help=_PORT_OFFSET_HELP)
    _add_signing_arg(la, "the ground station and every vehicle sign and require signatures")
    _add_api_unsigned_arg(la)
    _add_link_args(la, "every vehicle (seed S + vehicle id)")
    _add_web_args(la)
    _add_safety_arg(la, "sent to the vehicles with the scenario")
    la.set_defaults(func=_cmd_launch)

    sw = sub.add_parser("sweep", help="fly N random worlds in parallel and measure them")
    sw.add_argument(
        "--worlds", type=ct.world_count, default=200, help="how many worlds (default 200)"
    )
    sw.add_argument("--seed", type=ct.seed, default=1, help="the worlds' seed (default 1)")
    sw.add_argument("--method", choices=("proposed", "apf"), default="proposed")
    _add_safety_arg(sw)
    sw.add_argument(
        "--workers", type=ct.worker_count, help="processes of the local pool (default: every core)"
    )
    sw.add_argument(
        "--scheduler",
        metavar="tcp://HOST:8786",
        help="a Dask scheduler to run the worlds on (pip install 'swarm-sitl[dask]')",
    )
    sw.add_argument("--out", help="output folder (default runs/sweep-SEED-METHOD-safety)")
    sw.add_argument(
        "--duration", type=ct.duration, help="fly each world at most this long [s] (a smoke run)"
    )
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)

    kg = sub.add_parser("keygen", help="write a new MAVLink 2 signing key file (mode 600)")
    kg.add_argument("file", type=ct.new_file, help="the key file to create (never overwritten)")
    kg.add_argument(
        "--from-passphrase",
        action="store_true",
        help="the key is sha256(passphrase), as MAVProxy's `signing key PASSPHRASE`; the "
        "passphrase is read from stdin (a hidden prompt on a terminal)",
    )
    kg.set_defaults(func=_cmd_keygen)

    rp = sub.add_parser("replay", help="a recorded run in the browser view (time slider)")
    rp.add_argument("run_dir", help="folder of a run: its trajectory.npz (run, gcs or launch)")
    rp.add_argument(
        "--scenario",
        help="the run's scenario, for the communication graph and zones "
        "(default: the built-in named in metrics.json, if any)",
    )
    rp.add_argument("--web-host", default="127.0.0.1")
    rp.add_argument("--web-port", type=ct.tcp_port, help="TCP port (default 8080)")
    rp.add_argument(
        "--speed", type=ct.playback_speed, default=1.0, help="playback speed (x real time)"
    )
    rp.set_defaults(func=_cmd_replay)

    co = sub.add_parser("conform", help="run the MAVLink conformance rules against an autopilot")
    co.add_argument(
        "endpoint",
        help="udpin:HOST:PORT or udp:HOST:PORT (listen), udpout:HOST:PORT (send to), tcp:HOST:PORT",
    )
    co.add_argument(
        "--sysid", type=ct.system_id, help="the autopilot's system id (default: first heard)"
    )
    co.add_argument(
        "--report", type=ct.report_file, metavar="FILE.md", help="also write a Markdown report"
    )
    co.add_argument(
        "--allow-flight",
        action="store_true",
        help="also run the rules that arm, take off and fly (each ends landed and disarmed)",
    )
    co.add_argument(
        "--wait", type=ct.duration, default=10.0, metavar="S", help="wait S s for a heartbeat"
    )
    co.add_argument("--rule", action="append", metavar="ID", help="run only this rule (repeatable)")
    co.set_defaults(func=_cmd_conform)

    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ScenarioError, InputError) as exc:
        print(f"swarm-sitl: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("swarm-sitl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

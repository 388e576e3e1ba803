"""`swarm-sitl bench`, `keygen`, `replay` and `conform`: the tools around a flight.

bench prints this machine's figures (swarm_sitl/bench/); keygen writes a
MAVLink 2 signing key; replay shows a recorded run in the browser view;
conform runs the MAVLink conformance rules against any autopilot
(swarm_sitl/conform/).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarm_sitl import cli_types as ct
from swarm_sitl.cli_args import EXIT_BAD_INPUT, Subparsers
from swarm_sitl.cli_types import InputError


def add_bench(sub: Subparsers) -> None:
    b = sub.add_parser("bench", help="benchmarks that print figures for this machine")
    b.add_argument("what", choices=("core", "sitl"))
    b.add_argument("--quick", action="store_true", help="shorter runs (for CI smoke)")
    b.set_defaults(func=_cmd_bench)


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


def add_keygen(sub: Subparsers) -> None:
    kg = sub.add_parser("keygen", help="write a new MAVLink 2 signing key file (mode 600)")
    kg.add_argument("file", type=ct.new_file, help="the key file to create (never overwritten)")
    kg.add_argument(
        "--from-passphrase",
        action="store_true",
        help="the key is sha256(passphrase), as MAVProxy's `signing key PASSPHRASE`; the "
        "passphrase is read from stdin (a hidden prompt on a terminal)",
    )
    kg.set_defaults(func=_cmd_keygen)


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


def add_replay(sub: Subparsers) -> None:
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


def add_conform(sub: Subparsers) -> None:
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

"""Options shared by several `swarm-sitl` subcommands, and their meaning.

One function per option group (the safety switch, signing, the API link's
unsigned exception, impaired links, the browser view, method and clock), so a
flag reads and behaves the same in `run`, `gcs`, `launch`, `vehicle` and
`sweep`. The value types and their ranges are in swarm_sitl/cli_types.py.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from protocol.run_modes import DEFAULT_CLOCK, DEFAULT_METHOD
from swarm_sitl import cli_types as ct
from swarm_sitl.cli_types import InputError

if TYPE_CHECKING:
    Subparsers = argparse._SubParsersAction[argparse.ArgumentParser]
else:
    Subparsers = Any
"""What `add_subparsers()` returns; each subcommand module adds its parser to it."""

EXIT_BAD_INPUT = 2
"""The exit status of bad input: one line naming the file, field or port."""

PORT_OFFSET_HELP = (
    f"shift every port by this much (protocol.ports; {int(ct.port_offset.lo)}.."
    f"{int(ct.port_offset.hi)} keeps them all in 1024..65535)"
)

CLOCK_HELP = (
    "realtime: the wall clock (x --speed), to watch and fly with; lockstep: "
    "deterministic, as fast as the processes go"
)


def add_method_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", type=ct.method, metavar="{proposed,apf}", default=DEFAULT_METHOD)


def add_clock_args(p: argparse.ArgumentParser, help_text: str | None = CLOCK_HELP) -> None:
    """--clock and --speed (the real-time factor)."""
    p.add_argument(
        "--clock",
        type=ct.clock,
        metavar="{realtime,lockstep}",
        default=DEFAULT_CLOCK,
        help=help_text,
    )
    p.add_argument("--speed", type=ct.speed, default=1.0, help="real-time factor (realtime clock)")


def add_port_offset_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port-offset", type=ct.port_offset, default=0, help=PORT_OFFSET_HELP)


def add_safety_arg(p: argparse.ArgumentParser, note: str = "") -> None:
    p.add_argument(
        "--safety",
        type=ct.safety_switch,
        default=True,
        metavar="on|off",
        help="the safety filter onboard each vehicle (default on; off: the paper's law "
        "exactly)" + (f"; {note}" if note else ""),
    )


def add_signing_arg(p: argparse.ArgumentParser, who: str) -> None:
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help=f"MAVLink 2 signing: {who} (FILE: 32 raw bytes or 64 hex characters, mode "
        "600; see `swarm-sitl keygen`)",
    )


def signing_key(args: argparse.Namespace) -> bytes | None:
    """The key of --signing-key (protocol.signing.load_key), None without the flag."""
    if args.signing_key is None:
        return None
    from protocol.signing import SigningKeyError, load_key

    try:
        return load_key(args.signing_key)
    except SigningKeyError as exc:
        raise InputError(str(exc)) from None


def add_api_unsigned_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--api-unsigned-loopback",
        action="store_true",
        help="with --signing-key: the API link (MAVSDK's) also takes unsigned messages, "
        "which MAVSDK needs (it cannot sign); allowed only on an API link bound to "
        "127.0.0.1, so only this machine's processes reach it. It still signs what it "
        "sends and refuses wrongly signed and replayed messages; the ground-station "
        "link stays signed-only",
    )


def add_link_args(p: argparse.ArgumentParser, who: str) -> None:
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


def link_impaired(args: argparse.Namespace) -> bool:
    """--link-loss or --link-delay-ms given (and refused with the lockstep clock)."""
    impaired = args.link_loss > 0.0 or args.link_delay_ms > 0.0
    if impaired and args.clock == "lockstep":
        raise InputError(
            "--link-loss and --link-delay-ms need --clock realtime: a lockstep vehicle "
            "waits for every clock tick, and a lost one is not sent again"
        )
    return impaired


def add_web_args(p: argparse.ArgumentParser) -> None:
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


def web_argv(args: argparse.Namespace) -> list[str]:
    """The web flags of `launch`, passed on to its ground station."""
    if args.no_web:
        return ["--no-web"]
    out = ["--web-host", args.web_host]
    if args.web_port is not None:
        out += ["--web-port", str(args.web_port)]
    return out + (["--keep-open"] if args.keep_open else [])

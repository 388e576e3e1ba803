"""The checks a subcommand makes after parsing and before it starts anything:
each raises InputError (one line, exit status 2) for a start-up mistake that
argparse's value types (swarm_sitl/cli_types.py) cannot see alone."""

from __future__ import annotations

import ipaddress
from pathlib import Path

from protocol.ports import PortPlan
from swarm_sitl.cli_types import InputError


def out_dir(given: str | None, default: Path) -> Path:
    """The output folder (created), or InputError naming why it cannot be."""
    out = Path(given) if given else default
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    return out


def checked_plan(plan: PortPlan, n_vehicles: int) -> PortPlan:
    """`plan` if its ports for `n_vehicles` are in range and distinct, else InputError
    (e.g. the zenoh port on the web view's 8080)."""
    try:
        plan.check(n_vehicles)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return plan


def check_api_unsigned(wanted: bool, has_key: bool, bind_host: str, send_host: str) -> None:
    """--api-unsigned-loopback: only with a key, and only for an API link that
    binds and sends on loopback (no other machine can reach it)."""
    if not wanted:
        return
    if not has_key:
        raise InputError(
            "--api-unsigned-loopback needs --signing-key (without a key every link "
            "takes unsigned messages anyway)"
        )
    for what, host in (("binds", bind_host), ("sends to", send_host)):
        if not ipaddress.IPv4Address(host).is_loopback:
            raise InputError(
                f"--api-unsigned-loopback: the API link {what} {host}, not a loopback "
                "address; unsigned messages are taken only on a link no other machine "
                "can reach (--host and --api-host 127.0.0.1)"
            )

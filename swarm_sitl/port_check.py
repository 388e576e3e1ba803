"""Which port of a run is taken, and by whom: the start-up check of `launch`,
`gcs` and `vehicle`.

Before a launch starts any child, and before the ground station or a vehicle
binds, every port it is about to bind is bound once and released (as
protocol.ports.free_port_offset does), so a port already in use is named in
one line instead of ending in a zenoh or socket traceback:

    UDP port 14550 (ground-station MAVLink) is in use by pid 1234 (swarm-sitl gcs
    paper-dynamic ...); pick other ports with --port-offset N, e.g. 100 (see
    swarm-sitl launch --help)

Who holds a port is read from /proc (Linux): the socket's inode in
/proc/net/{udp,tcp}[6], then the process whose /proc/PID/fd links to it. Where
/proc cannot tell (another user's process, another network namespace, not
Linux), the line says the port is in use and nothing more.

Not checked: the web view's TCP port (a busy one means "web view not
started" and the mission flies on: not a start-up mistake) and the MAVSDK
ports a vehicle sends to (a client is meant to hold those).
"""

from __future__ import annotations

import errno
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from protocol.ports import DEFAULT_OFFSET_CANDIDATES, PortPlan, PortUse, first_unbindable
from swarm_sitl.cli_types import InputError

T = TypeVar("T")
PROC = Path("/proc")
TCP_LISTEN = "0A"
COMMAND_CHARS = 100


@dataclass(frozen=True)
class Holder:
    pid: int
    command: str


def role_label(role: str) -> str:
    """A PortUse role in words: "gcs" -> "ground-station MAVLink"."""
    if role == "gcs":
        return "ground-station MAVLink"
    if role == "zenoh":
        return "zenoh router"
    if role == "web":
        return "web view"
    words = role.split()
    if len(words) >= 3 and words[0] == "vehicle":
        link = {"api": "API link", "gcs": "ground-station link"}.get(words[2], words[2])
        return f"vehicle {words[1]} {link}"
    return role


def station_ports(plan: PortPlan) -> list[PortUse]:
    """What the ground station binds: its MAVLink UDP port and the zenoh router's TCP port."""
    return [
        PortUse("gcs", "udp", plan.host, plan.gcs_port),
        PortUse("zenoh", "tcp", plan.host, plan.zenoh_port),
    ]


def vehicle_ports(plan: PortPlan, vid: int) -> list[PortUse]:
    """What vehicle `vid` binds: its API and ground-station links (UDP)."""
    return [
        PortUse(f"vehicle {vid} api local", "udp", *plan.vehicle_api_local(vid)),
        PortUse(f"vehicle {vid} gcs local", "udp", *plan.vehicle_gcs_local(vid)),
    ]


def launch_ports(plan: PortPlan, n_vehicles: int) -> list[PortUse]:
    """Every port a launch of `n_vehicles` binds (the web view's aside)."""
    uses = station_ports(plan)
    for vid in range(1, n_vehicles + 1):
        uses += vehicle_ports(plan, vid)
    return uses


def socket_inodes(table: str, port: int, tcp: bool) -> set[int]:
    """Inodes of the sockets bound to local `port` in one /proc/net/{udp,tcp}[6]
    table (for TCP, listening ones only)."""
    found: set[int] = set()
    for line in table.splitlines()[1:]:
        # sl local_address rem_address st tx:rx tr:when retrnsmt uid timeout inode
        fields = line.split()
        if len(fields) < 10 or ":" not in fields[1]:
            continue
        try:
            local_port = int(fields[1].rsplit(":", 1)[1], 16)
            inode = int(fields[9])
        except ValueError:
            continue
        if local_port == port and inode and (not tcp or fields[3] == TCP_LISTEN):
            found.add(inode)
    return found


def short_command(argv: Sequence[str]) -> str:
    """A process's command line for one line of text: `python -m swarm_sitl.cli X`
    as `swarm-sitl X`, cut to COMMAND_CHARS."""
    words = list(argv)
    if "swarm_sitl.cli" in words:
        words = ["swarm-sitl", *words[words.index("swarm_sitl.cli") + 1 :]]
    elif words:
        words[0] = os.path.basename(words[0])
    text = " ".join(words)
    return text if len(text) <= COMMAND_CHARS else text[: COMMAND_CHARS - 3] + "..."


def holder_of(proto: str, port: int) -> Holder | None:
    """The process holding local `port` (UDP, or a TCP listener), if /proc tells."""
    inodes: set[int] = set()
    for table in (proto, proto + "6"):
        try:
            text = (PROC / "net" / table).read_text()
        except OSError:
            continue
        inodes |= socket_inodes(text, port, proto == "tcp")
    if not inodes:
        return None
    links = {f"socket:[{i}]" for i in inodes}
    try:
        entries = [e for e in os.listdir(PROC) if e.isdigit()]
    except OSError:
        return None
    for entry in entries:
        fd_dir = PROC / entry / "fd"
        try:
            fds = os.listdir(fd_dir)
        except OSError:
            continue  # gone, or another user's
        for fd in fds:
            try:
                if os.readlink(fd_dir / fd) not in links:
                    continue
                raw = (PROC / entry / "cmdline").read_bytes()
            except OSError:
                continue
            argv = [w.decode(errors="replace") for w in raw.split(b"\0") if w]
            return Holder(int(entry), short_command(argv))
    return None


def suggest_offset(plan: PortPlan, n_vehicles: int) -> int | None:
    """An offset (of the ones the tests use too) whose launch ports are all free now."""
    for offset in DEFAULT_OFFSET_CANDIDATES:
        if first_unbindable(launch_ports(PortPlan(offset, plan.host), n_vehicles)) is None:
            return offset
    return None


def problem(use: PortUse, exc: OSError, command: str, suggestion: int | None = None) -> str:
    """The one line for a port that cannot be bound."""
    if exc.errno == errno.EADDRNOTAVAIL:
        return (
            f"{use.bind_host} is not an address of this machine (cannot bind "
            f"{use.proto.upper()} port {use.port}, {role_label(use.role)}); give --host one of its addresses"
        )
    if exc.errno != errno.EADDRINUSE:
        return f"cannot bind {use.proto.upper()} {use.bind_host}:{use.port} ({role_label(use.role)}): {exc.strerror}"
    who = holder_of(use.proto, use.port)
    by = f" by pid {who.pid} ({who.command})" if who is not None else ""
    eg = f", e.g. {suggestion}" if suggestion is not None else ""
    return (
        f"{use.proto.upper()} port {use.port} ({role_label(use.role)}) is in use{by}; "
        f"pick other ports with --port-offset N{eg} (see swarm-sitl {command} --help)"
    )


def check_free(
    uses: Sequence[PortUse], command: str, suggest_for: tuple[PortPlan, int] | None = None
) -> None:
    """InputError naming the first port of `uses` that cannot be bound, and who holds it."""
    bad = first_unbindable(uses)
    if bad is None:
        return
    use, exc = bad
    suggestion = None
    if suggest_for is not None and exc.errno == errno.EADDRINUSE:
        suggestion = suggest_offset(*suggest_for)
    raise InputError(problem(use, exc, command, suggestion))


def bind_failure(uses: Sequence[PortUse], command: str, exc: BaseException) -> InputError | None:
    """After a bind failed inside a process being built (a race with the check
    above): the one-line error, or None if `exc` is no bind failure."""
    text = str(exc)
    in_use = (isinstance(exc, OSError) and exc.errno == errno.EADDRINUSE) or (
        "Address already in use" in text
    )
    if not in_use:
        return None
    bad = first_unbindable(uses)
    if bad is not None and bad[1].errno == errno.EADDRINUSE:
        return InputError(problem(*bad, command))
    return InputError(
        f"a port was in use when binding ({text.splitlines()[0] if text else 'address in use'}); "
        f"pick other ports with --port-offset N (see swarm-sitl {command} --help)"
    )


def bound_checked(uses: Sequence[PortUse], command: str, build: Callable[[], T]) -> T:
    """`build()` (what binds `uses`), the ports checked first: a port in use,
    before or during the build (a race), is one InputError line."""
    check_free(uses, command)
    try:
        return build()
    except Exception as exc:  # zenoh's listener or a UDP port, bound meanwhile
        error = bind_failure(uses, command, exc)
        if error is None:
            raise
        raise error from None

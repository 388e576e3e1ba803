"""The PX4-SITL-style port plan of a swarm run, every port shifted by one offset.

Vehicle I (1-based, its MAVLink system id) has two UDP links, as a PX4 SITL
instance does:

    API (offboard) link   binds host:(14580 + I + offset), sends to host:(14540 + I + offset)
                          MAVSDK listens there: udpin://0.0.0.0:14541 for vehicle 1
    ground-station link   binds host:(18570 + I + offset), sends to host:(14550 + offset)
                          our ground station, and QGroundControl by default, listen there

plus, for the whole run, the zenoh router at tcp/host:(7447 + offset) and the web
view on TCP 8080 (shifted too only with `shift_web=True`). With offset 0 every
number is what PX4, MAVSDK and QGroundControl expect, so the stock tools connect
without flags; a non-zero offset lets test runs sit side by side.

Vehicles 1..9 use exactly PX4's numbers. From vehicle 10 on, 14540 + I would be
the ground-station port 14550 itself, so their API links move to a range of their
own: they send to 20000 + I and bind 21000 + I (shifted like everything else);
the ground-station links keep 18570 + I. The plan holds `MAX_VEHICLES` = 244
vehicles (the MAVLink system ids 1..244). `check(n_vehicles)` rejects a plan with
a clash, naming it, and any plan that leaves 1024..65535.

`mavproxy_master(i)` talks to one vehicle by sending to its ground-station link
(`udpout:`, so MAVProxy speaks first and `--cmd` works; notes section 3); for
that, a vehicle link must also answer the address it last heard from, not only its
configured remote. `mavproxy_fleet_master` listens on the ground-station port
instead and sees every vehicle (a ground station must not run on that port then).

Pure except `first_unbindable` and `free_port_offset`, the functions of the
pure `protocol` modules that open sockets: they bind (and at once close) test
sockets, to find an offset free right now, or the port of a plan that is not
(swarm_sitl/port_check.py names it and its holder).
"""

from __future__ import annotations

import ipaddress
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Final, Literal, NamedTuple

API_REMOTE_BASE: Final = 14540
API_LOCAL_BASE: Final = 14580
GCS_LOCAL_BASE: Final = 18570
GCS_PORT: Final = 14550
ZENOH_PORT: Final = 7447
WEB_PORT: Final = 8080
PX4_VEHICLES: Final = GCS_PORT - API_REMOTE_BASE - 1  # 9 fit PX4's own numbers
API_REMOTE_BASE_EXTRA: Final = 20000  # API links of vehicles 10 and up
API_LOCAL_BASE_EXTRA: Final = 21000
MAX_VEHICLES: Final = 244  # MAVLink system ids 1..244 (protocol.mavlink)
PORT_MIN: Final = 1024
PORT_MAX: Final = 65535

# Offsets tried by free_port_offset: multiples of 100 in 100..6900. For fleets of
# up to PX4_VEHICLES no two of these plans share a port (checked by the tests; a
# larger fleet's plans can overlap, which the binding check of free_port_offset
# catches), all ports stay below Linux's ephemeral range (32768..), and offset 0,
# the stock tools' ports, is never taken by a test.
DEFAULT_OFFSET_CANDIDATES: Final = tuple(o for o in range(100, 7000, 100) if o != 2000)
"""Offset 2000 is left out: its web view would be on TCP 10080, a port browsers
refuse to open (Chromium: ERR_UNSAFE_PORT)."""
offset_candidates: Sequence[int] = DEFAULT_OFFSET_CANDIDATES
"""The offsets free_port_offset tries by default (see there)."""

Proto = Literal["udp", "tcp"]


class PortUse(NamedTuple):
    """One port of a plan: who binds it, on which address and protocol."""

    role: str
    proto: Proto
    bind_host: str
    port: int


@dataclass(frozen=True)
class PortPlan:
    """All addresses of one run, seen from one process.

    `host`: the IPv4 address this process binds (127.0.0.1 when everything runs
    on one machine; the machine's own address, or 0.0.0.0, across hosts).
    `gcs_host`: where the ground station is, i.e. where vehicles send their
    ground-station link and connect to the zenoh router ("" = `host`). A vehicle
    on another machine gets `--host <its address> --gcs-host <the station's>`.
    `api_host`: where a vehicle sends its API link, i.e. the machine of the
    MAVSDK or MAVProxy client ("" = `host`; in Docker, the host's gateway).
    """

    offset: int = 0
    host: str = "127.0.0.1"
    shift_web: bool = False
    gcs_host: str = ""
    api_host: str = ""

    def __post_init__(self) -> None:
        if isinstance(self.offset, bool) or not isinstance(self.offset, int):
            raise ValueError(f"port offset must be an int, got {self.offset!r}")
        for what, value in (
            ("host", self.host),
            ("gcs host", self.gcs_host or self.host),
            ("api host", self.api_host or self.host),
        ):
            try:
                ipaddress.IPv4Address(value)
            except ValueError:
                raise ValueError(f"{what} {value!r} is not an IPv4 address") from None

    def _vehicle(self, i: int) -> int:
        if isinstance(i, bool) or not isinstance(i, int) or i < 1:
            raise ValueError(f"vehicle index must be an int >= 1, got {i!r}")
        return i

    def vehicle_api_remote(self, i: int) -> tuple[str, int]:
        """Where vehicle i sends its API link (MAVSDK binds this port)."""
        base = API_REMOTE_BASE if self._vehicle(i) <= PX4_VEHICLES else API_REMOTE_BASE_EXTRA
        return (self.api_host or self.host, base + i + self.offset)

    def vehicle_api_local(self, i: int) -> tuple[str, int]:
        """Where vehicle i binds its API link."""
        base = API_LOCAL_BASE if self._vehicle(i) <= PX4_VEHICLES else API_LOCAL_BASE_EXTRA
        return (self.host, base + i + self.offset)

    def vehicle_gcs_local(self, i: int) -> tuple[str, int]:
        """Where vehicle i binds its ground-station link."""
        return (self.host, GCS_LOCAL_BASE + self._vehicle(i) + self.offset)

    def vehicle_gcs_remote(self, i: int) -> tuple[str, int]:
        """Where vehicle i sends its ground-station link: the GCS port."""
        self._vehicle(i)
        return (self.gcs_host or self.host, self.gcs_port)

    @property
    def gcs_port(self) -> int:
        """UDP port the ground station (or QGroundControl) binds; all vehicles send to it."""
        return GCS_PORT + self.offset

    @property
    def zenoh_port(self) -> int:
        return ZENOH_PORT + self.offset

    @property
    def zenoh_endpoint(self) -> str:
        """Where vehicles connect to the zenoh router, e.g. "tcp/127.0.0.1:7447"."""
        return f"tcp/{self.gcs_host or self.host}:{self.zenoh_port}"

    @property
    def zenoh_listen_endpoint(self) -> str:
        """Where the ground station's router listens: "tcp/HOST:(7447 + offset)"."""
        return f"tcp/{self.host}:{self.zenoh_port}"

    @property
    def web_port(self) -> int:
        return WEB_PORT + (self.offset if self.shift_web else 0)

    def mavsdk_url(self, i: int) -> str:
        """MAVSDK connection string for vehicle i, e.g. "udpin://0.0.0.0:14541"."""
        return f"udpin://0.0.0.0:{self.vehicle_api_remote(i)[1]}"

    def mavproxy_master(self, i: int) -> str:
        """MAVProxy --master for vehicle i alone: "udpout:HOST:(18570 + i + offset)"."""
        host, port = self.vehicle_gcs_local(i)
        return f"udpout:{host}:{port}"

    @property
    def mavproxy_fleet_master(self) -> str:
        """MAVProxy --master that listens on the GCS port: "udpin:HOST:(14550 + offset)"."""
        return f"udpin:{self.host}:{self.gcs_port}"

    def port_uses(self, n_vehicles: int) -> list[PortUse]:
        """Every port a run of `n_vehicles` binds (web view included), by role."""
        if isinstance(n_vehicles, bool) or not isinstance(n_vehicles, int) or n_vehicles < 1:
            raise ValueError(f"n_vehicles must be an int >= 1, got {n_vehicles!r}")
        if n_vehicles > MAX_VEHICLES:
            raise ValueError(f"the plan holds at most {MAX_VEHICLES} vehicles, not {n_vehicles}")
        uses = [
            PortUse("gcs", "udp", self.host, self.gcs_port),
            PortUse("zenoh", "tcp", self.host, self.zenoh_port),
            PortUse("web", "tcp", self.host, self.web_port),
        ]
        for i in range(1, n_vehicles + 1):
            uses += [
                PortUse(
                    f"vehicle {i} api remote (MAVSDK)",
                    "udp",
                    "0.0.0.0",
                    self.vehicle_api_remote(i)[1],
                ),
                PortUse(f"vehicle {i} api local", "udp", self.host, self.vehicle_api_local(i)[1]),
                PortUse(f"vehicle {i} gcs local", "udp", self.host, self.vehicle_gcs_local(i)[1]),
            ]
        return uses

    def check(self, n_vehicles: int) -> None:
        """Raise ValueError unless every port is in 1024..65535 and no two coincide."""
        seen: dict[int, str] = {}
        for use in self.port_uses(n_vehicles):
            if not PORT_MIN <= use.port <= PORT_MAX:
                raise ValueError(
                    f"offset {self.offset}: {use.role} port {use.port} is outside {PORT_MIN}..{PORT_MAX}"
                )
            if use.port in seen:
                raise ValueError(
                    f"offset {self.offset}, {n_vehicles} vehicles: {use.role} and {seen[use.port]} "
                    f"both use port {use.port}"
                )
            seen[use.port] = use.role


def offset_range() -> tuple[int, int]:
    """The offsets (lowest, highest) for which every port of a plan of up to
    MAX_VEHICLES vehicles, its web view shifted or not, stays in
    PORT_MIN..PORT_MAX: what a command line's --port-offset accepts."""
    ports = [u.port for u in PortPlan(0, shift_web=True).port_uses(MAX_VEHICLES)]
    return PORT_MIN - min(ports), PORT_MAX - max(ports)


def first_unbindable(uses: Iterable[PortUse]) -> tuple[PortUse, OSError] | None:
    """Bind a test socket on every port of `uses` (the address and protocol its
    user binds; all held at once, then closed): the first that fails, with why,
    or None when all bound. TCP sockets set SO_REUSEADDR, as a server does (a
    listener in TIME_WAIT does not block it); UDP ones do not, as our links do not."""
    import socket  # here, so that importing this module opens no socket machinery

    held: list[socket.socket] = []
    try:
        for use in uses:
            kind = socket.SOCK_DGRAM if use.proto == "udp" else socket.SOCK_STREAM
            s = socket.socket(socket.AF_INET, kind)
            held.append(s)
            if use.proto == "tcp":
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((use.bind_host, use.port))
            except OSError as exc:
                return use, exc
        return None
    finally:
        for s in held:
            s.close()


def free_port_offset(
    n_vehicles: int,
    *,
    host: str = "127.0.0.1",
    shift_web: bool = True,
    candidates: Sequence[int] | None = None,
    rng: random.Random | None = None,
) -> int:
    """An offset whose plan for `n_vehicles` has every port free right now.

    Opens sockets: binds a test socket on each port of a candidate plan (the address
    and protocol its user will bind), closes them all, and returns the first offset
    that bound completely. Candidates are tried in random order, so parallel test
    workers rarely pick the same one; the ports can still be taken between this
    call and their use, so bind promptly. Use the result as
    `PortPlan(offset, host, shift_web=shift_web)`. RuntimeError if none is free.

    `candidates` defaults to `offset_candidates`, read at each call: a process
    that runs beside others of its kind (a test worker) sets its own share there,
    so that two of them never try the same offset in the same second.
    """
    order = list(offset_candidates if candidates is None else candidates)
    (rng or random.Random()).shuffle(order)
    for offset in order:
        plan = PortPlan(offset, host, shift_web=shift_web)
        plan.check(n_vehicles)
        if first_unbindable(plan.port_uses(n_vehicles)) is None:
            return offset
    raise RuntimeError(
        f"no free port offset for {n_vehicles} vehicles among {len(order)} candidates"
    )

"""The ground station's MAVLink side: one UDP port that every vehicle's
ground-station link sends to (as QGroundControl's 14550), demultiplexed by
system id (a system id belongs to the address it was first heard from, for
the station's lifetime: frames claiming it from another address are dropped,
counted, and a warning names both addresses); heartbeat monitoring (and our
own 1 Hz GCS heartbeat to every vehicle); commands with the retry protocol; one .tlog per vehicle; optional
MAVLink 2 signing (protocol.signing). Malformed and wrongly signed datagrams
are counted and dropped; so is telemetry whose fields cannot be used
(gcs.intake), before the recorder or the view sees it.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.commands import CommandTracker, PendingCommand
from gcs.intake import printable, telemetry_fault
from gcs.tlog import TlogWriter
from protocol.faults import InputFaults
from protocol.mavlink import (
    AUTOPILOT_COMPID,
    GCS_COMPID,
    GCS_SYSID,
    VEHICLE_SYSID_MAX,
    VEHICLE_SYSID_MIN,
    mavlink2,
    parse_datagram,
)
from protocol.signing import SignedParser, make_parser, pack

m = mavlink2
RCVBUF_BYTES = 4 << 20
MAX_DATAGRAMS_PER_POLL = 2000
"""A poll ends after this many datagrams, so command retries and the mission
loop still run when telemetry arrives faster than it is parsed."""
HEARTBEAT_TIMEOUT_S = 3.0
GCS_HEARTBEAT_PERIOD_S = 1.0
"""Our own HEARTBEAT (MAV_TYPE_GCS) to every vehicle heard from, as any GCS sends."""


@dataclass
class VehicleLinkState:
    sysid: int
    address: tuple[str, int]
    last_heartbeat_s: float = -1e9
    armed: bool = False
    custom_mode: int = 0
    messages: int = 0
    last_text: str = ""
    """The latest STATUSTEXT (e.g. why a command was refused)."""
    last_message_s: float = -1e9
    """Station clock of the last message from this vehicle's address."""

    def alive(self, now_s: float) -> bool:
        return now_s - self.last_heartbeat_s < HEARTBEAT_TIMEOUT_S


def udp_socket(bind: tuple[str, int]) -> socket.socket:
    """The hub's socket, bound: a fleet's telemetry piles up between two reads
    (up to ~8 datagrams a tick per vehicle), so it asks for a large buffer (the
    kernel caps it at rmem_max)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
    try:
        sock.bind(bind)
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    return sock


@dataclass
class MavHub:
    """`sock`: the bound, non-blocking UDP socket (`udp_socket`, or a test's
    stand-in with recvfrom / sendto / fileno / close); `MavHub.open` binds one."""

    sock: Any
    tlog_dir: Path | None = None
    clock: Callable[[], float] = time.monotonic
    on_message: Callable[[int, Any], None] | None = None
    vehicles: dict[int, VehicleLinkState] = field(default_factory=dict)
    bad_datagrams: int = 0
    signing_key: bytes | None = None
    """With a key, everything sent is signed and only messages signed with it
    are taken in (protocol.signing)."""
    log: Callable[[str], None] = lambda line: print(line, flush=True)

    @classmethod
    def open(cls, bind: tuple[str, int], **kwargs: Any) -> MavHub:
        """A hub on a UDP socket bound to `bind` (OSError if it cannot be)."""
        return cls(udp_socket(bind), **kwargs)

    def __post_init__(self) -> None:
        self.mav = make_parser(self.signing_key, GCS_SYSID, GCS_COMPID)
        # stateless between datagrams (parse_datagram) but for the signing streams
        self._rx = make_parser(self.signing_key)
        self.tracker = CommandTracker()
        self.tlogs: dict[int, TlogWriter] = {}
        self._last_beat_s = -1e9
        self.faults = InputFaults("gcs", self.log, self.clock)
        """Messages dropped at this boundary, by (kind, reason)."""

    def fileno(self) -> int:
        return self.sock.fileno()

    def poll(self) -> int:
        """Read the waiting datagrams (at most MAX_DATAGRAMS_PER_POLL); returns the
        number of messages taken in. Each message is handled inside the input
        boundary: one that is refused or whose handling raises is counted in
        `faults` (kind, reason), logged once per kind and period, and dropped."""
        now = self.clock()
        count = 0
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            msgs, bad = parse_datagram(self._rx, data)
            self.bad_datagrams += bad
            for msg in msgs:
                try:
                    count += self._take(msg, addr, now)
                except Exception as exc:  # the boundary: one message, never the loop
                    self.faults.failed(msg.get_type(), exc, addr)
        for cmd in self.tracker.due(now):
            self._send_command(cmd)
        if now - self._last_beat_s >= GCS_HEARTBEAT_PERIOD_S:
            self._last_beat_s = now
            beat = m.MAVLink_heartbeat_message(
                m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE, 3
            )
            for sysid in self.vehicles:
                self.send(sysid, beat)
        return count

    def _take(self, msg: Any, addr: tuple[str, int], now: float) -> int:
        """One message: who sent it (a vehicle autopilot, from its own address),
        whether its fields can be used, then the link state and `on_message`."""
        sysid = msg.get_srcSystem()
        kind = msg.get_type()
        if msg.get_srcComponent() != AUTOPILOT_COMPID or not (
            VEHICLE_SYSID_MIN <= sysid <= VEHICLE_SYSID_MAX
        ):
            self.faults.counts[(kind, "not from a vehicle autopilot")] += 1  # not logged: normal
            return 0
        v = self.vehicles.get(sysid)
        if v is None:
            v = self.vehicles[sysid] = VehicleLinkState(sysid, addr, last_message_s=now)
        elif addr != v.address:
            # never handed over: a flood can silence the real vehicle for a
            # while (its datagrams lost in a full socket buffer), and the
            # spoofer would then own its id; a vehicle keeps its ports
            self.faults.refuse(
                kind,
                "system id claimed from another address",
                f"{addr[0]}:{addr[1]}",
                f"vehicle {sysid} is at {v.address[0]}:{v.address[1]}",
            )
            return 0
        v.last_message_s = now
        self._log(sysid, msg, now)  # the tlog: what this vehicle's address sent
        why = telemetry_fault(msg)
        if why is not None:
            self.faults.refuse(kind, why, f"vehicle {sysid}")
            return 0
        v.messages += 1
        if kind == "HEARTBEAT":
            v.last_heartbeat_s = now
            v.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            v.custom_mode = msg.custom_mode
        elif kind == "COMMAND_ACK" and msg.target_system in (0, GCS_SYSID):
            self.tracker.ack(now, sysid, msg.command, msg.result)
        elif kind == "STATUSTEXT":
            v.last_text = printable(str(msg.text))
        if self.on_message is not None:
            self.on_message(sysid, msg)
        return 1

    def _log(self, sysid: int, msg: Any, now_s: float) -> None:
        if self.tlog_dir is None:
            return
        w = self.tlogs.get(sysid)
        if w is None:
            w = self.tlogs[sysid] = TlogWriter(self.tlog_dir / f"vehicle-{sysid}.tlog")
        w.write(int(time.time() * 1e6), bytes(msg.get_msgbuf()), now_s)

    def _send_command(self, cmd: PendingCommand) -> None:
        v = self.vehicles.get(cmd.target_sysid)
        if v is None:
            return
        msg = m.MAVLink_command_long_message(
            cmd.target_sysid, AUTOPILOT_COMPID, cmd.command, cmd.confirmation, *cmd.params
        )
        self.sock.sendto(pack(self.mav, msg), v.address)

    def signing_rejections(self) -> dict[str, int]:
        """Messages refused for signing, by kind (empty without a key)."""
        return dict(self._rx.rejected) if isinstance(self._rx, SignedParser) else {}

    def command(self, sysid: int, command: int, *params: float) -> PendingCommand:
        cmd = self.tracker.submit(self.clock(), sysid, command, params)
        self._send_command(cmd)
        return cmd

    def send(self, sysid: int, msg: Any) -> None:
        v = self.vehicles.get(sysid)
        if v is not None:
            self.sock.sendto(pack(self.mav, msg), v.address)

    def close(self) -> None:
        for w in self.tlogs.values():
            w.close()
        self.sock.close()

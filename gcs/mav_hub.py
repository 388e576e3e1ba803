"""The ground station's MAVLink side: one UDP port that every vehicle's
ground-station link sends to (as QGroundControl's 14550), demultiplexed by
system id; heartbeat monitoring (and our own 1 Hz GCS heartbeat to every
vehicle); commands with the retry protocol; one .tlog per vehicle; optional
MAVLink 2 signing (protocol.signing). Malformed and wrongly signed datagrams
are counted and dropped.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.commands import CommandTracker, PendingCommand
from gcs.tlog import TlogWriter
from protocol.mavlink import (
    AUTOPILOT_COMPID,
    GCS_COMPID,
    GCS_SYSID,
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

    def alive(self, now_s: float) -> bool:
        return now_s - self.last_heartbeat_s < HEARTBEAT_TIMEOUT_S


@dataclass
class MavHub:
    bind: tuple[str, int]
    tlog_dir: Path | None = None
    clock: Callable[[], float] = time.monotonic
    on_message: Callable[[int, Any], None] | None = None
    vehicles: dict[int, VehicleLinkState] = field(default_factory=dict)
    bad_datagrams: int = 0
    signing_key: bytes | None = None
    """With a key, everything sent is signed and only messages signed with it
    are taken in (protocol.signing)."""

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # a fleet's telemetry piles up between two reads (up to ~8 datagrams a
        # tick per vehicle): ask for a large buffer (the kernel caps it at rmem_max)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self.sock.bind(self.bind)
        self.sock.setblocking(False)
        self.mav = make_parser(self.signing_key, GCS_SYSID, GCS_COMPID)
        # stateless between datagrams (parse_datagram) but for the signing streams
        self._rx = make_parser(self.signing_key)
        self.tracker = CommandTracker()
        self.tlogs: dict[int, TlogWriter] = {}
        self._last_beat_s = -1e9

    def fileno(self) -> int:
        return self.sock.fileno()

    def poll(self) -> int:
        """Read the waiting datagrams (at most MAX_DATAGRAMS_PER_POLL); returns the
        number of messages taken in."""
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
                sysid = msg.get_srcSystem()
                if msg.get_srcComponent() != AUTOPILOT_COMPID or not 1 <= sysid <= 244:
                    continue
                v = self.vehicles.get(sysid)
                if v is None:
                    v = self.vehicles[sysid] = VehicleLinkState(sysid, addr)
                v.address, v.messages = addr, v.messages + 1
                self._log(sysid, msg, now)
                kind = msg.get_type()
                if kind == "HEARTBEAT":
                    v.last_heartbeat_s = now
                    v.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
                    v.custom_mode = msg.custom_mode
                elif kind == "COMMAND_ACK" and msg.target_system in (0, GCS_SYSID):
                    self.tracker.ack(now, sysid, msg.command, msg.result)
                elif kind == "STATUSTEXT":
                    v.last_text = str(msg.text)
                if self.on_message is not None:
                    self.on_message(sysid, msg)
                count += 1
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

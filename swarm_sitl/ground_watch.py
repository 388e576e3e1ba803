"""After a launch's ground station is gone: see each vehicle come down on its own failsafe.

`GroundWatch` binds the station's MAVLink UDP port (PortPlan.gcs_port on the
plan's host), where every vehicle's ground-station link sends, and only
listens: the armed bit and custom mode of each HEARTBEAT and the landed state
of each EXTENDED_SYS_STATE. A vehicle is down once its latest heartbeat says
disarmed and its latest landed state is ON_GROUND. With the fleet's signing key
it takes in only frames signed with it, so a forged "disarmed" cannot end the
watch early. It goes on writing each vehicle's tlog in DIR/tlogs/ where the
station left off, so the log shows the way down too.

What the vehicles do meanwhile is theirs (vehicle_sim/autopilot/failsafe.py): in
formation flight, Hold after COM_LDR_LOSS_T, Land COM_LDR_LAND_T later, disarm
after touching down; armed on the ground, disarm after COM_DISARM_PRFLT.
`failsafe_wait_s` is how long, in vehicle time, that may take.
"""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.tlog import TlogWriter
from protocol.mavlink import AUTOPILOT_COMPID, decode_px4_custom_mode, mavlink2, mode_name
from protocol.mavlink import parse_datagram as parse
from protocol.ports import PortPlan
from protocol.signing import make_parser
from vehicle_sim.autopilot.modes import AutopilotParams

m = mavlink2
DESCENT_ALLOWANCE_S = 60.0
"""Vehicle time allowed for the descent and disarm once Land begins (from 30 m
at LAND's 0.6 m/s: 50 s)."""


def failsafe_wait_s(p: AutopilotParams | None = None) -> float:
    """Vehicle time from the station's end until every vehicle should be down."""
    p = p or AutopilotParams()
    return p.leader_loss_timeout_s + p.leader_land_timeout_s + DESCENT_ALLOWANCE_S


@dataclass
class VehicleSeen:
    armed: bool | None = None
    landed_state: int | None = None
    custom_mode: int = 0
    heard_s: float = -1e9
    flew: bool = False
    """Seen in the air (or taking off, or landing) during the watch."""

    @property
    def down(self) -> bool:
        return self.armed is False and self.landed_state == m.MAV_LANDED_STATE_ON_GROUND

    @property
    def mode(self) -> str:
        return mode_name(*decode_px4_custom_mode(self.custom_mode))


class GroundWatch:
    """Listens where the station did; `poll(timeout_s)` takes in what arrived."""

    def __init__(
        self, plan: PortPlan, n_vehicles: int, key: bytes | None, tlog_dir: Path | None
    ) -> None:
        self.n = n_vehicles
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((plan.host, plan.gcs_port))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self._rx = make_parser(key)
        self.tlog_dir = tlog_dir
        self.tlogs: dict[int, TlogWriter] = {}
        self.seen: dict[int, VehicleSeen] = {}

    def poll(self, timeout_s: float) -> None:
        select.select([self.sock], [], [], timeout_s)
        now = time.monotonic()
        for _ in range(2000):
            try:
                data, _ = self.sock.recvfrom(65535)
            except OSError:  # nothing more, or an ICMP error
                break
            msgs, _ = parse(self._rx, data)
            for msg in msgs:
                self._take(msg, now)

    def _take(self, msg: Any, now: float) -> None:
        vid = msg.get_srcSystem()
        if msg.get_srcComponent() != AUTOPILOT_COMPID or not 1 <= vid <= self.n:
            return
        v = self.seen.setdefault(vid, VehicleSeen())
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            v.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            v.custom_mode = msg.custom_mode
            v.heard_s = now
        elif kind == "EXTENDED_SYS_STATE":
            v.landed_state = msg.landed_state
            v.flew = v.flew or msg.landed_state != m.MAV_LANDED_STATE_ON_GROUND
        if self.tlog_dir is not None:
            w = self.tlogs.get(vid)
            if w is None:
                w = self.tlogs[vid] = TlogWriter(self.tlog_dir / f"vehicle-{vid}.tlog")
            w.write(int(time.time() * 1e6), bytes(msg.get_msgbuf()), now)

    def down(self, vid: int) -> bool:
        v = self.seen.get(vid)
        return v is not None and v.down

    def describe(self, vid: int) -> str:
        v = self.seen.get(vid)
        if v is None or v.armed is None:
            return "not heard"
        air = {
            m.MAV_LANDED_STATE_ON_GROUND: "on the ground",
            m.MAV_LANDED_STATE_IN_AIR: "in the air",
            m.MAV_LANDED_STATE_LANDING: "landing",
            m.MAV_LANDED_STATE_TAKEOFF: "taking off",
        }.get(v.landed_state if v.landed_state is not None else -1, "landed state unknown")
        return f"{'armed' if v.armed else 'disarmed'}, {air}, {v.mode}"

    def close(self) -> None:
        for w in self.tlogs.values():
            w.close()
        self.sock.close()

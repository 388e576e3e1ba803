"""Issue 17 on a real vehicle process, driven by a plain MAVLink endpoint (pymavlink's
parser on a raw socket, protocol.mavlink's dialect with the newer messages): every step of
QGroundControl's connect sequence is answered on the first try (AUTOPILOT_VERSION with the
mission capability bits, PROTOCOL_VERSION, AVAILABLE_MODES listing every mode with
Formation as an external mode, CURRENT_MODE, the component-metadata refusal, the mission,
fence and rally counts), and a mission uploaded, downloaded equal, flown with every item
reached in order, PING and TIMESYNC answered."""

from __future__ import annotations

import math
import socket
import subprocess
import time
from typing import Any

from sitl import CLI, ROOT

from protocol import frames
from protocol.mavlink import mavlink2, new_parser, parse_datagram
from protocol.ports import PortPlan, free_port_offset

m = mavlink2
STARTUP_S = 90.0


class Endpoint:
    """A client on the vehicle's API link that keeps every message it did not ask for yet."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.rx, self.tx = new_parser(), new_parser(246, 190)
        self.peer: tuple[str, int] | None = None
        self.backlog: list[Any] = []

    def recv(self, kind: str, timeout_s: float = 5.0, cond=lambda msg: True) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            for i, msg in enumerate(self.backlog):
                if msg.get_type() == kind and cond(msg):
                    return self.backlog.pop(i)
            if time.monotonic() > deadline:
                raise AssertionError(f"no {kind} in {timeout_s} s")
            try:
                data, self.peer = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            got = [x for x in parse_datagram(self.rx, data)[0] if x.get_srcSystem() == 1]
            self.backlog = (self.backlog + got)[-2000:]

    def send(self, msg: Any) -> None:
        assert self.peer is not None
        self.sock.sendto(msg.pack(self.tx), self.peer)

    def request(self, msg_id: int, p2: float = 0.0) -> int:
        self.send(m.MAVLink_command_long_message(1, 1, 512, 0, msg_id, p2, 0, 0, 0, 0, 0))
        return self.recv("COMMAND_ACK", 3.0, lambda a: a.command == 512).result


def _ll(east: float, north: float) -> tuple[int, int]:
    lat, lon, _ = frames.enu_to_geodetic(frames.Home(), (east, north, 0.0))
    return round(lat * 1e7), round(lon * 1e7)


def test_qgc_connect_steps_mission_upload_download_and_flight() -> None:
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    ep = Endpoint(plan.vehicle_api_remote(1)[1])
    proc = subprocess.Popen([*CLI, "vehicle", "--id", "1", f"--port-offset={offset}"], cwd=ROOT)
    try:
        ep.recv("HEARTBEAT", STARTUP_S)
        ep.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, 8, 0, 0, 4, 3))
        # QGroundControl's InitialConnectStateMachine, each step answered the first time
        assert ep.request(148) == m.MAV_RESULT_ACCEPTED
        caps = ep.recv("AUTOPILOT_VERSION").capabilities
        for bit in ("MISSION_INT", "MISSION_FENCE", "MISSION_RALLY", "MAVLINK2"):
            assert caps & getattr(m, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
        assert ep.request(300) == m.MAV_RESULT_ACCEPTED
        pv = ep.recv("PROTOCOL_VERSION")
        assert (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)
        assert ep.request(435, 0) == m.MAV_RESULT_ACCEPTED
        modes = [
            ep.recv("AVAILABLE_MODES", 3.0, lambda x, i=i: x.mode_index == i) for i in range(1, 9)
        ]
        assert {x.number_modes for x in modes} == {8}
        names = {x.custom_mode: (x.standard_mode, x.mode_name) for x in modes}
        assert names[4 << 16 | 11 << 24] == (0, b"Formation")
        assert names[4 << 16 | 4 << 24] == (m.MAV_STANDARD_MODE_MISSION, b"")
        cur = ep.recv("CURRENT_MODE", 5.0)
        assert cur.custom_mode in names
        assert ep.request(397) == m.MAV_RESULT_UNSUPPORTED  # component metadata: QGC skips
        for t in (0, 1, 2):
            ep.send(m.MAVLink_mission_request_list_message(1, 1, t))
            c = ep.recv("MISSION_COUNT", 2.0, lambda x, t=t: x.mission_type == t)
            assert c.count == 0 and c.opaque_id == 0
        # PING and TIMESYNC
        ep.send(m.MAVLink_ping_message(123, 7, 0, 0))
        pong = ep.recv("PING", 3.0)
        assert (pong.time_usec, pong.seq, pong.target_system, pong.target_component) == (
            123,
            7,
            246,
            190,
        )
        ep.send(m.MAVLink_timesync_message(0, 555))
        ts = ep.recv("TIMESYNC", 3.0, lambda x: x.ts1 == 555)
        assert ts.tc1 > 0
        # a mission: takeoff, waypoint, speed, waypoint with a hold, land
        items = [
            (m.MAV_CMD_NAV_TAKEOFF, 6, 0.0, 0.0, 0, 0, 3.0),
            (m.MAV_CMD_NAV_WAYPOINT, 6, 0.0, 0.5, *_ll(3.0, 0.0), 3.0),
            (m.MAV_CMD_DO_CHANGE_SPEED, 2, 1.0, 3.0, 0, 0, math.nan),
            (m.MAV_CMD_NAV_WAYPOINT, 6, 1.0, 0.5, *_ll(3.0, 3.0), 3.0),
            (m.MAV_CMD_NAV_LAND, 6, 0.0, 0.0, 0, 0, 0.0),
        ]
        ep.send(m.MAVLink_mission_count_message(1, 1, len(items), 0))
        while (r := ep.recv("MISSION_REQUEST_INT", 3.0)).seq < len(items) - 1:
            cmd, frame, p1, p2, x, y, z = items[r.seq]
            ep.send(
                m.MAVLink_mission_item_int_message(
                    1, 1, r.seq, frame, cmd, 0, 1, p1, p2, 0, math.nan, x, y, z, 0
                )
            )
        cmd, frame, p1, p2, x, y, z = items[-1]
        ep.send(
            m.MAVLink_mission_item_int_message(
                1, 1, r.seq, frame, cmd, 0, 1, p1, p2, 0, math.nan, x, y, z, 0
            )
        )
        ack = ep.recv("MISSION_ACK", 3.0)
        assert ack.type == m.MAV_MISSION_ACCEPTED and ack.opaque_id != 0
        ep.send(m.MAVLink_mission_request_list_message(1, 1, 0))
        count = ep.recv("MISSION_COUNT", 2.0)
        assert (count.count, count.opaque_id) == (len(items), ack.opaque_id)
        for s, (cmd, frame, _p1, _p2, x, y, _z) in enumerate(items):
            ep.send(m.MAVLink_mission_request_int_message(1, 1, s, 0))
            it = ep.recv("MISSION_ITEM_INT", 2.0, lambda i, s=s: i.seq == s)
            assert (it.command, it.frame, it.x, it.y) == (cmd, frame, x, y)
        ep.send(m.MAVLink_mission_ack_message(1, 1, 0, 0))
        ep.recv("MISSION_CURRENT", 3.0, lambda x: x.mission_id == ack.opaque_id and x.total == 5)
        ep.send(m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        assert ep.recv("COMMAND_ACK", 3.0, lambda a: a.command == 400).result == 0
        ep.send(m.MAVLink_command_long_message(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0))
        assert ep.recv("COMMAND_ACK", 3.0, lambda a: a.command == 300).result == 0
        reached = [ep.recv("MISSION_ITEM_REACHED", 60.0).seq for _ in items]
        assert reached == [0, 1, 2, 3, 4]
        done = ep.recv(
            "MISSION_CURRENT", 10.0, lambda x: x.mission_state == m.MISSION_STATE_COMPLETE
        )
        assert done.mission_id == ack.opaque_id
        ep.recv("HEARTBEAT", 30.0, lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        ep.sock.close()

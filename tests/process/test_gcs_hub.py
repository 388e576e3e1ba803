"""gcs.mav_hub on a real UDP socket: what it keeps of each vehicle's link."""

from __future__ import annotations

import socket
import time

from gcs.mav_hub import MavHub
from protocol.mavlink import AUTOPILOT_COMPID, mavlink2
from protocol.signing import make_parser, pack

m = mavlink2


def test_the_hub_keeps_each_vehicles_armed_flag_and_last_statustext() -> None:
    hub = MavHub.open(("127.0.0.1", 0))
    port = hub.sock.getsockname()[1]
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = make_parser(None, 3, AUTOPILOT_COMPID)
    try:
        armed = m.MAV_MODE_FLAG_SAFETY_ARMED | m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        beat = m.MAVLink_heartbeat_message(
            m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, armed, 0, m.MAV_STATE_ACTIVE, 3
        )
        for text in (b"Takeoff rejected: not armed", b"Mission rejected: no formation data yet"):
            tx.sendto(pack(mav, beat), ("127.0.0.1", port))
            tx.sendto(pack(mav, m.MAVLink_statustext_message(4, text)), ("127.0.0.1", port))
        deadline = time.monotonic() + 10.0
        while hub.vehicles.get(3, None) is None or hub.vehicles[3].messages < 4:
            assert time.monotonic() < deadline, "the hub heard nothing"
            hub.poll()
            time.sleep(0.01)
        v = hub.vehicles[3]
        assert v.armed
        assert v.last_text == "Mission rejected: no formation data yet"
    finally:
        tx.close()
        hub.close()

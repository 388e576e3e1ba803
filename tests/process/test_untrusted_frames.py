"""Finding 1 of issue 14 on a real process: one well-formed PARAM_SET whose
param_id holds non-ASCII bytes ended a flying vehicle (`ValueError: param id
... must be printable ASCII`). Now it is refused like an unknown parameter and
counted; the vehicle stays in the air, heartbeating, and a later valid
request is answered."""

from __future__ import annotations

import math
import time
from pathlib import Path

from sitl import CLI, Listener, child_process

from protocol.mavlink import mavlink2 as m
from protocol.ports import PortPlan, free_port_offset

NAN = math.nan


def test_a_non_ascii_param_set_leaves_a_flying_vehicle_flying(tmp_path: Path) -> None:
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    listener = Listener(plan.vehicle_api_remote(1)[1], 1)
    args = [*CLI, "vehicle", "--id", "1", "--port-offset", str(offset)]
    try:
        with child_process(args, tmp_path / "vehicle.log") as proc:
            listener.wait("HEARTBEAT", lambda hb: True, 30.0)
            listener.send(m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            listener.wait("HEARTBEAT", lambda hb: hb.base_mode & 128, 10.0)
            listener.send(
                m.MAVLink_command_long_message(1, 1, 22, 0, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
            )
            listener.wait("LOCAL_POSITION_NED", lambda p: p.z < -2.0, 20.0)
            bad = m.MAVLink_param_set_message(
                1, 1, b"\xc3\x89T\xff\x80BETA", 2.0, m.MAV_PARAM_TYPE_REAL32
            )
            for _ in range(3):
                listener.send(bad)
            time.sleep(1.5)
            assert proc.poll() is None, "the vehicle process ended"
            beat = listener.wait("HEARTBEAT", lambda hb: hb.base_mode & 128, 5.0)
            assert beat.base_mode & 128  # still armed
            assert listener.local_ned_m()[2] < -2.0  # still in the air
            assert listener.read_param("MIS_TAKEOFF_ALT") > 0.0  # and still answering
            proc.terminate()
            proc.wait(timeout=20)
    finally:
        listener.close()
    log = (tmp_path / "vehicle.log").read_text()
    assert "Traceback" not in log
    assert "'PARAM_SET: param_id not 1..16 printable ASCII characters': 3" in log, log[-800:]

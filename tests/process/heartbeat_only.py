"""A deliberately broken MAVLink endpoint for the conformance tests: a pymavlink
(mavutil) script that claims to be a PX4 quadrotor, sends HEARTBEAT at 1 Hz to
ENDPOINT and answers nothing.

    python tests/process/heartbeat_only.py udpout:127.0.0.1:PORT [SYSID]
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

HOLD = 4 << 16 | 3 << 24  # PX4 AUTO/LOITER


def main() -> None:
    conn = mavutil.mavlink_connection(
        sys.argv[1],
        source_system=int(sys.argv[2]) if len(sys.argv) > 2 else 1,
        source_component=1,
    )
    m = mavutil.mavlink
    while True:
        conn.mav.heartbeat_send(
            m.MAV_TYPE_QUADROTOR,
            m.MAV_AUTOPILOT_PX4,
            m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            HOLD,
            m.MAV_STATE_STANDBY,
        )
        while conn.recv_match(blocking=False) is not None:
            pass  # read and ignore everything
        time.sleep(1.0)


if __name__ == "__main__":
    main()

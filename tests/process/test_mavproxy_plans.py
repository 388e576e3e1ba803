"""Issue 17's acceptance with MAVProxy (the `mavproxy` package, driven through its stdin)
on one real vehicle process (module-scoped, one MAVProxy too): `wp load` a waypoint file
and `wp list` it back; `fence load` a polygon, `fence list` it back, and `fence clear`.

What the vehicle holds is read independently of MAVProxy: a plain pymavlink endpoint
(`Listener`) on the vehicle's API link downloads the plans itself (the mission protocol
is stateless for downloads, so both clients read at once) and watches SYS_STATUS.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import MAVProxy  # noqa: F401  (the client under test must be installed: fail, not skip)
import pytest
from mavproxy_client import MavProxy, mavproxy
from sitl import CLI, Listener, child_process

from protocol import frames
from protocol.mavlink import mavlink2
from protocol.ports import PortPlan, free_port_offset

m = mavlink2
STARTUP_S = 90.0
HOME = frames.Home()
MODULES = "param,mode,arm,cmdlong,misc,wp,fence"


@dataclass
class Rig:
    mp: MavProxy
    listener: Listener
    dir: Path


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    state = tmp_path_factory.mktemp("mavproxy-plans")
    listener = Listener(plan.vehicle_api_remote(1)[1], 1)  # where MAVSDK would listen
    args = [*CLI, "vehicle", "--id", "1", f"--port-offset={offset}"]
    try:
        with (
            child_process(args, state / "vehicle.log") as vehicle,
            mavproxy(plan.mavproxy_master(1), state, MODULES) as mp,
        ):
            mp.expect(r"Detected vehicle 1:1 on link 0", 0, STARTUP_S)
            mp.expect(r"Received \d+ parameters", 0, STARTUP_S)
            listener.wait("HEARTBEAT", lambda h: True, STARTUP_S)
            yield Rig(mp, listener, state)
            assert vehicle.poll() is None, "the vehicle process died"
    finally:
        listener.close()


def _download(listener: Listener, mission_type: int) -> list[Any]:
    """The plan the vehicle holds, read by the listener (MISSION_REQUEST_LIST, then
    each item)."""
    listener.latest.pop("MISSION_COUNT", None)
    listener.send(m.MAVLink_mission_request_list_message(1, 1, mission_type))
    count = listener.wait("MISSION_COUNT", lambda c: c.mission_type == mission_type, 5.0)
    items = []
    for seq in range(count.count):
        listener.send(m.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
        items.append(listener.wait("MISSION_ITEM_INT", lambda i, s=seq: i.seq == s, 5.0))
    listener.send(m.MAVLink_mission_ack_message(1, 1, 0, mission_type))
    return items


def _ll(east: float, north: float) -> tuple[float, float]:
    lat, lon, _ = frames.enu_to_geodetic(HOME, (east, north, 0.0))
    return lat, lon


# (seq, current, frame, command, p1, p2, p3, p4, lat, lon, alt, autocontinue): QGC WPL 110
WAYPOINTS = [
    (0, 1, 0, 16, 0, 0, 0, 0, *_ll(0.0, 0.0), 488.0, 1),  # home, as MAVProxy files start
    (1, 0, 3, 22, 0, 0, 0, 0, 0.0, 0.0, 3.0, 1),
    (2, 0, 3, 16, 1.5, 0.5, 0, 0, *_ll(4.0, 0.0), 3.0, 1),
    (3, 0, 3, 16, 0, 0.5, 0, 0, *_ll(4.0, 4.0), 3.5, 1),
    (4, 0, 3, 178, 1, 1.5, -1, 0, 0.0, 0.0, 0.0, 1),
    (5, 0, 3, 16, 0, 0.5, 0, 0, *_ll(0.0, 4.0), 3.0, 1),
    (6, 0, 3, 21, 0, 0, 0, 0, 0.0, 0.0, 0.0, 1),
]


def _wpl(rows: list[tuple]) -> str:
    lines = ["QGC WPL 110"]
    for r in rows:
        lines.append("\t".join(f"{v:.8f}" if isinstance(v, float) and i in (8, 9) else str(v)
                               for i, v in enumerate(r)))  # fmt: skip
    return "\n".join(lines) + "\n"


def test_wp_load_uploads_a_waypoint_file_and_wp_list_reads_it_back(rig: Rig) -> None:
    mp = rig.mp
    path = rig.dir / "mission.txt"
    path.write_text(_wpl(WAYPOINTS))
    at = mp.send(f"wp load {path}")
    mp.expect(rf"Loaded {len(WAYPOINTS)} waypoints from", at, 10.0)
    mp.expect(rf"Sent all {len(WAYPOINTS)} waypoints", at, 20.0)
    mp.expect(r"MISSION_ACK: TYPE_MISSION: ACCEPTED", at, 20.0)
    held = _download(rig.listener, m.MAV_MISSION_TYPE_MISSION)  # what the vehicle holds
    assert len(held) == len(WAYPOINTS)
    for item, row in zip(held, WAYPOINTS, strict=True):
        seq, _, frame, cmd, p1, p2, _, _, lat, lon, alt, _ = row
        assert (item.seq, item.frame, item.command) == (seq, frame, cmd)
        assert (item.param1, item.param2) == pytest.approx((p1, p2))
        assert abs(item.x - lat * 1e7) <= 1 and abs(item.y - lon * 1e7) <= 1  # it truncates
        assert item.z == pytest.approx(alt)

    at = mp.send("wp list")
    mp.expect(rf"Requesting {len(WAYPOINTS)} waypoints", at, 10.0)
    saved = Path(mp.expect(rf"Saved {len(WAYPOINTS)} waypoints to (\S+)", at, 20.0)[1])
    listed = [line for line in mp.lines[at : mp.after] if line[:2].strip().isdigit()]
    assert [int(line.split()[0]) for line in listed] == [r[3] for r in WAYPOINTS]
    back = [line.split("\t") for line in saved.read_text().splitlines()[1:]]
    assert len(back) == len(WAYPOINTS)
    for got, row in zip(back, WAYPOINTS, strict=True):
        assert [int(got[i]) for i in (0, 2, 3)] == [row[0], row[2], row[3]]
        assert [float(got[i]) for i in (8, 9, 10)] == pytest.approx(list(row[8:11]), abs=1e-7)


def test_fence_load_uploads_a_polygon_fence_list_reads_it_back_and_fence_clear(
    rig: Rig,
) -> None:
    mp, listener = rig.mp, rig.listener
    corners = [_ll(-20.0, -20.0), _ll(20.0, -20.0), _ll(20.0, 20.0), _ll(-20.0, 20.0)]
    points = [_ll(1.0, 1.0), *corners, corners[0]]  # return point, vertices, closing point
    path = rig.dir / "fence.txt"
    path.write_text("".join(f"{lat:.8f} {lon:.8f}\n" for lat, lon in points))
    at = loaded = mp.send(f"fence load {path}")
    mp.expect(r"MISSION_ACK: TYPE_FENCE: ACCEPTED", at, 20.0)
    held = _download(listener, m.MAV_MISSION_TYPE_FENCE)
    assert [i.command for i in held] == [m.MAV_CMD_NAV_FENCE_RETURN_POINT] + [
        m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    ] * 4
    for item, (lat, lon) in zip(held, points, strict=False):
        assert abs(item.x - lat * 1e7) <= 1 and abs(item.y - lon * 1e7) <= 1
    assert all(i.param1 == 4 for i in held[1:])
    bit = m.MAV_SYS_STATUS_GEOFENCE
    listener.wait("SYS_STATUS", lambda s: s.onboard_control_sensors_present & bit, 5.0)
    mp.expect(r"fence present", at, 10.0)  # MAVProxy reads the same bits

    at = mp.send("fence list")
    mp.expect(r"Requesting 5 fence", at, 10.0)
    saved = Path(mp.expect(r"Saved 5 fence items to (\S+)", at, 20.0)[1])
    rows = [line.split("\t") for line in saved.read_text().splitlines()[1:]]
    assert [int(r[3]) for r in rows] == [i.command for i in held]
    lats = [i.x * 1e-7 for i in held]
    assert [float(r[8]) for r in rows] == pytest.approx(lats, abs=1e-6)  # it saves 6 decimals
    # MAVProxy reads a clear health bit as a breach (so it said one before any fence):
    # with the fence, inside it, never
    assert not any("fence breach" in line for line in mp.lines[loaded:])

    at = mp.send("fence clear")
    mp.expect(r"MISSION_ACK: TYPE_FENCE: ACCEPTED", at, 20.0)
    assert _download(listener, m.MAV_MISSION_TYPE_FENCE) == []
    listener.wait("SYS_STATUS", lambda s: not s.onboard_control_sensors_present & bit, 5.0)
    assert math.isfinite(listener.latest["LOCAL_POSITION_NED"].x)

"""MAVLink conformance of a real vehicle process, driven by a plain pymavlink
client: one test per rule of the vehicle's MAVLink surface (issue 4).

Two vehicle processes serve the module:
- `ground`: stays on the ground, disarmed between tests (identity, streams,
  every command result code, ACK addressing and retries, parameters, message
  intervals, targeting, capabilities, STATUSTEXT);
- `flyer`: flies, the tests in file order (each first brings the vehicle to
  the state it needs): COMMAND_INT arm and takeoff, frame signs and heading,
  DO_REPOSITION, geodetic consistency, battery drain, offboard and its loss,
  landing.

Times inside the vehicle are read from its messages (time_boot_ms is simulated
time), so a slow, shared machine stretches nothing that is checked, except the
heartbeat rate, which is a wall-clock property and gets wide bounds. The
parameter list download beside tests/test_sitl_processes.py's
(test_parameter_protocol_list_read_set_reject_and_effect_in_flight, which
checks the list, reads and a range refusal) adds what it does not: the count
against the table, a re-request of every index, and the other refusals.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from protocol.mavlink import INT32_MAX, MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME, px4_custom_mode
from protocol.ports import PortPlan, free_port_offset
from vehicle_sim.autopilot import parameters, telemetry

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "swarm_sitl.cli"]
m = mavutil.mavlink
NAN = math.nan
CLIENT = (200, 190)  # our pymavlink client's system and component
HOLD = px4_custom_mode(4, 3)
OFFBOARD = px4_custom_mode(6, 0)
ACK_QUIET_S = 0.6  # after an ACK, how long we listen for a (wrong) second one
KEPT = {"STATUSTEXT", "HOME_POSITION", "AUTOPILOT_VERSION"}  # kept while waiting for others
FLYER_HOME = (-33.85, 151.2, 20.0)  # southern and eastern hemisphere
FLYER_START = (1.0, -2.0, 0.0)  # ENU: 1 m east, 2 m south of the origin


class Vehicle:
    """One `swarm-sitl vehicle` process and a pymavlink client on its API link."""

    def __init__(self, start: str = "0,0,0", home: str | None = None) -> None:
        self.offset = free_port_offset(1)
        self.plan = PortPlan(self.offset)
        api = self.plan.vehicle_api_remote(1)[1]
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{api}", source_system=CLIENT[0], source_component=CLIENT[1]
        )
        args = [*CLI, "vehicle", "--id", "1", "--port-offset", str(self.offset)]
        args.append(f"--start={start}")
        if home is not None:
            args.append(f"--home={home}")
        self.proc = subprocess.Popen(args, cwd=ROOT)
        self.backlog: list[Any] = []
        self.wait("HEARTBEAT", 30.0)
        # as every ground station does: answer the vehicle's heartbeat with ours,
        # which starts the API link's streams
        self.conn.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def close(self) -> int | None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        finally:
            self.conn.close()
        return self.proc.returncode

    # --- receiving -----------------------------------------------------------
    def _recv(self, kinds: set[str], timeout_s: float) -> Any:
        """The next message of `kinds`: from the backlog of events and one-shots (KEPT)
        that arrived while we waited for something else, else from the link."""
        for i, msg in enumerate(self.backlog):
            if msg.get_type() in kinds:
                return self.backlog.pop(i)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.conn.recv_match(blocking=True, timeout=left)
            if msg is None:
                return None
            if msg.get_type() in kinds:
                return msg
            if msg.get_type() in KEPT:
                self.backlog.append(msg)
        return None

    def wait(self, kind: str | list[str], timeout_s: float = 10.0, cond=lambda msg: True) -> Any:
        kinds = {kind} if isinstance(kind, str) else set(kind)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self._recv(kinds, min(left, 0.2))
            if msg is not None and cond(msg):
                return msg
        raise AssertionError(f"no {kind} within {timeout_s} s")

    def collect(
        self, kind: str | list[str], seconds: float, cond=lambda msg: True, limit: int = 0
    ) -> list:
        """What arrives in `seconds` (or until `limit` messages, if given)."""
        kinds = {kind} if isinstance(kind, str) else set(kind)
        out: list[Any] = []
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0 and not (limit and len(out) >= limit):
            msg = self._recv(kinds, min(left, 0.2))
            if msg is not None and cond(msg):
                out.append(msg)
        return out

    def drain(self) -> None:
        """Forget everything received so far."""
        self.backlog.clear()
        while self.conn.recv_match(blocking=False) is not None:
            pass

    # --- commands --------------------------------------------------------------
    def send_long(
        self, command: int, *params: float, target: tuple[int, int] = (1, 1), confirmation=0
    ) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(*target, command, confirmation, *p)

    def send_int(
        self,
        command: int,
        frame: int,
        p: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        target: tuple[int, int] = (1, 1),
    ) -> None:
        self.conn.mav.command_int_send(*target, frame, command, 0, 0, *p, x, y, z)

    def acks(self, command: int, timeout_s: float = 5.0) -> list:
        """Every COMMAND_ACK for `command`: the first within timeout_s, then any
        more in the ACK_QUIET_S after it."""
        first = self.wait("COMMAND_ACK", timeout_s, lambda a: a.command == command)
        more = self.collect("COMMAND_ACK", ACK_QUIET_S, lambda a: a.command == command)
        return [first, *more]

    def command(self, command: int, *params: float, **kw) -> int:
        """COMMAND_LONG; exactly one ACK, addressed to us; its result."""
        self.drain()
        self.send_long(command, *params, **kw)
        return _one_ack_to_us(self.acks(command))

    def command_int(self, command: int, frame: int, **kw) -> int:
        self.drain()
        self.send_int(command, frame, **kw)
        return _one_ack_to_us(self.acks(command))

    # --- state -----------------------------------------------------------------
    def heartbeat(self, cond=lambda hb: True, timeout_s: float = 5.0) -> Any:
        return self.wait("HEARTBEAT", timeout_s, cond)

    def set_interval(self, msg_id: int, interval_us: float) -> None:
        assert self.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us) == 0

    def armed(self) -> bool:
        return bool(self.heartbeat().base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)


def _one_ack_to_us(acks: list) -> int:
    assert len(acks) == 1, f"{len(acks)} ACKs for one command"
    ack = acks[0]
    assert (ack.target_system, ack.target_component) == CLIENT, "ACK not addressed to the sender"
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 1)
    return int(ack.result)


@pytest.fixture(scope="module")
def ground() -> Iterator[Vehicle]:
    v = Vehicle(start="2,3,0")
    yield v
    assert v.close() == 0


@pytest.fixture(scope="module")
def flyer() -> Iterator[Vehicle]:
    v = Vehicle(start=",".join(map(str, FLYER_START)), home=",".join(map(str, FLYER_HOME)))
    yield v
    assert v.close() == 0


# =========================================================== identity and streams


def test_heartbeat_is_about_1_hz(ground):
    ground.wait("HEARTBEAT")
    t0 = time.monotonic()
    beats = ground.collect("HEARTBEAT", 6.0)
    span = time.monotonic() - t0
    assert 0.6 <= len(beats) / span <= 1.5, f"{len(beats)} heartbeats in {span:.1f} s"


def test_sequence_numbers_count_every_frame_so_clients_report_no_loss(ground):
    """Each frame carries the link's next sequence number (mod 256), which is
    how pymavlink, MAVProxy and QGroundControl count lost messages."""
    ground.wait("ATTITUDE_QUATERNION")
    loss0, count0 = ground.conn.mav_loss, ground.conn.mav_count
    msgs = ground.collect("ATTITUDE_QUATERNION", 1.5)
    assert len(msgs) > 20
    seqs = [msg.get_seq() for msg in msgs]
    assert len(set(seqs)) > 20, f"sequence numbers repeat: {seqs[:10]}"
    assert ground.conn.mav_count - count0 > 100
    # UDP on loopback loses nothing: every gap pymavlink counts would be ours
    assert ground.conn.mav_loss == loss0


def test_api_link_streams_start_when_a_client_is_heard():
    """Until a client speaks on the API link the vehicle sends its heartbeat
    only; the client's first heartbeat brings every stream."""
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{plan.vehicle_api_remote(1)[1]}", source_system=CLIENT[0]
    )
    proc = subprocess.Popen([*CLI, "vehicle", "--id", "1", "--port-offset", str(offset)], cwd=ROOT)

    def kinds_within(seconds: float) -> set[str]:
        got: set[str] = set()
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = conn.recv_match(blocking=True, timeout=0.2)
            if msg is not None:
                got.add(msg.get_type())
        return got

    try:
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=30.0) is not None
        silent = kinds_within(2.5)
        assert silent <= {"HEARTBEAT"}, silent
        conn.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        lpn = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=5.0)
        assert lpn is not None and lpn.get_srcSystem() == 1
        heard = kinds_within(2.5)
        assert {"ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS", "HEARTBEAT"} <= heard, heard
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        conn.close()


def test_heartbeat_content_px4_quadrotor_autopilot_component(ground):
    hb = ground.heartbeat()
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, m.MAV_COMP_ID_AUTOPILOT1)
    assert hb.type == m.MAV_TYPE_QUADROTOR and hb.autopilot == m.MAV_AUTOPILOT_PX4
    assert hb.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # modes decode
    assert not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == HOLD and hb.system_status == m.MAV_STATE_STANDBY
    assert hb.mavlink_version == 3


def test_sys_status_sensor_bits_prearm_check_and_battery(ground):
    st = ground.wait("SYS_STATUS")
    need = (
        m.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | m.MAV_SYS_STATUS_SENSOR_3D_MAG
        | m.MAV_SYS_STATUS_SENSOR_GPS
        | m.MAV_SYS_STATUS_SENSOR_BATTERY
        | m.MAV_SYS_STATUS_PREARM_CHECK
    )
    for bits in (
        st.onboard_control_sensors_present,
        st.onboard_control_sensors_enabled,
        st.onboard_control_sensors_health,
    ):
        assert bits & need == need
    # a full pack at rest: about 4.2 V, avionics current only, 100 %
    assert 4100 <= st.voltage_battery <= 4200 and 0 < st.current_battery < 20
    assert st.battery_remaining == 100


def test_extended_sys_state_and_home_position_on_the_ground(ground):
    ess = ground.wait("EXTENDED_SYS_STATE")
    assert ess.landed_state == m.MAV_LANDED_STATE_ON_GROUND
    home = ground.wait("HOME_POSITION", 5.0)
    assert (home.x, home.y, home.z) == pytest.approx((3.0, 2.0, 0.0), abs=1e-6)  # NED of 2,3,0 ENU


# =========================================================== commands


@pytest.mark.parametrize(
    ("command", "params", "expected"),
    [
        pytest.param(m.MAV_CMD_COMPONENT_ARM_DISARM, (NAN,), m.MAV_RESULT_DENIED, id="arm-nan"),
        pytest.param(m.MAV_CMD_COMPONENT_ARM_DISARM, (2.0,), m.MAV_RESULT_DENIED, id="arm-p1=2"),
        pytest.param(
            m.MAV_CMD_NAV_TAKEOFF,
            (NAN,) * 7,
            m.MAV_RESULT_TEMPORARILY_REJECTED,
            id="takeoff-disarmed",
        ),
        pytest.param(
            m.MAV_CMD_NAV_TAKEOFF,
            (NAN,) * 6 + (488.0 + 500.0,),
            m.MAV_RESULT_DENIED,
            id="takeoff-500m",
        ),
        pytest.param(
            m.MAV_CMD_NAV_LAND, (0, 0, 0, NAN), m.MAV_RESULT_TEMPORARILY_REJECTED, id="land"
        ),
        pytest.param(
            m.MAV_CMD_NAV_RETURN_TO_LAUNCH, (), m.MAV_RESULT_TEMPORARILY_REJECTED, id="rtl"
        ),
        pytest.param(m.MAV_CMD_MISSION_START, (), m.MAV_RESULT_TEMPORARILY_REJECTED, id="mission"),
        pytest.param(m.MAV_CMD_DO_SET_MODE, (29, 1, 0), m.MAV_RESULT_DENIED, id="mode-manual"),
        pytest.param(m.MAV_CMD_DO_SET_MODE, (0, 4, 3), m.MAV_RESULT_DENIED, id="mode-no-custom"),
        pytest.param(m.MAV_CMD_DO_SET_MODE, (1, NAN, NAN), m.MAV_RESULT_DENIED, id="mode-nan"),
        pytest.param(m.MAV_CMD_DO_SET_MODE, (1, 6, 0), m.MAV_RESULT_DENIED, id="offboard-no-sp"),
        pytest.param(m.MAV_CMD_DO_SET_MODE, (129, 4, 3), m.MAV_RESULT_ACCEPTED, id="mode-hold"),
        pytest.param(m.MAV_CMD_DO_SET_MODE, (1, 3, 0), m.MAV_RESULT_ACCEPTED, id="mode-position"),
        pytest.param(31337, (), m.MAV_RESULT_UNSUPPORTED, id="unknown"),
        pytest.param(
            m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, (1,), m.MAV_RESULT_UNSUPPORTED, id="reboot"
        ),
        pytest.param(m.MAV_CMD_REQUEST_MESSAGE, (331,), m.MAV_RESULT_UNSUPPORTED, id="req-odometry"),
        pytest.param(m.MAV_CMD_REQUEST_MESSAGE, (NAN,), m.MAV_RESULT_DENIED, id="req-nan"),
        pytest.param(m.MAV_CMD_SET_MESSAGE_INTERVAL, (30, NAN), m.MAV_RESULT_DENIED, id="iv-nan"),
        pytest.param(m.MAV_CMD_SET_MESSAGE_INTERVAL, (30, -5), m.MAV_RESULT_DENIED, id="iv-neg"),
    ],
)
def test_command_long_result_codes_one_ack_to_the_sender(ground, command, params, expected):
    assert ground.command(command, *params) == expected


def test_position_mode_is_left_for_hold(ground):
    """(The parametrized cases leave Position or Hold: back to Hold.)"""
    assert ground.command(m.MAV_CMD_DO_SET_MODE, 1, 4, 3) == m.MAV_RESULT_ACCEPTED
    assert ground.heartbeat(lambda hb: hb.custom_mode == HOLD).custom_mode == HOLD


@pytest.mark.parametrize(
    ("command", "frame", "z", "expected"),
    [
        pytest.param(
            m.MAV_CMD_NAV_TAKEOFF,
            m.MAV_FRAME_LOCAL_NED,
            3.0,
            MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME,
            id="takeoff-local-frame",
        ),
        pytest.param(
            m.MAV_CMD_DO_REPOSITION,
            m.MAV_FRAME_BODY_FRD,
            3.0,
            MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME,
            id="reposition-body-frame",
        ),
        pytest.param(
            m.MAV_CMD_DO_REPOSITION,
            m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            3.0,
            m.MAV_RESULT_TEMPORARILY_REJECTED,
            id="reposition-on-the-ground",
        ),
        pytest.param(
            m.MAV_CMD_NAV_TAKEOFF,
            m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            500.0,
            m.MAV_RESULT_DENIED,
            id="takeoff-500m-relative",
        ),
        pytest.param(31337, m.MAV_FRAME_GLOBAL, 0.0, m.MAV_RESULT_UNSUPPORTED, id="unknown"),
    ],
)
def test_command_int_result_codes(ground, command, frame, z, expected):
    p = (NAN, NAN, NAN, NAN)
    got = ground.command_int(command, frame, p=p, x=INT32_MAX, y=INT32_MAX, z=z)
    assert got == expected


def test_ack_is_addressed_to_its_sender_when_two_clients_share_the_link(ground):
    other = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{ground.plan.vehicle_api_local(1)[1]}",
        source_system=201,
        source_component=191,
    )
    try:
        ground.drain()
        other.mav.command_long_send(1, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0)
        deadline = time.monotonic() + 5.0
        ack = None
        while ack is None and time.monotonic() < deadline:
            ack = other.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        assert ack is not None and (ack.target_system, ack.target_component) == (201, 191)
        # our client on the same link sees that ACK too, addressed to the other one
        seen = ground.wait("COMMAND_ACK", 5.0, lambda a: a.command == 31337)
        assert (seen.target_system, seen.target_component) == (201, 191)
        assert ground.command(31337) == m.MAV_RESULT_UNSUPPORTED  # and ours to us
    finally:
        other.close()


def test_repeated_command_is_idempotent(ground):
    """MAVSDK retransmits with confirmation 0: executed again, harmlessly."""
    ground.drain()
    for _ in range(3):
        ground.send_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    got = ground.collect(["COMMAND_ACK", "STATUSTEXT"], 2.0)
    acks = [a for a in got if a.get_type() == "COMMAND_ACK" and a.command == 400]
    assert [a.result for a in acks] == [m.MAV_RESULT_ACCEPTED] * 3  # one ACK each
    armed_texts = [t for t in got if t.get_type() == "STATUSTEXT" and "Armed" in t.text]
    assert len(armed_texts) == 1  # armed once
    assert ground.armed()
    assert ground.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0) == m.MAV_RESULT_ACCEPTED
    assert not ground.armed()


def test_retry_with_confirmation_is_answered_with_the_first_result_not_run_again(ground):
    nan7 = (NAN,) * 7
    assert ground.command(m.MAV_CMD_NAV_TAKEOFF, *nan7) == m.MAV_RESULT_TEMPORARILY_REJECTED
    assert ground.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    # armed now, but this is a retry (confirmation 1) of the refused takeoff
    retry = ground.command(m.MAV_CMD_NAV_TAKEOFF, *nan7, confirmation=1)
    assert retry == m.MAV_RESULT_TEMPORARILY_REJECTED
    ess = ground.collect("EXTENDED_SYS_STATE", 1.0)
    assert ess and all(e.landed_state == m.MAV_LANDED_STATE_ON_GROUND for e in ess)
    assert ground.heartbeat().custom_mode == HOLD  # no takeoff happened
    assert ground.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0) == m.MAV_RESULT_ACCEPTED
    assert not ground.armed()


def test_statustext_on_arm_disarm_and_a_refusal(ground):
    ground.drain()
    assert ground.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    t = ground.wait("STATUSTEXT", 5.0, lambda s: "Armed" in s.text)
    assert t.severity == m.MAV_SEVERITY_INFO and t.get_srcComponent() == 1
    assert ground.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0
    t = ground.wait("STATUSTEXT", 5.0, lambda s: "Disarmed" in s.text)
    assert t.severity == m.MAV_SEVERITY_INFO
    assert ground.command(m.MAV_CMD_NAV_TAKEOFF, *(NAN,) * 7) == 1
    t = ground.wait("STATUSTEXT", 5.0, lambda s: "Takeoff rejected" in s.text)
    assert t.severity == m.MAV_SEVERITY_WARNING and "not armed" in t.text


# =========================================================== targeting


def test_messages_for_another_system_or_component_are_ignored(ground):
    ground.drain()
    ground.send_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(2, 1))
    ground.send_long(m.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(1, 5))
    ground.conn.mav.param_request_read_send(2, 1, b"MIS_TAKEOFF_ALT", -1)
    late = ground.collect(["COMMAND_ACK", "PARAM_VALUE"], 1.5)
    assert late == []
    assert not ground.armed()


def test_target_component_0_is_answered(ground):
    assert ground.command(31337, target=(1, 0)) == m.MAV_RESULT_UNSUPPORTED
    assert ground.command(31337, target=(0, 0)) == m.MAV_RESULT_UNSUPPORTED  # broadcast
    ground.conn.mav.param_request_read_send(1, 0, b"MIS_TAKEOFF_ALT", -1)
    ground.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == "MIS_TAKEOFF_ALT")


# =========================================================== parameters


def test_parameter_list_has_every_index_once_and_each_rereads_by_index(ground):
    ground.drain()
    ground.conn.mav.param_request_list_send(1, 0)
    got: dict[int, Any] = {}
    counts = set()
    deadline = time.monotonic() + 10
    while len(got) < len(parameters.SPECS) and time.monotonic() < deadline:
        pv = ground.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if pv is not None:
            assert pv.param_index not in got, "index sent twice in one download"
            got[pv.param_index] = pv
            counts.add(pv.param_count)
    assert counts == {len(parameters.SPECS)}
    assert sorted(got) == list(range(len(parameters.SPECS)))
    names = [got[i].param_id for i in range(len(got))]
    assert names == [s.name for s in parameters.SPECS] and len(set(names)) == len(names)
    assert got[names.index("BAT1_CAPACITY")].param_value == pytest.approx(250.0)
    # a client missing some re-requests them by index: the same name and value
    for i in range(len(got)):
        ground.conn.mav.param_request_read_send(1, 1, b"", i)
        pv = ground.wait("PARAM_VALUE", 5.0, lambda p, i=i: p.param_index == i)
        assert (pv.param_id, pv.param_value) == (got[i].param_id, got[i].param_value)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("FORM_RU_MIN", 2.0),  # above FORM_RU_MAX: an inconsistent zone
        ("BAT_CRIT_THR", 0.25),  # above BAT_LOW_THR
        ("POS_K1", NAN),
        ("COM_OF_LOSS_T", -1.0),
    ],
)
def test_refused_parameter_set_echoes_the_value_in_force(ground, name, value):
    ground.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    before = ground.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == name).param_value
    ground.conn.mav.param_set_send(1, 1, name.encode(), value, m.MAV_PARAM_TYPE_REAL32)
    echo = ground.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == name)
    assert echo.param_value == before and echo.param_type == m.MAV_PARAM_TYPE_REAL32


def test_unknown_parameter_set_gets_no_value(ground):
    ground.drain()
    ground.conn.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, m.MAV_PARAM_TYPE_REAL32)
    assert ground.collect("PARAM_VALUE", 1.5) == []


def test_battery_capacity_parameter_set_is_echoed_and_used(ground):
    ground.conn.mav.param_set_send(1, 1, b"BAT1_CAPACITY", 500.0, m.MAV_PARAM_TYPE_REAL32)
    echo = ground.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == "BAT1_CAPACITY")
    assert echo.param_value == pytest.approx(500.0)
    ground.set_interval(m.MAVLINK_MSG_ID_BATTERY_STATUS, 100_000)
    bs = ground.wait("BATTERY_STATUS", 5.0)
    ground.set_interval(m.MAVLINK_MSG_ID_BATTERY_STATUS, 0)
    # the time left follows from the new capacity: (500 mAh - used) / current
    expected_s = (500.0 - bs.current_consumed) * 3.6 / (bs.current_battery / 100.0)
    assert bs.time_remaining == pytest.approx(expected_s, rel=0.2)
    ground.conn.mav.param_set_send(1, 1, b"BAT1_CAPACITY", 250.0, m.MAV_PARAM_TYPE_REAL32)
    ground.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == "BAT1_CAPACITY")


# =========================================================== message intervals


def _attitude_period_ms(v: Vehicle, n: int = 8) -> set[int]:
    v.drain()
    t = [a.time_boot_ms for a in v.collect("ATTITUDE", 5.0, limit=n)]
    assert len(t) >= 2
    return {b - a for a, b in itertools.pairwise(t)}


def test_set_message_interval_changes_disables_and_restores_a_stream(ground):
    att = m.MAVLINK_MSG_ID_ATTITUDE
    assert _attitude_period_ms(ground) == {20}  # the API link's default, 50 Hz
    ground.set_interval(att, 100_000)
    assert _attitude_period_ms(ground) == {100}  # simulated time between samples
    ground.set_interval(att, -1)
    ground.drain()
    assert ground.collect("ATTITUDE", 1.5) == []
    ground.set_interval(att, 0)
    assert _attitude_period_ms(ground) == {20}


def test_request_message_sends_one_message(ground):
    home = m.MAVLINK_MSG_ID_HOME_POSITION
    ground.set_interval(home, -1)
    ground.drain()
    assert ground.collect("HOME_POSITION", 2.2) == []  # 0.5 Hz by default
    assert ground.command(m.MAV_CMD_REQUEST_MESSAGE, home) == m.MAV_RESULT_ACCEPTED
    assert len(ground.collect("HOME_POSITION", 1.5)) == 1
    assert ground.command(m.MAV_CMD_GET_HOME_POSITION) == m.MAV_RESULT_ACCEPTED
    assert len(ground.collect("HOME_POSITION", 1.5)) == 1
    ground.set_interval(home, 0)
    ground.wait("HOME_POSITION", 5.0)  # streamed again


# =========================================================== capabilities


def test_autopilot_version_capabilities_on_request(ground):
    claimed = (
        m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    )
    ground.drain()
    assert ground.collect("AUTOPILOT_VERSION", 1.5) == []  # not a stream
    assert ground.command(m.MAV_CMD_REQUEST_MESSAGE, 148) == m.MAV_RESULT_ACCEPTED
    first = ground.wait("AUTOPILOT_VERSION", 5.0)
    assert ground.command(m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == 0
    second = ground.wait("AUTOPILOT_VERSION", 5.0)
    for av in (first, second):
        assert av.capabilities == claimed  # nothing more: no FTP, C-cast, terrain, ...
        assert av.uid & 0xFF == 1  # vehicle 1
        major, minor, patch = telemetry.SOFTWARE_VERSION
        assert av.flight_sw_version == major << 24 | minor << 16 | patch << 8


# =========================================================== flight (the flyer)


def _samples(v: Vehicle, seconds: float = 1.0) -> tuple[Any, Any]:
    """The latest LOCAL_POSITION_NED and GLOBAL_POSITION_INT of one tick."""
    lpn: dict[int, Any] = {}
    gpi: dict[int, Any] = {}
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        msg = v.wait(["LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"], 5.0)
        (lpn if msg.get_type() == "LOCAL_POSITION_NED" else gpi)[msg.time_boot_ms] = msg
        both = sorted(set(lpn) & set(gpi))
        if both and len(lpn) > 10:
            return lpn[both[-1]], gpi[both[-1]]
    raise AssertionError("no LOCAL_POSITION_NED and GLOBAL_POSITION_INT of the same tick")


_A, _F = 6378137.0, 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)


def _ned_offset_m(lat0: float, lon0: float, alt_m: float, lat1: float, lon1: float):
    """North and east metres from (lat0, lon0) to (lat1, lon1), WGS-84 radii of
    curvature (flat over a few metres: an independent check of protocol.frames)."""
    phi = math.radians(lat0)
    w = 1.0 - _E2 * math.sin(phi) ** 2
    r_north = _A * (1.0 - _E2) / w**1.5 + alt_m
    r_east = (_A / math.sqrt(w) + alt_m) * math.cos(phi)
    return math.radians(lat1 - lat0) * r_north, math.radians(lon1 - lon0) * r_east


def _airborne(v: Vehicle) -> None:
    """Armed, in the air, in Hold (from whatever state a previous test left)."""
    hb = v.heartbeat()
    ess = v.wait("EXTENDED_SYS_STATE")
    if hb.base_mode & 128 and ess.landed_state == m.MAV_LANDED_STATE_IN_AIR:
        if hb.custom_mode != HOLD:
            assert v.command(m.MAV_CMD_DO_SET_MODE, 1, 4, 3) == 0
        return
    assert v.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert v.command(m.MAV_CMD_NAV_TAKEOFF, *(NAN,) * 7) == 0
    v.heartbeat(lambda h: h.custom_mode == HOLD, 30.0)


def test_command_int_arm_and_takeoff_climb_with_ned_signs(flyer):
    ess = flyer.wait("EXTENDED_SYS_STATE")
    if ess.landed_state != m.MAV_LANDED_STATE_ON_GROUND:  # only if run out of order
        flyer.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
        flyer.wait("EXTENDED_SYS_STATE", 20.0, lambda e: e.landed_state == 1)
    assert (
        flyer.command_int(m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_FRAME_GLOBAL, p=(1, 0, 0, 0)) == 0
    )
    rel = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    got = flyer.command_int(
        m.MAV_CMD_NAV_TAKEOFF, rel, p=(NAN, NAN, NAN, NAN), x=INT32_MAX, y=INT32_MAX, z=3.0
    )
    assert got == m.MAV_RESULT_ACCEPTED
    climbing = flyer.wait("LOCAL_POSITION_NED", 10.0, lambda p: p.z < -1.0)
    assert climbing.vz < -0.3  # up is negative in NED
    flyer.heartbeat(lambda h: h.custom_mode == HOLD, 30.0)
    lpn, gpi = _samples(flyer)
    assert lpn.z == pytest.approx(-3.0, abs=0.15) and gpi.relative_alt == pytest.approx(
        3000, abs=150
    )
    ess = flyer.wait("EXTENDED_SYS_STATE", 5.0)
    assert ess.landed_state == m.MAV_LANDED_STATE_IN_AIR


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def test_frame_signs_and_heading_in_hover(flyer):
    _airborne(flyer)
    home = flyer.wait("HOME_POSITION", 5.0)
    lpn, gpi = _samples(flyer)
    assert lpn.z < -2.0 and gpi.relative_alt > 2000  # NED down negative, height positive
    assert gpi.relative_alt == pytest.approx(-(lpn.z - home.z) * 1000.0, abs=2)
    assert gpi.alt - home.altitude == pytest.approx(gpi.relative_alt, abs=2)
    # p4 of DO_REPOSITION is a heading (deg from north, clockwise); ATTITUDE.yaw
    # is the same angle in [-pi, pi], GLOBAL_POSITION_INT.hdg in cdeg 0..35999
    for heading_deg in (180.0, 270.0):
        assert flyer.command(m.MAV_CMD_DO_REPOSITION, -1, 0, 0, heading_deg, NAN, NAN, NAN) == 0
        want = math.atan2(math.sin(math.radians(heading_deg)), math.cos(math.radians(heading_deg)))
        flyer.wait(
            "ATTITUDE",
            15.0,
            lambda a, w=want: abs(_wrap(a.yaw - w)) < 0.02 and abs(a.yawspeed) < 0.05,
        )
        _, gpi = _samples(flyer)
        assert abs((gpi.hdg - heading_deg * 100 + 18000) % 36000 - 18000) < 150
        q = flyer.wait("ATTITUDE_QUATERNION", 5.0)
        yaw_q = math.atan2(2 * (q.q1 * q.q4 + q.q2 * q.q3), 1 - 2 * (q.q3**2 + q.q4**2))
        assert abs(_wrap(yaw_q - want)) < 0.05
    # turning in place moved nothing
    lpn2, _ = _samples(flyer)
    assert math.dist((lpn.x, lpn.y, lpn.z), (lpn2.x, lpn2.y, lpn2.z)) < 0.15


def test_do_reposition_command_int_holds_at_the_global_target(flyer):
    _airborne(flyer)
    home = flyer.wait("HOME_POSITION", 5.0)
    lpn, gpi = _samples(flyer)
    # 3 m north, 2 m east of here, 3.5 m above home
    phi = math.radians(gpi.lat * 1e-7)
    w = 1.0 - _E2 * math.sin(phi) ** 2
    dlat = math.degrees(3.0 / (_A * (1.0 - _E2) / w**1.5))
    dlon = math.degrees(2.0 / (_A / math.sqrt(w) * math.cos(phi)))
    lat, lon = round(gpi.lat + dlat * 1e7), round(gpi.lon + dlon * 1e7)
    got = flyer.command_int(
        m.MAV_CMD_DO_REPOSITION,
        m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        p=(-1, 0, 0, NAN),
        x=lat,
        y=lon,
        z=3.5,
    )
    assert got == m.MAV_RESULT_ACCEPTED
    goal = (lpn.x + 3.0, lpn.y + 2.0, home.z - 3.5)
    flyer.wait(
        "LOCAL_POSITION_NED",
        20.0,
        lambda p: math.dist((p.x, p.y, p.z), goal) < 0.1 and abs(p.vx) + abs(p.vy) < 0.1,
    )
    assert flyer.heartbeat().custom_mode == HOLD


def test_geodetic_position_agrees_with_local_position_and_home(flyer):
    _airborne(flyer)
    home = flyer.wait("HOME_POSITION", 5.0)
    # home is the launch point: 2 m south and 1 m east of the origin (--home)
    assert (home.x, home.y) == pytest.approx((FLYER_START[1], FLYER_START[0]), abs=1e-6)
    n, e = _ned_offset_m(*FLYER_HOME, home.latitude * 1e-7, home.longitude * 1e-7)
    assert (n, e) == pytest.approx((home.x, home.y), abs=0.02)
    assert home.altitude * 1e-3 == pytest.approx(FLYER_HOME[2], abs=0.002)
    lpn, gpi = _samples(flyer)
    n, e = _ned_offset_m(
        home.latitude * 1e-7,
        home.longitude * 1e-7,
        home.altitude * 1e-3,
        gpi.lat * 1e-7,
        gpi.lon * 1e-7,
    )
    assert (n, e) == pytest.approx((lpn.x - home.x, lpn.y - home.y), abs=0.03)
    assert (gpi.alt - home.altitude) * 1e-3 == pytest.approx(-(lpn.z - home.z), abs=0.01)
    assert (gpi.vx, gpi.vy, gpi.vz) == pytest.approx(
        (lpn.vx * 100, lpn.vy * 100, lpn.vz * 100), abs=1
    )
    # GPS_RAW_INT is the same fix as GLOBAL_POSITION_INT of its tick (sent just before)
    last: dict[int, Any] = {}
    gps = flyer.wait(
        ["GLOBAL_POSITION_INT", "GPS_RAW_INT"],
        5.0,
        lambda g: g.get_type() == "GPS_RAW_INT" or bool(last.update({g.time_boot_ms: g})),
    )
    same = last[gps.time_usec // 1000]
    assert (gps.lat, gps.lon, gps.alt) == (same.lat, same.lon, same.alt)


def test_battery_drains_in_flight(flyer):
    _airborne(flyer)

    def pair() -> tuple[Any, Any]:
        """A BATTERY_STATUS and the SYS_STATUS of the same tick (sent just before it)."""
        last_sys = None
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            msg = flyer.wait(["SYS_STATUS", "BATTERY_STATUS"], 5.0)
            if msg.get_type() == "SYS_STATUS":
                last_sys = msg
            elif last_sys is not None:
                return msg, last_sys
        raise AssertionError("no BATTERY_STATUS")

    first, sys1 = pair()
    time.sleep(3.0)
    flyer.drain()
    second, sys2 = pair()
    for bs, ss in ((first, sys1), (second, sys2)):
        assert (
            bs.type == m.MAV_BATTERY_TYPE_LIPO and bs.charge_state == m.MAV_BATTERY_CHARGE_STATE_OK
        )
        assert 100 < bs.current_battery < 400  # hover: about 1.7 A (cA)
        assert (bs.voltages[0], bs.current_battery) == (ss.voltage_battery, ss.current_battery)
        assert bs.battery_remaining == ss.battery_remaining and 0 < bs.time_remaining < 3600
        assert bs.voltages[0] < 4100  # sagging under load
    assert second.current_consumed > first.current_consumed
    assert second.energy_consumed >= first.energy_consumed
    assert second.battery_remaining <= first.battery_remaining


Setpoint = Callable[[float], tuple[int, tuple[float, float, float, float, float, float], float]]


class OffboardClient:
    """Streams SET_POSITION_TARGET_LOCAL_NED at 20 Hz (as MAVSDK does) while it
    reads the vehicle's messages; consecutive `stream` calls keep the stream
    going without a gap."""

    def __init__(self, v: Vehicle) -> None:
        self.v = v
        self.lpn_ms: int | None = None
        """time_boot_ms of the latest LOCAL_POSITION_NED received."""
        self.lpn_ms_at_last_send: int | None = None

    def stream(
        self,
        setpoint: Setpoint,
        seconds: float,
        until: Callable[[Any], bool] = lambda msg: False,
        then: Callable[[], None] | None = None,
    ) -> Any:
        """Stream for `seconds`, or until a message satisfies `until` (returned);
        `then` runs once after 0.3 s of setpoints (e.g. the switch to Offboard)."""
        t0 = time.monotonic()
        next_send = t0
        while (now := time.monotonic()) - t0 < seconds:
            if now >= next_send:
                mask, (x, y, z, vx, vy, vz), yaw = setpoint(now - t0)
                self.v.conn.mav.set_position_target_local_ned_send(
                    0, 1, 1, m.MAV_FRAME_LOCAL_NED, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw, 0
                )
                self.lpn_ms_at_last_send = self.lpn_ms
                next_send += 0.05
            if then is not None and now - t0 > 0.3:
                then()
                then = None
            msg = self.v.conn.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            if msg.get_type() == "LOCAL_POSITION_NED":
                self.lpn_ms = msg.time_boot_ms
            elif msg.get_type() in KEPT:
                self.v.backlog.append(msg)
            if until(msg):
                return msg
        return None


POS_YAW = 0b1001_1111_1000  # MAVSDK's set_position_ned: position and yaw
VEL_ONLY = 0b1101_1100_0111  # velocity only (position, acceleration, yaw ignored)
POS_VEL = 0b1101_1100_0000  # position with velocity feed-forward, yaw


def _lpn(cond: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda msg: msg.get_type() == "LOCAL_POSITION_NED" and cond(msg)


def test_offboard_position_velocity_and_mixed_setpoints(flyer):
    _airborne(flyer)
    lpn, _ = _samples(flyer)
    goal = (lpn.x + 2.0, lpn.y - 1.0, -3.0)
    client = OffboardClient(flyer)
    acks: list[Any] = []
    seen_offboard = []

    def watch(msg: Any) -> bool:
        if msg.get_type() == "COMMAND_ACK" and msg.command == m.MAV_CMD_DO_SET_MODE:
            acks.append(msg)
        if msg.get_type() == "HEARTBEAT" and msg.custom_mode == OFFBOARD:
            seen_offboard.append(msg)
        return (
            bool(seen_offboard)
            and msg.get_type() == "LOCAL_POSITION_NED"
            and math.dist((msg.x, msg.y, msg.z), goal) < 0.1
        )

    at_goal = client.stream(
        lambda t: (POS_YAW, (*goal, NAN, NAN, NAN), 0.0),  # yaw 0: nose north
        30.0,
        watch,
        then=lambda: flyer.send_long(m.MAV_CMD_DO_SET_MODE, 1, 6, 0),
    )
    assert [a.result for a in acks] == [m.MAV_RESULT_ACCEPTED]
    assert at_goal is not None, "position setpoint not reached in Offboard"
    north = client.stream(
        lambda t: (POS_YAW, (*goal, NAN, NAN, NAN), 0.0),
        10.0,
        lambda a: a.get_type() == "ATTITUDE" and abs(a.yaw) < 0.03,
    )
    assert north is not None, "did not turn to heading 0"
    # velocity only, the ignored fields NaN: 0.5 m/s north
    fast = client.stream(
        lambda t: (VEL_ONLY, (NAN, NAN, NAN, 0.5, 0.0, 0.0), NAN),
        10.0,
        _lpn(lambda p: abs(p.vx - 0.5) < 0.05 and abs(p.vy) < 0.05 and abs(p.vz) < 0.05),
    )
    assert fast is not None, "velocity setpoint not followed"
    # a position moving east at 0.4 m/s, with that velocity as feed-forward
    p0 = (fast.x, fast.y, -3.0)
    track: list[Any] = []
    client.stream(
        lambda t: (POS_VEL, (p0[0], p0[1] + 0.4 * t, p0[2], 0.0, 0.4, 0.0), 0.0),
        6.0,
        _lpn(lambda p: bool(track.append(p))),
    )
    settled = track[len(track) * 2 // 3 :]
    assert settled and all(abs(p.vy - 0.4) < 0.1 and abs(p.vx) < 0.1 for p in settled)
    assert all(abs(p.x - p0[0]) < 0.3 and abs(p.z - p0[2]) < 0.2 for p in settled)


def test_offboard_stream_loss_falls_back_to_hold_within_1_s(flyer):
    _airborne(flyer)
    lpn, _ = _samples(flyer)
    here = (lpn.x, lpn.y, lpn.z)
    client = OffboardClient(flyer)

    def hold_here(t: float):
        return POS_YAW, (*here, NAN, NAN, NAN), 0.0

    in_offboard = client.stream(
        hold_here,
        15.0,
        lambda msg: msg.get_type() == "HEARTBEAT" and msg.custom_mode == OFFBOARD,
        then=lambda: flyer.send_long(m.MAV_CMD_DO_SET_MODE, 1, 6, 0),
    )
    assert in_offboard is not None
    client.stream(hold_here, 1.0)  # then the stream stops
    # the vehicle's time just before the last setpoint left: it arrived later
    sent_ms = client.lpn_ms_at_last_send
    assert sent_ms is not None
    # CURRENT_MODE goes out at the first telemetry after a mode change (HEARTBEAT
    # stays at 1 Hz), with that tick's samples before it in the datagram
    flyer.wait("CURRENT_MODE", 10.0, lambda c: c.custom_mode == HOLD)
    hold_ms = flyer.wait("LOCAL_POSITION_NED", 5.0).time_boot_ms  # at or after the switch
    assert 0.4 <= (hold_ms - sent_ms) / 1000.0 <= 1.0  # COM_OF_LOSS_T 0.5 s, plus ticks
    text = flyer.wait("STATUSTEXT", 5.0, lambda s: "setpoints lost" in s.text)
    assert text.severity == m.MAV_SEVERITY_WARNING and "Hold" in text.text


def test_land_disarms_by_itself_with_statustext(flyer):
    _airborne(flyer)
    flyer.drain()
    assert flyer.command(m.MAV_CMD_NAV_LAND, 0, 0, 0, NAN) == m.MAV_RESULT_ACCEPTED
    texts: list[str] = []
    flyer.wait("STATUSTEXT", 40.0, lambda s: texts.append(s.text) or "Disarmed" in s.text)
    assert texts.index("Landing detected") < texts.index("Disarmed after landing")
    assert not flyer.armed()
    assert flyer.wait("EXTENDED_SYS_STATE").landed_state == m.MAV_LANDED_STATE_ON_GROUND

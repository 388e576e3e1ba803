"""MAVLink conformance of a real vehicle process, driven by a plain pymavlink
client: one test per rule of the vehicle's MAVLink surface (issue 4).

Two vehicle processes serve the module:
- `ground`: stays on the ground, disarmed between tests (identity, streams,
  every command result code, ACK addressing and retries, parameters, message
  intervals, targeting, capabilities, STATUSTEXT, the mission, fence and rally
  protocol, protocol version, available and current modes);
- `flyer`: flies, the tests in file order (each first brings the vehicle to
  the state it needs): COMMAND_INT arm and takeoff, frame signs and heading,
  DO_REPOSITION, geodetic consistency, battery drain, offboard and its loss,
  the geofence (a breach, a reposition outside, fences refused in flight),
  manual control in Position mode and its loss, landing.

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

from protocol import frames
from protocol.mavlink import (
    INT32_MAX,
    MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME,
    parse_datagram,
    px4_custom_mode,
)
from protocol.mavlink import new_parser as our_parser
from protocol.ports import PortPlan, free_port_offset
from swarm_sitl.conform.client import Client
from swarm_sitl.conform.link import Link, parse_endpoint
from swarm_sitl.conform.messages import new_parser
from swarm_sitl.conform.registry import Context, Limits, Result, Status, check_rule
from vehicle_sim.autopilot import parameters, telemetry

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "swarm_sitl.cli"]
m = mavutil.mavlink
NAN = math.nan
CLIENT = (200, 190)  # our pymavlink client's system and component
HOLD = px4_custom_mode(4, 3)
OFFBOARD = px4_custom_mode(6, 0)
ACK_QUIET_S = 0.6  # after an ACK, how long we listen for a (wrong) second one
KEPT = {"STATUSTEXT", "HOME_POSITION", "AUTOPILOT_VERSION", "PROTOCOL_VERSION", "AVAILABLE_MODES"}
"""Events and one-shots, kept while waiting for something else (an ACK first)."""
FLYER_HOME = (-33.85, 151.2, 20.0)  # southern and eastern hemisphere
FLYER_START = (1.0, -2.0, 0.0)  # ENU: 1 m east, 2 m south of the origin
CURRENT_MODE_ID = 436
OURS = Limits(
    heartbeat_min_hz=0.6,
    heartbeat_max_hz=1.5,
    sequence_gap_fraction=0.0,  # loopback loses nothing: every gap would be ours
    horizontal_m=0.03,
    vertical_m=0.01,
    velocity_cmps=1.0,
    attitude_rad=0.05,
    heading_cdeg=150.0,
    interval_ms=0.0,  # simulated time between samples: exact
)
"""The conformance rules' tolerances for our simulator (one instant's messages
from one state, no estimator): far tighter than for any autopilot."""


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

    def rule(self, rule_id: str) -> Result:
        """One conformance rule (swarm_sitl.conform, the same definition that
        `swarm-sitl conform` runs) on this vehicle, with our tight limits: the
        pymavlink client steps aside while the rule's client holds the port."""
        api = self.plan.vehicle_api_remote(1)[1]
        self.conn.close()
        link = Link(parse_endpoint(f"udpin:127.0.0.1:{api}"), new_parser(0, 0))
        try:
            client = Client(link, 1)
            assert client.find_target(10.0) is not None
            return check_rule(rule_id, Context(client, OURS))
        finally:
            link.close()
            self.conn = mavutil.mavlink_connection(
                f"udpin:127.0.0.1:{api}", source_system=CLIENT[0], source_component=CLIENT[1]
            )
            self.backlog.clear()
            self.wait("HEARTBEAT", 10.0)
            self.conn.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def passes(self, *rule_ids: str) -> None:
        for rule_id in rule_ids:
            res = self.rule(rule_id)
            assert res.status is Status.PASS, f"{rule_id}: {res.detail}"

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
            if msg.get_type().startswith("UNKNOWN_"):
                msg = _newer(msg)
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


def _newer(unknown: Any) -> Any:
    """A message pymavlink's `all` dialect does not know (PROTOCOL_VERSION is newer),
    decoded by protocol.mavlink's; unchanged if that fails too."""
    msgs, _ = parse_datagram(our_parser(), bytes(unknown.get_msgbuf()))
    return msgs[0] if len(msgs) == 1 else unknown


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
    """Rule heartbeat.rate, with our bounds 0.6..1.5 Hz."""
    ground.passes("heartbeat.present", "heartbeat.rate")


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
    # rules link.sequence (with no loss allowed) and link.mavlink2
    ground.passes("link.sequence", "link.mavlink2")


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
    ground.passes("heartbeat.content", "modes.heartbeat-decode")
    hb = ground.heartbeat()
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, m.MAV_COMP_ID_AUTOPILOT1)
    assert hb.type == m.MAV_TYPE_QUADROTOR and hb.autopilot == m.MAV_AUTOPILOT_PX4
    assert hb.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # modes decode
    assert not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == HOLD and hb.system_status == m.MAV_STATE_STANDBY
    assert hb.mavlink_version == 3


def test_sys_status_sensor_bits_prearm_check_and_battery(ground):
    ground.passes("telemetry.streams", "telemetry.sys-status")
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
    ground.passes("telemetry.landed-state", "identity.home-position")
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
        pytest.param(m.MAV_CMD_REQUEST_MESSAGE, (12345,), m.MAV_RESULT_UNSUPPORTED, id="req-12345"),
        pytest.param(m.MAV_CMD_REQUEST_MESSAGE, (NAN,), m.MAV_RESULT_DENIED, id="req-nan"),
        pytest.param(m.MAV_CMD_SET_MESSAGE_INTERVAL, (30, NAN), m.MAV_RESULT_DENIED, id="iv-nan"),
        pytest.param(m.MAV_CMD_SET_MESSAGE_INTERVAL, (30, -5), m.MAV_RESULT_DENIED, id="iv-neg"),
        pytest.param(m.MAV_CMD_DO_SET_STANDARD_MODE, (99,), m.MAV_RESULT_FAILED, id="std-99"),
        pytest.param(
            m.MAV_CMD_DO_SET_MISSION_CURRENT, (0,), m.MAV_RESULT_TEMPORARILY_REJECTED, id="cur"
        ),
        pytest.param(m.MAV_CMD_DO_CHANGE_SPEED, (1, 50.0), m.MAV_RESULT_DENIED, id="speed-50"),
        pytest.param(m.MAV_CMD_DO_CHANGE_SPEED, (1, NAN), m.MAV_RESULT_DENIED, id="speed-nan"),
    ],
)
def test_command_long_result_codes_one_ack_to_the_sender(ground, command, params, expected):
    assert ground.command(command, *params) == expected


def test_position_mode_is_left_for_hold(ground):
    """(The parametrized cases leave Position or Hold: back to Hold.)"""
    assert ground.command(m.MAV_CMD_DO_SET_MODE, 1, 4, 3) == m.MAV_RESULT_ACCEPTED
    assert ground.heartbeat(lambda hb: hb.custom_mode == HOLD).custom_mode == HOLD


def test_unknown_commands_one_ack_to_the_sender_long_and_int(ground):
    """Rules commands.ack (confirmation 0 and 1) and commands.command-int."""
    ground.passes("commands.ack", "commands.command-int", "commands.request-message")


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
    ground.passes("commands.targeting")  # commands: other system, other component, 0, (0, 0)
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
    ground.passes("params.list", "params.read", "params.set-echo")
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
        ("GF_ACTION", 4.0),  # flight termination: not offered
        ("GF_MAX_HOR_DIST", -5.0),
        ("NAV_RCL_ACT", 7.0),
        ("MPC_HOLD_DZ", 0.9),
    ],
)
def test_refused_parameter_set_echoes_the_value_in_force(ground, name, value):
    ground.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    before = ground.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == name).param_value
    ground.conn.mav.param_set_send(1, 1, name.encode(), value, m.MAV_PARAM_TYPE_REAL32)
    echo = ground.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == name)
    assert echo.param_value == before and echo.param_type == m.MAV_PARAM_TYPE_REAL32


def test_unknown_parameter_set_gets_no_value(ground):
    ground.passes("params.set-unknown")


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
    ground.passes("commands.message-interval")  # 200 ms exactly, -1 off, 0 back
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
        # the mission microservice (issue 17): INT items, float items, fence, rally
        | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    )
    ground.passes("identity.autopilot-version", "identity.protocol-version")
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


# =========================================================== mission, fence and rally


GROUND_HOME = frames.Home()  # the ground vehicle's origin (default --home), start 2 E 3 N
MISSION, FENCE, RALLY = 0, 1, 2
REL = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def _ll(home: frames.Home, east: float, north: float) -> tuple[int, int]:
    lat, lon, _ = frames.enu_to_geodetic(home, (east, north, 0.0))
    return round(lat * 1e7), round(lon * 1e7)


def _item(seq, cmd, xy=(0, 0), z=0.0, p1=0.0, p2=0.0, t=MISSION, frame=REL):
    return m.MAVLink_mission_item_int_message(
        1, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, NAN, xy[0], xy[1], z, t
    )


def _ours(msg: Any) -> Any:
    """`msg` decoded by protocol.mavlink's dialect (the opaque-id extensions that
    pymavlink's `all` lacks)."""
    (out,), _ = parse_datagram(our_parser(), bytes(msg.get_msgbuf()))
    return out


def _upload(v: Vehicle, items: list[Any], t: int = MISSION) -> tuple[Any, list[int]]:
    """Answer the vehicle's requests with `items`: (the final MISSION_ACK, the seqs asked)."""
    v.drain()
    v.conn.mav.mission_count_send(1, 1, len(items), t)
    asked = []
    while True:
        msg = v.wait(["MISSION_REQUEST_INT", "MISSION_ACK"], 5.0)
        if msg.get_type() == "MISSION_ACK":
            assert (msg.target_system, msg.target_component) == CLIENT
            return _ours(msg), asked
        assert msg.mission_type == t and (msg.target_system, msg.target_component) == CLIENT
        asked.append(msg.seq)
        v.conn.mav.send(items[msg.seq])


def _download(v: Vehicle, t: int = MISSION) -> tuple[Any, list[Any]]:
    v.drain()
    v.conn.mav.mission_request_list_send(1, 1, t)
    count = _ours(v.wait("MISSION_COUNT", 5.0, lambda c: c.mission_type == t))
    got = []
    for seq in range(count.count):
        v.conn.mav.mission_request_int_send(1, 1, seq, t)
        got.append(v.wait("MISSION_ITEM_INT", 5.0, lambda i, s=seq: i.seq == s))
    v.conn.mav.mission_ack_send(1, 1, 0, t)
    return count, got


def _square_fence(home: frames.Home, centre: tuple[float, float], half_m: float) -> list[Any]:
    cx, cy = centre
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    cmd = m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    return [
        _item(i, cmd, _ll(home, cx + sx * half_m, cy + sy * half_m), p1=4, t=FENCE)
        for i, (sx, sy) in enumerate(corners)
    ]


def _mission(n: int) -> list[Any]:
    wps = [_item(0, m.MAV_CMD_NAV_TAKEOFF, z=3.0)]
    for k in range(1, n):
        wps.append(_item(k, m.MAV_CMD_NAV_WAYPOINT, _ll(GROUND_HOME, 2.0 + k, 3.0), 3.0, p2=0.5))
    return wps


def _fields(i: Any) -> tuple:
    return (i.seq, i.frame, i.command, i.x, i.y, i.z, i.param1, i.param2, i.mission_type)


def test_mission_upload_is_requested_in_order_and_acked_with_the_plan_id(ground):
    ack, asked = _upload(ground, _mission(6))
    assert ack.type == m.MAV_MISSION_ACCEPTED and ack.mission_type == MISSION
    assert asked == list(range(6)) and ack.opaque_id != 0
    again, _ = _upload(ground, _mission(6))
    assert again.opaque_id == ack.opaque_id  # the same content, the same id
    other, _ = _upload(ground, _mission(5))
    assert other.opaque_id not in (0, ack.opaque_id)


def test_mission_download_is_the_upload_and_mission_current_names_its_id(ground):
    items = _mission(7)
    ack, _ = _upload(ground, items)
    count, got = _download(ground)
    assert count.count == 7 and count.opaque_id == ack.opaque_id
    assert [_fields(i) for i in got] == [_fields(i) for i in items]
    cur = _ours(ground.wait("MISSION_CURRENT", 3.0, lambda c: c.total == 7))
    assert cur.mission_id == ack.opaque_id and cur.seq == 0
    assert cur.mission_state == m.MISSION_STATE_NOT_STARTED


def test_fence_and_rally_plans_are_stored_served_and_cleared_with_clear_all(ground):
    fence = _square_fence(GROUND_HOME, (2.0, 3.0), 10.0)
    fence_ack, _ = _upload(ground, fence, FENCE)
    assert fence_ack.type == m.MAV_MISSION_ACCEPTED and fence_ack.mission_type == FENCE
    rally = [_item(0, m.MAV_CMD_NAV_RALLY_POINT, _ll(GROUND_HOME, 6.0, 3.0), 2.0, t=RALLY)]
    rally_ack, _ = _upload(ground, rally, RALLY)
    assert rally_ack.type == m.MAV_MISSION_ACCEPTED
    count, got = _download(ground, FENCE)
    assert count.opaque_id == fence_ack.opaque_id
    assert [_fields(i) for i in got] == [_fields(i) for i in fence]
    cur = _ours(ground.wait("MISSION_CURRENT", 3.0))
    assert (cur.fence_id, cur.rally_points_id) == (fence_ack.opaque_id, rally_ack.opaque_id)
    ss = ground.wait("SYS_STATUS", 3.0)
    bit = m.MAV_SYS_STATUS_GEOFENCE
    assert ss.onboard_control_sensors_present & bit and ss.onboard_control_sensors_health & bit
    ground.drain()
    ground.conn.mav.mission_clear_all_send(1, 1, m.MAV_MISSION_TYPE_ALL)
    ack = ground.wait("MISSION_ACK", 5.0)
    assert ack.type == m.MAV_MISSION_ACCEPTED
    for t in (MISSION, FENCE, RALLY):
        count, _ = _download(ground, t)
        assert count.count == 0 and _ours(count).opaque_id == 0
    ground.wait("SYS_STATUS", 3.0, lambda x: not x.onboard_control_sensors_present & bit)


def test_a_second_client_is_denied_while_an_upload_runs(ground):
    ground.drain()
    ground.conn.mav.mission_count_send(1, 1, 3, MISSION)
    ground.wait("MISSION_REQUEST_INT", 5.0, lambda r: r.seq == 0)
    mav = ground.conn.mav
    mav.srcSystem = 201  # another client on the same link
    try:
        mav.mission_count_send(1, 1, 2, MISSION)
        busy = ground.wait("MISSION_ACK", 5.0, lambda a: a.target_system == 201)
    finally:
        mav.srcSystem = CLIENT[0]
    assert busy.type == m.MAV_MISSION_DENIED
    mav.mission_ack_send(1, 1, m.MAV_MISSION_OPERATION_CANCELLED, MISSION)  # ours: cancelled
    time.sleep(0.3)
    ack, _ = _upload(ground, _mission(2))  # and the vehicle takes the next upload
    assert ack.type == m.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize(
    ("bad", "code"),
    [
        (_item(1, m.MAV_CMD_NAV_WAYPOINT, (950_000_000, 0), 3.0), m.MAV_MISSION_INVALID_PARAM5_X),
        (_item(1, m.MAV_CMD_NAV_WAYPOINT, (0, 0), NAN), m.MAV_MISSION_INVALID_PARAM7),
        (_item(1, m.MAV_CMD_NAV_WAYPOINT, (0, 0), 3.0, p2=-1.0), m.MAV_MISSION_INVALID_PARAM2),
        (_item(1, m.MAV_CMD_NAV_WAYPOINT, (0, 0), 3.0, frame=1), m.MAV_MISSION_UNSUPPORTED_FRAME),
        (_item(1, m.MAV_CMD_DO_JUMP, p1=9, p2=1, frame=2), m.MAV_MISSION_INVALID_PARAM1),
        (_item(1, 31337), m.MAV_MISSION_UNSUPPORTED),
    ],
)
def test_a_bad_item_ends_the_upload_with_its_code_and_keeps_the_plan(ground, bad, code):
    good, _ = _upload(ground, _mission(3))
    items = _mission(3)
    items[1] = bad
    ack, asked = _upload(ground, items)
    assert ack.type == code and asked == [0, 1]
    count, _ = _download(ground)
    assert _ours(count).opaque_id == good.opaque_id  # the old plan stands


def test_a_count_over_capacity_is_no_space(ground):
    ground.drain()
    ground.conn.mav.mission_count_send(1, 1, 501, MISSION)
    assert ground.wait("MISSION_ACK", 5.0).type == m.MAV_MISSION_NO_SPACE


def test_an_abandoned_upload_is_asked_again_5_times_then_cancelled(ground):
    ground.drain()
    ground.conn.mav.mission_count_send(1, 1, 2, MISSION)
    t0 = time.monotonic()
    requests = ground.collect(
        ["MISSION_REQUEST_INT", "MISSION_ACK"], 4.0, limit=7
    )  # 250 ms apart, then the cancellation
    kinds = [r.get_type() for r in requests]
    assert kinds == ["MISSION_REQUEST_INT"] * 6 + ["MISSION_ACK"], kinds
    assert all(r.seq == 0 for r in requests[:6])
    assert requests[-1].type == m.MAV_MISSION_OPERATION_CANCELLED
    assert time.monotonic() - t0 >= 1.4  # 5 retries x 250 ms, wall clock


def test_a_fence_with_home_outside_is_refused(ground):
    far = _square_fence(GROUND_HOME, (60.0, 60.0), 10.0)
    ack, _ = _upload(ground, far, FENCE)
    assert ack.type == m.MAV_MISSION_ERROR
    text = ground.wait("STATUSTEXT", 5.0, lambda s: "Fence refused" in s.text)
    assert "home outside" in text.text
    count, _ = _download(ground, FENCE)
    assert count.count == 0


# =========================================================== modes and protocol version


def test_protocol_version_on_request_and_by_command(ground):
    for command, p1 in ((m.MAV_CMD_REQUEST_MESSAGE, 300), (m.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1)):
        assert ground.command(command, p1) == m.MAV_RESULT_ACCEPTED
        pv = ground.wait("PROTOCOL_VERSION", 3.0)
        assert (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)


def test_available_modes_lists_every_mode_formation_as_an_external_mode(ground):
    assert ground.command(m.MAV_CMD_REQUEST_MESSAGE, 435, 0) == m.MAV_RESULT_ACCEPTED
    modes = ground.collect("AVAILABLE_MODES", 3.0, limit=8)
    assert sorted(x.mode_index for x in modes) == list(range(1, 9))
    assert {x.number_modes for x in modes} == {8}
    by_mode = {x.custom_mode: x for x in modes}
    formation = by_mode[px4_custom_mode(4, 11)]
    assert formation.standard_mode == 0 and formation.mode_name.rstrip("\x00") == "Formation"
    assert by_mode[px4_custom_mode(4, 4)].standard_mode == m.MAV_STANDARD_MODE_MISSION
    assert ground.command(m.MAV_CMD_REQUEST_MESSAGE, 435, 3) == m.MAV_RESULT_ACCEPTED
    (one,) = ground.collect("AVAILABLE_MODES", 1.5)
    assert one.mode_index == 3


def test_current_mode_follows_a_mode_change_and_standard_modes_are_flown(ground):
    position = px4_custom_mode(3, 0)
    assert ground.command(m.MAV_CMD_DO_SET_STANDARD_MODE, m.MAV_STANDARD_MODE_POSITION_HOLD) == 0
    cur = ground.wait("CURRENT_MODE", 3.0, lambda c: c.custom_mode == position)
    assert cur.standard_mode == m.MAV_STANDARD_MODE_POSITION_HOLD
    assert cur.intended_custom_mode == position
    assert ground.command(m.MAV_CMD_DO_SET_MODE, 1, 4, 3) == 0
    cur = ground.wait("CURRENT_MODE", 3.0, lambda c: c.custom_mode == HOLD)
    assert ground.heartbeat(lambda h: h.custom_mode == HOLD, 3.0)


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
    flyer.passes("frames.global-local", "frames.attitude")  # 3 cm, 1 cm, 1 cm/s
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
    # the mode every other tick (HEARTBEAT's own interval cannot be changed)
    flyer.set_interval(CURRENT_MODE_ID, 20_000)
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
    flyer.wait("CURRENT_MODE", 10.0, lambda h: h.custom_mode == HOLD)
    hold_ms = flyer.wait("LOCAL_POSITION_NED", 5.0).time_boot_ms  # at or after the switch
    assert 0.4 <= (hold_ms - sent_ms) / 1000.0 <= 1.0  # COM_OF_LOSS_T 0.5 s, plus ticks
    text = flyer.wait("STATUSTEXT", 5.0, lambda s: "setpoints lost" in s.text)
    assert text.severity == m.MAV_SEVERITY_WARNING and "Hold" in text.text
    flyer.set_interval(CURRENT_MODE_ID, 0)


FLYER = frames.Home(*FLYER_HOME)


def _here_enu(v: Vehicle) -> tuple[float, float, float]:
    lpn, _ = _samples(v)
    return frames.ned_to_enu((lpn.x, lpn.y, lpn.z))


def _repos(v: Vehicle, east: float, north: float, up: float) -> int:
    """DO_REPOSITION as COMMAND_INT (COMMAND_LONG's float32 latitude is 0.4 m coarse here)."""
    lat, lon, alt = frames.enu_to_geodetic(FLYER, (east, north, up))
    frame = m.MAV_FRAME_GLOBAL_INT
    return v.command_int(
        m.MAV_CMD_DO_REPOSITION, frame, p=(-1, 0, 0, NAN), x=round(lat * 1e7), y=round(lon * 1e7), z=alt
    )


def test_geofence_breach_holds_once_with_statustext_and_sys_status(flyer):
    _airborne(flyer)
    e, n, u = _here_enu(flyer)
    inclusion = _square_fence(FLYER, (e, n), 12.0)
    exc = m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    strip = [(e + 3.0, n - 4.0), (e + 4.0, n - 4.0), (e + 4.0, n + 4.0), (e + 3.0, n + 4.0)]
    exclusion = [_item(4 + i, exc, _ll(FLYER, x, y), p1=4, t=FENCE) for i, (x, y) in enumerate(strip)]
    ack, _ = _upload(flyer, inclusion + exclusion, FENCE)
    assert ack.type == m.MAV_MISSION_ACCEPTED
    bit = m.MAV_SYS_STATUS_GEOFENCE
    flyer.wait("SYS_STATUS", 3.0, lambda x: x.onboard_control_sensors_health & bit)
    flyer.drain()
    assert _repos(flyer, e + 7.0, n, u) == m.MAV_RESULT_ACCEPTED  # inside, across the strip
    texts = flyer.collect("STATUSTEXT", 8.0, lambda t: "Geofence" in t.text)
    assert [t.text for t in texts] == ["Geofence breached (fence): Hold"]  # once
    assert texts[0].severity == m.MAV_SEVERITY_CRITICAL
    ss = flyer.wait("SYS_STATUS", 3.0)
    assert ss.onboard_control_sensors_present & bit and not ss.onboard_control_sensors_health & bit
    x, _, _ = _here_enu(flyer)
    assert e + 2.9 < x < e + 4.0  # stopped in the strip, near its edge, not at the target
    assert flyer.heartbeat().custom_mode == HOLD
    # the operator takes over: back out of the strip, the geofence healthy again
    assert _repos(flyer, e, n, u) == m.MAV_RESULT_ACCEPTED
    flyer.wait("SYS_STATUS", 15.0, lambda x: x.onboard_control_sensors_health & bit)
    flyer.conn.mav.mission_clear_all_send(1, 1, FENCE)
    assert flyer.wait("MISSION_ACK", 5.0).type == m.MAV_MISSION_ACCEPTED


def _still(p: Any) -> bool:
    return math.sqrt(p.vx**2 + p.vy**2 + p.vz**2) < 0.05


def test_reposition_outside_the_geofence_is_denied_and_fences_leaving_the_vehicle_out_refused(
    flyer,
):
    _airborne(flyer)
    hx, hy, _ = FLYER_START  # home
    _, _, u = _here_enu(flyer)
    assert _repos(flyer, hx + 4.0, hy, u) == m.MAV_RESULT_ACCEPTED
    flyer.wait("LOCAL_POSITION_NED", 20.0, lambda p: abs(p.y - (hx + 4.0)) < 0.1 and _still(p))
    flyer.drain()
    ack, _ = _upload(flyer, _square_fence(FLYER, (hx, hy), 2.0), FENCE)  # home in, vehicle out
    assert ack.type == m.MAV_MISSION_ERROR
    assert "vehicle outside" in flyer.wait("STATUSTEXT", 5.0, lambda t: "Fence" in t.text).text
    ack, _ = _upload(flyer, _square_fence(FLYER, (hx, hy), 8.0), FENCE)
    assert ack.type == m.MAV_MISSION_ACCEPTED
    flyer.drain()
    assert _repos(flyer, hx + 12.0, hy, u) == m.MAV_RESULT_DENIED
    assert "outside the geofence" in flyer.wait("STATUSTEXT", 5.0).text
    assert _repos(flyer, hx + 1.0, hy, u) == m.MAV_RESULT_ACCEPTED
    flyer.conn.mav.mission_clear_all_send(1, 1, FENCE)
    assert flyer.wait("MISSION_ACK", 5.0).type == m.MAV_MISSION_ACCEPTED


class StickClient:
    """Sends MANUAL_CONTROL at 20 Hz (MAVSDK's minimum is 10) while it reads the
    vehicle's messages: a command in between (`then`) is sent without a gap in the
    sticks, which COM_RC_LOSS_T (0.5 s) would take for a loss."""

    def __init__(self, v: Vehicle) -> None:
        self.v = v
        self.mode: int | None = None
        """custom_mode of the latest CURRENT_MODE."""

    def send(
        self, x: int, y: int, z: int, r: int, seconds: float, target: int = 1, then=None
    ) -> Any:
        """Stream these sticks for `seconds` (`then()` after 0.3 s); the last
        LOCAL_POSITION_NED seen."""
        t0 = time.monotonic()
        next_send = t0
        last = None
        while (now := time.monotonic()) - t0 < seconds:
            if now >= next_send:
                self.v.conn.mav.manual_control_send(target, x, y, z, r, 0)
                next_send += 0.05
            if then is not None and now - t0 > 0.3:
                then()
                then = None
            msg = self.v.conn.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            if msg.get_type() == "LOCAL_POSITION_NED":
                last = msg
            elif msg.get_type() == "CURRENT_MODE":
                self.mode = msg.custom_mode
            elif msg.get_type() in KEPT:
                self.v.backlog.append(msg)
        return last

    def position_mode(self) -> None:
        """Sticks centred, then Position mode (PX4 wants the sticks first)."""
        self.send(0, 0, 500, 0, 1.5, then=lambda: self.v.send_long(m.MAV_CMD_DO_SET_MODE, 1, 3, 0))
        assert self.mode == POSITION


POSITION = px4_custom_mode(3, 0)


def test_manual_control_in_position_mode_moves_with_the_sticks_and_holds_centred(flyer):
    _airborne(flyer)
    sticks = StickClient(flyer)
    sticks.position_mode()
    yaw = flyer.wait("ATTITUDE", 0.2).yaw  # NED heading
    start = sticks.send(0, 0, 500, 0, 1.0)
    moved = sticks.send(700, 0, 500, 0, 3.0)  # forward
    dn, de = moved.x - start.x, moved.y - start.y
    along = dn * math.cos(yaw) + de * math.sin(yaw)
    across = abs(-dn * math.sin(yaw) + de * math.cos(yaw))
    assert along > 3.0 and across < 0.2 * along, (dn, de, yaw)
    assert abs(moved.z - start.z) < 0.2
    sticks.send(0, 0, 500, 0, 2.0)  # centred: it stops ...
    held = sticks.send(0, 0, 500, 0, 0.2)
    later = sticks.send(0, 0, 500, 0, 2.0)  # ... and stays
    assert math.dist((held.x, held.y, held.z), (later.x, later.y, later.z)) < 0.1
    for bad in ((700, 0, 500, 0, 2), (-32768, 1001, 500, 0, 1)):  # another system's; out of range
        sticks.send(*bad[:4], 0.3, target=bad[4])
        now = sticks.send(0, 0, 500, 0, 0.3)
        assert math.dist((now.x, now.y), (later.x, later.y)) < 0.1 and sticks.mode == POSITION
    sticks.send(-32768, 1001, 500, 0, 1.5)  # only refused sticks: they keep nothing alive
    assert sticks.mode == px4_custom_mode(4, 5)  # lost: NAV_RCL_ACT, Return
    assert flyer.command(m.MAV_CMD_DO_SET_MODE, 1, 4, 3) == 0


def test_manual_control_loss_in_position_mode_does_nav_rcl_act(flyer):
    _airborne(flyer)
    flyer.conn.mav.param_set_send(1, 1, b"NAV_RCL_ACT", 1.0, m.MAV_PARAM_TYPE_REAL32)  # Hold
    flyer.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == "NAV_RCL_ACT" and p.param_value == 1)
    sticks = StickClient(flyer)
    sticks.position_mode()
    last = sticks.send(0, 0, 500, 0, 1.0)  # then the stream stops
    flyer.wait("CURRENT_MODE", 10.0, lambda c: c.custom_mode == HOLD)
    hold_ms = flyer.wait("LOCAL_POSITION_NED", 5.0).time_boot_ms
    assert 0.4 <= (hold_ms - last.time_boot_ms) / 1000.0 <= 1.0  # COM_RC_LOSS_T 0.5 s
    text = flyer.wait("STATUSTEXT", 5.0, lambda s: "Manual control lost" in s.text)
    assert text.text == "Manual control lost: Hold" and text.severity == m.MAV_SEVERITY_CRITICAL
    flyer.conn.mav.param_set_send(1, 1, b"NAV_RCL_ACT", 2.0, m.MAV_PARAM_TYPE_REAL32)
    flyer.wait("PARAM_VALUE", 5.0, lambda p: p.param_id == "NAV_RCL_ACT" and p.param_value == 2)


def test_land_disarms_by_itself_with_statustext(flyer):
    _airborne(flyer)
    flyer.drain()
    assert flyer.command(m.MAV_CMD_NAV_LAND, 0, 0, 0, NAN) == m.MAV_RESULT_ACCEPTED
    texts: list[str] = []
    flyer.wait("STATUSTEXT", 40.0, lambda s: texts.append(s.text) or "Disarmed" in s.text)
    assert texts.index("Landing detected") < texts.index("Disarmed after landing")
    assert not flyer.armed()
    assert flyer.wait("EXTENDED_SYS_STATE").landed_state == m.MAV_LANDED_STATE_ON_GROUND

"""Every handler that takes a decoded message, fed hostile but well-formed
messages (protocol.fuzz: every message class of the dialect, fields from
hostile sets, decoded through the parser as a link decodes them): no exception
comes out, and the state it keeps stays finite.

Hypothesis drives the random streams (`st.randoms`), so a failure prints the
example to replay; the CI profile is derandomized (tests/conftest.py).
"""

from __future__ import annotations

import math
import random
import time
from typing import Any

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.intake import telemetry_fault
from gcs.recorder import TelemetryRecorder
from protocol import payloads
from protocol.faults import InputFaults
from protocol.frames import Home
from protocol.fuzz import FrameFuzzer, hostile_message, message_classes, pack
from protocol.mavlink import mavlink2 as m
from protocol.mavlink import new_parser, parse_datagram
from vehicle_sim.autopilot import commands as mav_commands
from vehicle_sim.autopilot import parameters, telemetry
from vehicle_sim.autopilot.modes import AutopilotParams, Mode, initial_autopilot
from vehicle_sim.autopilot.param_server import ParamServer
from vehicle_sim.core.dynamics import landed_state
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.node.inbox import FleetInbox

CLASSES = message_classes()
BY_NAME = {c.msgname: c for c in CLASSES}
PROPERTY = settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def _decoded(rng: random.Random, cls: type[Any], target: tuple[int, int] = (1, 1)) -> Any:
    """A hostile message of `cls` as a link hands it over: packed with a valid
    CRC, then decoded by the parser (char arrays become text, arrays lists)."""
    frame = pack(hostile_message(rng, cls, target), (rng.randint(1, 255), rng.randint(0, 255)))
    msgs, bad = parse_datagram(new_parser(), frame)
    assert not bad and len(msgs) == 1, cls.msgname
    return msgs[0]


def _finite(x: Any) -> bool:
    if isinstance(x, bool | str | bytes) or x is None:
        return True
    if isinstance(x, int | float):
        return math.isfinite(x)
    if isinstance(x, tuple | list):
        return all(_finite(v) for v in x)
    if hasattr(x, "__dataclass_fields__"):
        return all(_finite(getattr(x, f)) for f in x.__dataclass_fields__)
    return True


def test_the_fuzzer_makes_valid_frames_of_every_message_class() -> None:
    rng = random.Random(7)
    for cls in CLASSES:
        msg = _decoded(rng, cls)
        assert msg.get_type() == cls.msgname


def test_the_fuzzer_draws_every_class_and_never_an_order() -> None:
    fz = FrameFuzzer(seed=3)
    parser = new_parser()
    commands = []
    for frame in fz.frames(6000):
        (msg,), _ = parse_datagram(parser, frame)
        if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
            commands.append(msg.command)
    assert len(fz.kinds) == len(CLASSES)
    from protocol.fuzz import ORDERS

    assert commands and not set(commands) & ORDERS


# --- the vehicle's handlers -------------------------------------------------------------
@PROPERTY
@given(st.randoms(use_true_random=False), st.lists(st.sampled_from(
    ["PARAM_SET", "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST"]), min_size=1, max_size=8))
def test_parameter_server_takes_any_request_and_keeps_finite_values(
    rng: random.Random, kinds: list[str]
) -> None:
    server = ParamServer(VehicleParams(), AutopilotParams())
    sent: list[Any] = []
    for kind in kinds:
        server.handle(_decoded(rng, BY_NAME[kind]), kind, None, sent.append)
    tun = server.tunables(None)
    for spec in parameters.SPECS:
        value = parameters.get(tun, spec.name)
        assert math.isfinite(value) and spec.lo <= value <= spec.hi, spec.name
    for msg in sent:
        assert msg.get_type() == "PARAM_VALUE"


def test_a_non_ascii_parameter_id_is_refused_like_an_unknown_one() -> None:
    """Finding 1 of issue 14: this PARAM_SET ended a flying vehicle."""
    server = ParamServer(VehicleParams(), AutopilotParams())
    frame = pack(
        m.MAVLink_param_set_message(1, 1, "FORM_BÉTA".encode(), 2.0, m.MAV_PARAM_TYPE_REAL32),
        (255, 0),
    )
    (msg,), _ = parse_datagram(new_parser(), frame)
    sent: list[Any] = []
    why = server.handle(msg, "PARAM_SET", None, sent.append)
    assert why is not None and "ASCII" in why
    assert sent == [] and server.sets == {}


def _view(flying: bool) -> mav_commands.VehicleView:
    body = landed_state((1.0, 2.0, 0.0))
    ap = initial_autopilot(body)
    if flying:
        body = body._replace(pos_enu_m=(1.0, 2.0, 3.0), landed=False)
        ap = ap._replace(armed=True, mode=Mode.FORMATION)
    return mav_commands.VehicleView(
        ap, body, 12.0, AutopilotParams(), True, Home(), telemetry.MESSAGE_IDS
    )


@PROPERTY
@given(
    st.randoms(use_true_random=False),
    st.sampled_from(["COMMAND_LONG", "COMMAND_INT"]),
    st.booleans(),
    st.integers(0, 65535),
)
def test_command_decoder_takes_any_command_and_keeps_a_finite_autopilot(
    rng: random.Random, kind: str, flying: bool, command: int
) -> None:
    msg = _decoded(rng, BY_NAME[kind])
    msg.command = command if rng.random() < 0.5 else msg.command  # orders too, hostile params
    c = (
        mav_commands.from_command_long(msg)
        if kind == "COMMAND_LONG"
        else mav_commands.from_command_int(msg)
    )
    out = mav_commands.execute(c, _view(flying))
    assert isinstance(out.result, int) and 0 <= out.result <= 255
    ap = out.ap
    for vec in (ap.home_enu_m, ap.ref_enu_m, ap.target_enu_m):
        assert _finite(vec), (command, vec)
    assert math.isfinite(ap.yaw_rad)
    if out.interval is not None:
        name, us = out.interval
        assert name != "HEARTBEAT" and math.isfinite(us)


def test_the_heartbeat_cannot_be_slowed_or_stopped_by_a_message_interval() -> None:
    view = _view(True)
    for us in (-1.0, 1e38, 5e6, 1e9):
        c = mav_commands.CommandIn(
            m.MAV_CMD_SET_MESSAGE_INTERVAL, (-0.0, us, 0.0, 0.0), 0.0, 0.0, 0.0, None
        )
        out = mav_commands.execute(c, view)
        assert out.result == m.MAV_RESULT_DENIED and out.interval is None, us


@PROPERTY
@given(st.randoms(use_true_random=False))
def test_setpoint_decoder_takes_any_setpoint_and_returns_finite_ones(rng: random.Random) -> None:
    msg = _decoded(rng, BY_NAME["SET_POSITION_TARGET_LOCAL_NED"])
    if rng.random() < 0.5:
        msg.coordinate_frame = m.MAV_FRAME_LOCAL_NED
    sp, _ = mav_commands.decode_setpoint(msg, 3.0)
    if sp is not None:
        assert _finite(sp.pos_enu_m or ()) and _finite(sp.vel_enu_mps or ())
        assert sp.yaw_rad is None or math.isfinite(sp.yaw_rad)


# --- the ground station's intake ---------------------------------------------------------
TELEMETRY = [
    "LOCAL_POSITION_NED",
    "ATTITUDE_QUATERNION",
    "NAMED_VALUE_FLOAT",
    "NAMED_VALUE_INT",
    "DEBUG_VECT",
    "SYS_STATUS",
    "BATTERY_STATUS",
    "STATUSTEXT",
    "HEARTBEAT",
]


@PROPERTY
@given(
    st.randoms(use_true_random=False),
    st.lists(st.sampled_from([*TELEMETRY, "GLOBAL_POSITION_INT", "ATTITUDE"]), max_size=30),
    st.booleans(),
)
def test_hub_intake_lets_only_usable_telemetry_reach_the_recorder(
    rng: random.Random, kinds: list[str], realtime: bool
) -> None:
    rec = TelemetryRecorder(2)
    for k, kind in enumerate(kinds):
        msg = _decoded(rng, BY_NAME[kind])
        if rng.random() < 0.5:  # some usable values too, so both branches run
            _make_plausible(msg, rng)
        if telemetry_fault(msg) is None:
            rec.add(1, msg, 20 * k if realtime else None)
    for store in (rec.pos, rec.vel, rec.quat, rec.dhat):
        for samples in store.values():
            assert all(_finite(v) for v in samples.values())
    for report in rec.reports.values():
        assert all(math.isnan(v) or math.isfinite(v) for v in report.values())


def _make_plausible(msg: Any, rng: random.Random) -> None:
    for name in ("x", "y", "z", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed"):
        if hasattr(msg, name) and isinstance(getattr(msg, name), float):
            setattr(msg, name, rng.uniform(-5.0, 5.0))
    if msg.get_type() == "ATTITUDE_QUATERNION":
        msg.q1, msg.q2, msg.q3, msg.q4 = 1.0, 0.0, 0.0, 0.0
    if hasattr(msg, "time_boot_ms"):
        msg.time_boot_ms = rng.randint(0, 10_000)


def test_spoofed_telemetry_of_finding_2_is_refused_field_by_field() -> None:
    nan, inf = math.nan, math.inf
    bad = [
        m.MAVLink_local_position_ned_message(0, nan, 0, 0, 0, 0, 0),
        m.MAVLink_local_position_ned_message(0, 0, 0, 0, inf, 0, 0),
        m.MAVLink_local_position_ned_message(0, 1e38, 0, 0, 0, 0, 0),
        m.MAVLink_attitude_quaternion_message(0, nan, 0, 0, 0, 0, 0, 0),
        m.MAVLink_attitude_quaternion_message(0, 3.0, 0, 0, 0, 0, 0, 0),
        m.MAVLink_named_value_float_message(0, b"LDR_P50", inf),
        m.MAVLink_named_value_float_message(0, b"LDR_P50", -5.0),
        m.MAVLink_named_value_int_message(0, b"FORM_AVD", 99),
        m.MAVLink_debug_vect_message(b"DHAT", 0, nan, 0, 0),
    ]
    for msg in bad:
        assert telemetry_fault(msg) is not None, msg
    good = m.MAVLink_local_position_ned_message(0, 1.0, 2.0, -2.0, 0.1, 0, 0)
    assert telemetry_fault(good) is None
    assert telemetry_fault(m.MAVLink_named_value_float_message(0, b"LDR_P50", nan)) is None


# --- the zenoh intake ------------------------------------------------------------------
TAGS = ["config", "mesh", "poses", "leader", "proximity", "vehicle/2", "tick", "other"]
FIELD_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.text(max_size=40),
    st.binary(max_size=40),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5),
    st.none(),
    st.booleans(),
)


@st.composite
def zenoh_payloads(draw: st.DrawFn) -> bytes:
    kind = draw(st.integers(0, 2))
    if kind == 0:
        return draw(st.binary(max_size=300))
    names = ["LeaderState", "VehicleState", "Proximity", "ClockTick", "ScenarioConfig",
             "ObstacleMesh", "ObstaclePoses", "Nope"]  # fmt: skip
    body = draw(st.dictionaries(st.text(max_size=20), FIELD_VALUES, max_size=12))
    if kind == 2:  # a well-typed payload with one field replaced
        body = dict(_VALID[draw(st.integers(0, len(_VALID) - 1))])
        key = draw(st.sampled_from(sorted(body)))
        body[key] = draw(FIELD_VALUES)
    else:
        body["type"] = draw(st.sampled_from(names))
        body["schema"] = draw(st.sampled_from([1, 2, -1, "1"]))
    return msgspec.msgpack.encode(body)


_VALID = [
    msgspec.msgpack.decode(payloads.encode(p))
    for p in (
        payloads.LeaderState(
            t_s=1.0, pos_enu_m=(0, 0, 2), vel_enu_mps=(0.6, 0, 0), acc_enu_mps2=(0, 0, 0)
        ),
        payloads.Proximity(t_s=1.0, positions=((1, (0.0, 1.0, 2.0)),)),
        payloads.VehicleState(
            vid=2, t_s=1.0, tick=3, agent_pos_enu_m=(0, 0, 2), agent_vel_enu_mps=(0, 0, 0),
            pos_enu_m=(0, 0, 2), vel_enu_mps=(0, 0, 0), q_wxyz=(1, 0, 0, 0), armed=True,
            landed=False, mode="formation",
        ),
    )
]


@PROPERTY
@given(st.lists(st.tuples(st.sampled_from(TAGS), zenoh_payloads()), min_size=1, max_size=12))
def test_zenoh_intake_takes_any_payload_and_keeps_finite_state(
    samples: list[tuple[str, bytes]],
) -> None:
    logged: list[str] = []
    inbox = FleetInbox("f", 1, InputFaults("test", logged.append, time.monotonic))
    inbox.take_all((tag, 0.0, data) for tag, data in samples)
    assert inbox.faults.total == 0, logged  # every bad payload is a PayloadError, counted
    if inbox.leader is not None:
        assert _finite(inbox.leader.pos_enu_m) and _finite(inbox.leader.vel_enu_mps)
    if inbox.proximity is not None:
        assert all(_finite(p) for _, p in inbox.proximity.positions)
    for st_ in inbox.latest_neighbour.values():
        assert _finite(st_.agent_pos_enu_m) and _finite(st_.agent_vel_enu_mps)
    assert sum(inbox.rejected.values()) + len(inbox.leader_arrivals) <= len(samples)


def test_input_faults_are_counted_and_logged_once_per_period() -> None:
    now = [0.0]
    lines: list[str] = []
    f = InputFaults("vehicle 1", lines.append, lambda: now[0], log_period_s=10.0)
    assert f.refuse("PARAM_SET", "bad id", "255/0")
    for _ in range(5):
        assert not f.refuse("PARAM_SET", "bad id", "255/0")
    assert f.refuse("PARAM_SET", "other", "255/0")  # another reason: its own line
    now[0] = 10.0
    assert f.failed("COMMAND_LONG", ValueError("boom"))
    assert f.refuse("PARAM_SET", "bad id")
    assert len(lines) == 4 and "7 so far" in lines[-1] and "boom" in lines[2]
    assert f.as_dict() == {
        "COMMAND_LONG: ValueError": 1, "PARAM_SET: bad id": 7, "PARAM_SET: other": 1,
    }  # fmt: skip
    assert f.total == 9


def test_a_flood_of_many_kinds_is_summarised_not_logged_line_by_line() -> None:
    now = [0.0]
    lines: list[str] = []
    f = InputFaults("gcs", lines.append, lambda: now[0], log_period_s=10.0, lines_per_period=3)
    for k in range(50):
        f.refuse(f"KIND_{k}", "bad")
    assert len(lines) == 3 and f.total == 50
    now[0] = 10.0
    f.refuse("KIND_0", "bad")  # a new period: the summary, then this one's line
    assert "47 more input drops not logged" in lines[3] and "KIND_3" in lines[3]
    assert len(lines) == 5


@pytest.mark.parametrize("seed", [0, 1])
def test_recorder_arrays_stay_finite_after_hostile_telemetry(seed: int) -> None:
    """The stream of finding 2 at the function level: hostile telemetry mixed
    with a vehicle's own, only what passes the intake reaches the arrays."""
    from world.scenario import load_scenario

    scn = load_scenario("paper-dynamic")
    rec = TelemetryRecorder(scn.n_vehicles)
    rng = random.Random(seed)
    for k in range(50):
        for vid in range(1, scn.n_vehicles + 1):
            good = m.MAVLink_local_position_ned_message(20 * k, vid, 0.0, -2.0, 0.0, 0.0, 0.0)
            rec.add(vid, good)
            for kind in ("LOCAL_POSITION_NED", "NAMED_VALUE_INT", "DEBUG_VECT"):
                msg = _decoded(rng, BY_NAME[kind])
                msg.time_boot_ms = 20 * k
                if telemetry_fault(msg) is None:
                    rec.add(vid, msg)
    arrays = rec.trajectory(scn).arrays()
    assert np.isfinite(arrays["pos_enu_m"]).all() and len(arrays["t"]) == 50

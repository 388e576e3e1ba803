"""The vehicle's MAVLink surface without sockets: the battery model, capability
bits, telemetry builders, event texts, command decoding and the retry cache."""

from __future__ import annotations

import itertools
import math
import tomllib
from pathlib import Path

import pytest

from protocol import frames
from protocol.mavlink import (
    INT32_MAX,
    MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME,
    mavlink2,
    new_parser,
    parse_datagram,
)
from vehicle_sim.autopilot import commands as mav_commands
from vehicle_sim.autopilot import events, telemetry
from vehicle_sim.autopilot.modes import AutopilotParams, Mode, arm, initial_autopilot, takeoff
from vehicle_sim.core import battery as bat
from vehicle_sim.core.dynamics import hover_state, landed_state
from vehicle_sim.core.params import AirframeParams

m = mavlink2
AIR = AirframeParams()
BP = bat.BatteryParams()
HOVER = (AIR.hover_rotor_radps,) * 4
ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------ battery


def _fly(st: bat.BatteryState, rotors, seconds: float, p=BP, dt=0.01) -> bat.BatteryState:
    for _ in range(round(seconds / dt)):
        st = bat.step(st, rotors, dt, AIR, p)
    return st


def test_hover_draws_a_few_watts_and_empties_the_pack_in_minutes():
    power = bat.rotor_power_w(HOVER, AIR, BP) + BP.avionics_power_w
    assert 5.0 < power < 9.0  # Crazyflie-class vehicles: about 7 W in hover
    st, t = bat.initial_battery(BP), 0.0
    while bat.state_of_charge(st, BP) > 0.0:
        st = bat.step(st, HOVER, 0.1, AIR, BP)
        t += 0.1
    assert 6 * 60 < t < 10 * 60


def test_momentum_theory_power_grows_with_thrust_to_the_three_halves():
    p1 = bat.rotor_power_w(HOVER, AIR, BP)
    w2 = AIR.hover_rotor_radps * math.sqrt(2.0)  # twice the thrust per rotor
    p2 = bat.rotor_power_w((w2,) * 4, AIR, BP)
    assert p2 / p1 == pytest.approx(2.0**1.5)
    assert bat.rotor_power_w((0.0,) * 4, AIR, BP) == 0.0


def test_charge_is_the_integral_of_current_and_voltage_falls_with_charge_and_load():
    st = bat.initial_battery(BP)
    assert st.voltage_v == pytest.approx(4.2) and st.current_a == 0.0
    prev = st
    for _ in range(50):
        nxt = bat.step(prev, HOVER, 0.01, AIR, BP)
        assert nxt.consumed_mah - prev.consumed_mah == pytest.approx(nxt.current_a * 0.01 / 3.6)
        assert nxt.energy_j - prev.energy_j == pytest.approx(nxt.voltage_v * nxt.current_a * 0.01)
        prev = nxt
    later = _fly(prev, HOVER, 120.0)
    assert later.voltage_v < prev.voltage_v  # less charge, lower voltage
    # more thrust: more current and more sag at the same charge
    soc = bat.state_of_charge(later, BP)
    v_hover, i_hover = bat.terminal(bat.rotor_power_w(HOVER, AIR, BP), soc, BP)
    v_climb, i_climb = bat.terminal(bat.rotor_power_w((AIR.rotor_max_radps,) * 4, AIR, BP), soc, BP)
    assert i_climb > 2.5 * i_hover and v_climb < v_hover
    # terminal voltage = OCV - I R, and the power is delivered
    ocv = bat.cell_ocv_v(soc)
    assert v_hover == pytest.approx(ocv - i_hover * BP.internal_resistance_ohm)
    assert v_hover * i_hover == pytest.approx(bat.rotor_power_w(HOVER, AIR, BP))


def test_rotors_stopped_draw_only_the_avionics():
    st = _fly(bat.initial_battery(BP), (0.0,) * 4, 1.0)
    assert st.current_a * st.voltage_v == pytest.approx(BP.avionics_power_w)


def test_a_load_beyond_peak_power_is_clipped():
    v, i = bat.terminal(1e6, 1.0, BP)
    assert v == pytest.approx(4.2 / 2) and i == pytest.approx(4.2 / 2 / BP.internal_resistance_ohm)


def test_capacity_scales_the_drain_and_the_levels_follow_the_thresholds():
    big = bat.BatteryParams(capacity_mah=500.0)
    a = _fly(bat.initial_battery(BP), HOVER, 60.0)
    b = _fly(bat.initial_battery(big), HOVER, 60.0)
    assert 1.0 - bat.state_of_charge(b, big) == pytest.approx(
        (1.0 - bat.state_of_charge(a, BP)) / 2.0, rel=0.05
    )
    full = bat.BatteryState(0.0, 0.0, 4.0, 1.0)
    assert bat.charge_level(full, BP) == "ok"
    assert bat.charge_level(full._replace(consumed_mah=0.9 * 250), BP) == "low"
    assert bat.charge_level(full._replace(consumed_mah=0.95 * 250), BP) == "critical"
    assert bat.charge_level(full._replace(consumed_mah=260.0), BP) == "empty"
    assert bat.time_remaining_s(full, BP) == pytest.approx(250 * 3.6 / 1.0)
    assert bat.time_remaining_s(full._replace(current_a=0.0), BP) is None


def test_ocv_table_is_monotonic_and_clamped():
    socs = [i / 100 for i in range(101)]
    volts = [bat.cell_ocv_v(s) for s in socs]
    assert all(b > a for a, b in itertools.pairwise(volts))
    assert bat.cell_ocv_v(-1.0) == volts[0] and bat.cell_ocv_v(2.0) == volts[-1]


def test_inconsistent_battery_params_are_refused():
    with pytest.raises(ValueError):
        bat.BatteryParams(critical_fraction=0.2, low_fraction=0.1)
    with pytest.raises(ValueError):
        bat.BatteryParams(capacity_mah=0.0)


# ------------------------------------------------------------------ telemetry


def _roundtrip(msg):
    got, bad = parse_datagram(new_parser(), msg.pack(new_parser(1, 1)))
    assert not bad and len(got) == 1
    return got[0]


def test_capabilities_claim_exactly_what_is_implemented():
    claimed = {
        m.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        m.MAV_PROTOCOL_CAPABILITY_MISSION_INT,  # issue 17: the mission protocol
        m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,  # MISSION_ITEM taken, MISSION_REQUEST answered
        m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
        m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
    }
    assert sum(claimed) == telemetry.CAPABILITIES
    not_ours = (
        m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
        m.MAV_PROTOCOL_CAPABILITY_FTP,
        m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
        m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
    )
    assert not any(telemetry.CAPABILITIES & bit for bit in not_ours)
    av = _roundtrip(telemetry.autopilot_version(telemetry.TelemetryContext(frames.Home(), 0, 7)))
    assert av.capabilities == telemetry.CAPABILITIES and av.uid == 7


def test_software_version_is_the_project_version():
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert ".".join(map(str, telemetry.SOFTWARE_VERSION)) == version


def test_autopilot_version_and_battery_status_are_known_messages():
    assert telemetry.MESSAGE_IDS[148] == "AUTOPILOT_VERSION"
    assert telemetry.MESSAGE_IDS[147] == "BATTERY_STATUS"
    assert telemetry.DEFAULT_INTERVALS_S["AUTOPILOT_VERSION"] == 0.0  # on request only
    assert telemetry.DEFAULT_INTERVALS_S["BATTERY_STATUS"] == 1.0


def test_battery_status_and_sys_status_report_the_same_battery():
    st = _fly(bat.initial_battery(BP), HOVER, 30.0)
    ap = initial_autopilot(landed_state((0.0, 0.0, 0.0)))
    body = hover_state((0.0, 0.0, 2.0), AIR)
    ss = _roundtrip(telemetry.sys_status(ap._replace(armed=True), body, st, BP))
    bs = _roundtrip(telemetry.battery_status(st, BP))
    assert bs.voltages[0] == ss.voltage_battery == round(st.voltage_v * 1000)
    assert bs.current_battery == ss.current_battery == round(st.current_a * 100)
    assert bs.battery_remaining == ss.battery_remaining == round(100 * bat.state_of_charge(st, BP))
    assert bs.current_consumed == round(st.consumed_mah) and bs.voltages[1] == 0xFFFF
    assert bs.charge_state == m.MAV_BATTERY_CHARGE_STATE_OK


def test_prearm_bit_says_whether_arming_would_be_accepted_and_battery_bit_its_health():
    ground, air = landed_state((0.0, 0.0, 0.0)), hover_state((0.0, 0.0, 2.0), AIR)
    ap = initial_autopilot(ground)
    full = bat.initial_battery(BP)
    prearm = m.MAV_SYS_STATUS_PREARM_CHECK

    def health(ap_, body, b=full) -> int:
        return telemetry.sys_status(ap_, body, b, BP).onboard_control_sensors_health

    assert health(ap, ground) & prearm  # on the ground: armable
    assert not health(ap, air) & prearm  # disarmed in the air: arming denied
    assert health(ap._replace(armed=True), air) & prearm  # armed: a re-arm is accepted
    assert bool(health(ap, ground) & prearm) == (arm(ap, ground, True, False)[1] == "accepted")
    critical = full._replace(consumed_mah=0.95 * BP.capacity_mah)
    assert health(ap, ground) & m.MAV_SYS_STATUS_SENSOR_BATTERY
    assert not health(ap, ground, critical) & m.MAV_SYS_STATUS_SENSOR_BATTERY


def _phase(period: int) -> int:  # a vehicle's spread: 0 for fast streams, even otherwise
    return 0 if period <= 5 else 2 * (7 * 37 % (period // 2))


@pytest.mark.parametrize(
    "every",
    [
        {n: max(1, round(s / 0.01)) for n, s in telemetry.GCS_LINK_INTERVALS_S.items() if s > 0},
        {n: max(1, round(s / 0.01)) for n, s in telemetry.DEFAULT_INTERVALS_S.items() if s > 0},
        {"HEARTBEAT": 100, "ATTITUDE": 0, "LOCAL_POSITION_NED": 3, "SYS_STATUS": 7},
    ],
)
def test_due_table_lists_exactly_the_streams_due_at_each_tick(every):
    table = telemetry.due_table(every, _phase)
    assert table is not None
    for tick in range(3 * len(table) + 1):
        direct = [n for n, k in every.items() if k and (tick + _phase(k)) % k == 0]
        assert table[tick % len(table)] == direct == telemetry.due_streams(every, _phase, tick)
    off = {n for n, k in every.items() if not k}
    assert not any(off & set(due) for due in table)  # a stream switched off is never due


def test_due_table_declines_periods_whose_common_span_is_too_long():
    every = {"A": 997, "B": 991, "C": 983}  # primes: a span of about a billion ticks
    assert telemetry.due_table(every, _phase) is None
    assert telemetry.due_table({}, _phase) == [[]]


def test_statustext_packs_severity_and_text():
    st = _roundtrip(telemetry.statustext(events.Event(events.Severity.WARNING, "Battery low")))
    assert (st.severity, st.text) == (m.MAV_SEVERITY_WARNING, "Battery low")


# ------------------------------------------------------------------ events


def test_severities_are_mavlinks():
    for sev in events.Severity:
        assert getattr(m, f"MAV_SEVERITY_{sev.name}") == sev.value


def _ap(**kw):
    return initial_autopilot(landed_state((0.0, 0.0, 0.0)))._replace(**kw)


@pytest.mark.parametrize(
    ("before", "after", "landed", "by_command", "text", "severity"),
    [
        ({}, {"armed": True}, (True, True), True, "Armed by external command", "INFO"),
        ({"armed": True}, {}, (True, True), True, "Disarmed by external command", "INFO"),
        ({"armed": True, "mode": Mode.LAND}, {}, (True, True), False, "Disarmed after landing", "NOTICE"),
        ({"armed": True}, {}, (True, True), False, "Disarmed: no takeoff (COM_DISARM_PRFLT)", "NOTICE"),
        ({"armed": True}, {}, (False, False), True, "Disarmed in the air (forced)", "CRITICAL"),
        ({"armed": True, "mode": Mode.OFFBOARD}, {"armed": True}, (False, False), False, "Offboard setpoints lost: Hold", "WARNING"),
        ({"armed": True, "mode": Mode.TAKEOFF}, {"armed": True}, (False, False), False, "Takeoff complete: Hold", "INFO"),
        ({"armed": True, "mode": Mode.RTL}, {"armed": True, "mode": Mode.LAND}, (False, False), False, "Home reached: Land", "INFO"),
        ({"armed": True}, {"armed": True, "mode": Mode.RTL}, (False, False), True, "Mode: Return", "INFO"),
        ({"armed": True}, {"armed": True, "mode": Mode.FORMATION}, (False, False), True, "Mode: Formation", "INFO"),
        ({"armed": True}, {"armed": True, "mode": Mode.MISSION}, (False, False), True, "Mode: Mission", "INFO"),
        ({"armed": True, "mode": Mode.MISSION}, {"armed": True, "mode": Mode.RTL}, (False, False), False, "Mission complete: Return", "INFO"),
    ],
)  # fmt: skip
def test_state_changes_make_these_events(before, after, landed, by_command, text, severity):
    got = events.transition(_ap(**before), _ap(**after), *landed, by_command)
    assert got == [events.Event(events.Severity[severity], text)]


def test_takeoff_and_landing_detection_and_takeoff_height():
    ap = _ap(armed=True)
    body = landed_state((0.0, 0.0, 0.0))
    after, _ = takeoff(ap, body, AutopilotParams(), 3.0)
    assert events.transition(ap, after, True, True, True) == [
        events.Event(events.Severity.INFO, "Takeoff to 3.0 m above home")
    ]
    assert events.transition(after, after, True, False, False)[0].text == "Takeoff detected"
    assert events.transition(after, after, False, True, False)[0].text == "Landing detected"
    assert not events.changed(after, after, True, True)
    assert events.changed(ap, after, True, True)


def test_every_event_text_fits_statustext():
    texts = [f"Mode: {name}" for name in events.MODE_NAMES.values()]
    texts += [events.rejection("Mode change", "mode 255/255 not flown here").text]
    texts += [events.rejection("Takeoff", "height -99999.9 m not in 0.3..100").text]
    for lvl in ("low", "critical", "empty"):
        ev = events.battery_event("ok", lvl)
        assert ev is not None
        texts.append(ev.text)
    assert all(len(t) <= events.STATUSTEXT_MAX and t.isascii() for t in texts)
    assert events.battery_event("low", "low") is None and events.battery_event("low", "ok") is None


# ------------------------------------------------------------------ commands


def _view(ap=None, body=None, **kw) -> mav_commands.VehicleView:
    body = body or landed_state((0.0, 0.0, 0.0))
    ap = ap or initial_autopilot(body)
    base = dict(
        ap=ap,
        body=body,
        t_s=0.0,
        ap_params=AutopilotParams(),
        formation_ready=False,
        origin=frames.Home(),
        message_ids=telemetry.MESSAGE_IDS,
    )
    base.update(kw)
    return mav_commands.VehicleView(**base)


def _long(command, *params):
    p = [*params] + [0.0] * (7 - len(params))
    return mav_commands.CommandIn(command, tuple(p[:4]), p[4], p[5], p[6], None)


def test_command_int_scales_global_coordinates_and_int32_max_means_unset():
    msg = m.MAVLink_command_int_message(
        1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 192, 0, 0, 1, 2, 3, 4, 473977420, INT32_MAX, 5.5
    )
    c = mav_commands.from_command_int(msg)
    assert c.params == (1, 2, 3, 4) and c.x == pytest.approx(47.397742) and math.isnan(c.y)
    assert c.z == 5.5 and c.frame == m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def test_takeoff_altitude_follows_the_frame():
    armed = _view(ap=_ap(armed=True))
    amsl = mav_commands.execute(_long(22, *(math.nan,) * 6, 488.0 + 4.0), armed)
    rel = mav_commands.execute(
        _long(22)._replace(z=4.0, frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT), armed
    )
    for out in (amsl, rel):
        assert out.result == m.MAV_RESULT_ACCEPTED
        assert out.ap.target_enu_m[2] == pytest.approx(4.0, abs=1e-6)
    local = mav_commands.execute(_long(22)._replace(z=4.0, frame=m.MAV_FRAME_LOCAL_NED), armed)
    assert local.result == MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
    assert local.ap is armed.ap and local.events  # a reason is given
    nan = mav_commands.execute(_long(22)._replace(z=math.nan, frame=m.MAV_FRAME_LOCAL_NED), armed)
    assert nan.result == m.MAV_RESULT_ACCEPTED  # no altitude given: the frame does not matter


def test_reposition_goes_to_hold_at_the_global_point():
    body = hover_state((1.0, 2.0, 3.0), AIR)
    ap = _ap(armed=True)._replace(ref_enu_m=body.pos_enu_m, target_enu_m=body.pos_enu_m)
    home = frames.Home()
    lat, lon, _ = frames.enu_to_geodetic(home, (4.0, -1.0, 0.0))
    c = mav_commands.CommandIn(
        192, (-1.0, 0.0, 0.0, 90.0), lat, lon, 5.0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    )
    out = mav_commands.execute(c, _view(ap=ap, body=body))
    assert out.result == m.MAV_RESULT_ACCEPTED and out.ap.mode == Mode.HOLD
    # (the ellipsoid normal there is tilted by 4 m / R: micrometres)
    assert out.ap.target_enu_m == pytest.approx((4.0, -1.0, 5.0), abs=1e-5)
    assert out.ap.yaw_rad == pytest.approx(0.0)  # heading 90 deg: ENU yaw 0 (east)
    landed = mav_commands.execute(c, _view(ap=_ap(armed=True)))
    assert landed.result == m.MAV_RESULT_TEMPORARILY_REJECTED


@pytest.mark.parametrize(
    ("command", "params", "result"),
    [
        (400, (math.nan,), m.MAV_RESULT_DENIED),
        (400, (0.5,), m.MAV_RESULT_DENIED),
        (400, (1.0,), m.MAV_RESULT_ACCEPTED),
        (176, (1.0, 4.0, 7.0), m.MAV_RESULT_DENIED),  # AUTO.RTGS: not flown here
        (176, (1.0, 99.0, 0.0), m.MAV_RESULT_DENIED),
        (176, (1.0, 3.0, 0.0), m.MAV_RESULT_ACCEPTED),
        (300, (), m.MAV_RESULT_TEMPORARILY_REJECTED),
        (511, (30.0, 1.5), m.MAV_RESULT_ACCEPTED),
        (511, (99999.0, 0.0), m.MAV_RESULT_UNSUPPORTED),
        (511, (30.5, 0.0), m.MAV_RESULT_DENIED),
        (512, (148.0,), m.MAV_RESULT_ACCEPTED),
        (520, (1.0,), m.MAV_RESULT_ACCEPTED),
        (246, (1.0,), m.MAV_RESULT_UNSUPPORTED),
    ],
)
def test_command_results(command, params, result):
    assert mav_commands.execute(_long(command, *params), _view()).result == result


def test_interval_and_one_shot_requests_come_back_for_the_shell():
    out = mav_commands.execute(_long(511, 30.0, 100000.0), _view())
    assert out.interval == ("ATTITUDE", 100000.0) and out.send_once is None
    assert mav_commands.execute(_long(512, 242.0), _view()).send_once == "HOME_POSITION"
    assert mav_commands.execute(_long(520, 1.0), _view()).send_once == "AUTOPILOT_VERSION"
    assert mav_commands.execute(_long(410), _view()).send_once == "HOME_POSITION"


def test_refusals_carry_a_reason():
    out = mav_commands.execute(_long(22, *(math.nan,) * 7), _view())
    assert out.result == m.MAV_RESULT_TEMPORARILY_REJECTED
    assert [e.text for e in out.events] == ["Takeoff rejected: not armed"]
    out = mav_commands.execute(_long(176, 1.0, 6.0, 0.0), _view())
    assert out.result == m.MAV_RESULT_DENIED and "no setpoint" in out.events[0].text


def test_retry_cache_answers_retries_only():
    cache = mav_commands.RetryCache(window_s=3.0)
    sender = (200, 190)
    c = _long(22, *(math.nan,) * 7)
    cache.store(sender, c, 1, 0.0)
    assert cache.lookup(sender, c, 1.0) is None  # confirmation 0: a new request
    retry = c._replace(confirmation=1)
    assert cache.lookup(sender, retry, 1.0) == 1  # NaN parameters match
    assert cache.lookup(sender, retry, 3.5) is None  # too late
    assert cache.lookup((201, 190), retry, 1.0) is None  # another sender
    assert cache.lookup(sender, retry._replace(z=5.0), 1.0) is None  # other parameters
    cache.store(sender, _long(400, 1.0), 0, 1.0)  # another command in between
    assert cache.lookup(sender, retry, 2.0) == 1
    small = mav_commands.RetryCache(max_entries=2)
    for i in range(5):
        small.store((i, 1), c, i, 0.0)
    assert small.lookup((0, 1), retry, 0.0) is None and small.lookup((4, 1), retry, 0.0) == 4


def test_battery_and_events_are_pure_core_modules():
    """No I/O, no clock, no pymavlink (the MAVLink numbers are built elsewhere)."""
    import ast

    forbidden = {"socket", "time", "zenoh", "pymavlink", "asyncio", "threading", "protocol"}
    for name in ("core/battery", "autopilot/events"):
        tree = ast.parse((ROOT / "vehicle_sim" / f"{name}.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                mods = {(node.module or "").split(".")[0]}
            else:
                continue
            assert not mods & forbidden, f"vehicle_sim/{name}.py imports {mods & forbidden}"


def _sp(mask, x=1.0, y=2.0, z=-3.0, vx=0.5, vy=0.0, vz=0.0, yaw=0.0, frame=m.MAV_FRAME_LOCAL_NED):
    return m.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw, 0
    )


def test_setpoint_masks_position_velocity_mixed_and_ned_to_enu():
    pos_yaw, _ = mav_commands.decode_setpoint(_sp(0b1001_1111_1000, vx=math.nan), 2.0)
    assert pos_yaw is not None and pos_yaw.pos_enu_m == (2.0, 1.0, 3.0)  # NED -> ENU
    assert pos_yaw.vel_enu_mps is None and pos_yaw.t_s == 2.0
    assert pos_yaw.yaw_rad == pytest.approx(math.pi / 2)  # heading north = ENU yaw 90 deg
    vel, _ = mav_commands.decode_setpoint(_sp(0b1101_1100_0111, x=math.nan, yaw=math.nan), 0.0)
    assert vel is not None and vel.pos_enu_m is None and vel.vel_enu_mps == (0.0, 0.5, -0.0)
    assert vel.yaw_rad is None
    both, _ = mav_commands.decode_setpoint(_sp(0b1101_1100_0000), 0.0)
    assert both is not None and both.pos_enu_m and both.vel_enu_mps


@pytest.mark.parametrize(
    ("msg", "reason"),
    [
        (_sp(0b1001_1111_1000, frame=m.MAV_FRAME_BODY_NED), "frame 8 not supported"),
        (_sp(0b1001_1111_1000, x=math.nan), None),  # a used field is NaN
        (_sp(0b1101_1111_1111), None),  # neither position nor velocity
        (_sp(0b1101_1100_0111, vx=math.inf), None),
    ],
)
def test_unusable_setpoints_are_dropped(msg, reason):
    assert mav_commands.decode_setpoint(msg, 0.0) == (None, reason)

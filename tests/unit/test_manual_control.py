"""MANUAL_CONTROL in Position mode (issue 17 item 4) through the one per-tick path: the
sticks move the vehicle in their direction in its heading frame, centred sticks hold,
the thrust stick climbs, descends and takes off, the yaw stick turns; only Position mode
flies them; the decoder refuses hostile values (and the fuzzer cannot make a valid
one); the loss of manual input after COM_RC_LOSS_T does NAV_RCL_ACT, once; property
tests over any stick sequence and loss pattern."""

from __future__ import annotations

import math
import random

from flight import DT, Flight
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.fuzz import hostile_message
from protocol.mavlink import mavlink2, new_parser, parse_datagram
from vehicle_sim.autopilot import events, guards, manual
from vehicle_sim.autopilot.manual import Sticks
from vehicle_sim.autopilot.modes import AutopilotParams, Mode, arm, set_mode
from vehicle_sim.core.rotation import euler_zyx_from_quat

m = mavlink2


def _msg(x: int = 0, y: int = 0, z: int = 500, r: int = 0, target: int = 1):
    """A MANUAL_CONTROL as the vehicle decodes it."""
    raw = m.MAVLink_manual_control_message(target, x, y, z, r, 0).pack(new_parser(255, 190))
    (msg,), _ = parse_datagram(new_parser(), raw)
    return msg


def _sticks(f: Flight, x=0, y=0, z=500, r=0):
    sticks, why = manual.decode(_msg(x, y, z, r), 1, f.t)
    assert why is None and sticks is not None
    f.ap = f.ap._replace(sticks=sticks)


def _in_position(p: AutopilotParams | None = None) -> Flight:
    f = Flight(p)
    f.hover(3.0)
    _sticks(f)
    f.ap, _ = set_mode(f.ap, f.body, Mode.POSITION, f.t, f.p)
    assert f.ap.mode is Mode.POSITION
    return f


def _hold_sticks(**axes):
    def on_tick(f: Flight) -> None:
        _sticks(f, **axes)

    return on_tick


def test_decode_reads_the_axes_and_refuses_hostile_values():
    s, why = manual.decode(_msg(1000, -500, 1000, -1000), 1, 2.0)
    assert why is None and s == Sticks(1.0, -0.5, 1.0, -1.0, 2.0)
    s, _ = manual.decode(_msg(32767, 32767, 32767, 32767), 1, 0.0)  # every axis unused
    assert s == Sticks(0.0, 0.0, 0.5, 0.0, 0.0)
    s, _ = manual.decode(_msg(z=-300), 1, 0.0)
    assert s is not None and s.thrust == 0.0
    for bad in ({"x": -32768}, {"y": 1001}, {"z": 32766}, {"r": -1001}):
        s, why = manual.decode(_msg(**bad), 1, 0.0)
        assert s is None and why is not None and "outside -1000..1000" in why
    assert manual.decode(_msg(target=7), 1, 0.0) == (None, None)  # another system's


def test_the_fuzzer_cannot_make_a_manual_control_a_vehicle_would_fly():
    rng = random.Random(5)
    cls = type(_msg())
    for _ in range(3000):
        raw = hostile_message(rng, cls, (1, 1)).pack(new_parser(255, 190))
        (msg,), _ = parse_datagram(new_parser(), raw)
        sticks, _ = manual.decode(msg, 1, 0.0)
        assert sticks is None


def test_sticks_move_the_vehicle_in_their_direction_in_the_heading_frame():
    f = _in_position()
    yaw = euler_zyx_from_quat(f.body.q_wxyz)[2]
    nose = (math.cos(yaw), math.sin(yaw))
    right = (math.sin(yaw), -math.cos(yaw))
    for axes, direction in (({"x": 800}, nose), ({"y": 800}, right), ({"x": -800}, (-nose[0], -nose[1]))):
        start = f.pos
        f.run(3.0, _hold_sticks(**axes))
        moved = (f.pos[0] - start[0], f.pos[1] - start[1])
        along = moved[0] * direction[0] + moved[1] * direction[1]
        across = abs(moved[0] * direction[1] - moved[1] * direction[0])
        assert along > 3.0 and across < 0.15 * along, (axes, moved)
        assert abs(f.pos[2] - 3.0) < 0.15
        # centred sticks hold: the vehicle stops and stays
        f.run(2.0, _hold_sticks())
        held = f.pos
        f.run(3.0, _hold_sticks())
        assert math.dist(f.pos, held) < 0.05, (f.pos, held)


def test_full_stick_is_mpc_vel_manual_and_the_deadzone_is_centred():
    f = _in_position(AutopilotParams(manual_speed_mps=2.0))
    f.run(4.0, _hold_sticks(x=1000))
    speed = math.hypot(*f.body.vel_enu_mps[:2])
    assert abs(speed - 2.0) < 0.1, speed
    f.run(3.0, _hold_sticks())
    held = f.pos
    f.run(3.0, _hold_sticks(x=80, y=-90, z=540, r=95))  # inside MPC_HOLD_DZ 0.1
    assert math.dist(f.pos, held) < 0.05


def test_thrust_stick_climbs_and_descends_and_the_yaw_stick_turns_clockwise():
    f = _in_position()
    f.run(2.0, _hold_sticks(z=1000))
    assert f.pos[2] > 5.0  # MPC_Z_VEL_MAX_UP 1.5 m/s
    f.run(2.0, _hold_sticks(z=0))
    assert f.pos[2] < 4.5
    yaw0 = euler_zyx_from_quat(f.body.q_wxyz)[2]
    f.run(1.0, _hold_sticks(r=1000))
    turned = math.remainder(euler_zyx_from_quat(f.body.q_wxyz)[2] - yaw0, 2 * math.pi)
    assert turned < -0.8  # clockwise seen from above: ENU yaw decreases (MPC_MAN_Y_MAX 90 deg/s)


def test_thrust_stick_takes_off_from_the_ground_and_lands():
    f = Flight()
    f.ap, _ = arm(f.ap, f.body, True, False)
    _sticks(f)
    f.ap, _ = set_mode(f.ap, f.body, Mode.POSITION, f.t, f.p)
    f.run(2.0, _hold_sticks())
    assert f.body.landed  # centred thrust on the ground: stays down, rotors idle
    f.run(3.0, _hold_sticks(z=900))
    assert not f.body.landed and f.pos[2] > 2.0
    f.run(8.0, _hold_sticks(z=0))
    assert f.body.landed


def test_sticks_are_ignored_outside_position_mode():
    f = Flight()
    f.hover(3.0)
    held = f.pos
    f.run(3.0, _hold_sticks(x=1000, z=1000))
    assert f.ap.mode is Mode.HOLD and math.dist(f.pos, held) < 0.05
    assert f.ap.manual_losses == 0
    f.run(2.0)  # and their end is no loss in Hold
    assert f.ap.mode is Mode.HOLD and f.ap.manual_losses == 0


def test_the_loss_of_manual_control_does_nav_rcl_act_once():
    for action, mode in (
        (guards.RCL_RETURN, Mode.RTL), (guards.RCL_HOLD, Mode.HOLD),
        (guards.RCL_LAND, Mode.LAND), (guards.RCL_NONE, Mode.POSITION),
    ):  # fmt: skip
        f = _in_position(AutopilotParams(manual_loss_action=action))
        f.run(2.0, _hold_sticks(x=600))
        lost_at = f.t
        before = f.ap
        while f.ap.manual_losses == 0:
            f.run(DT)
        assert 0.5 <= f.t - lost_at <= 0.5 + 3 * DT  # COM_RC_LOSS_T after the last input
        assert f.ap.mode is mode and f.ap.sticks is None
        texts = [e.text for e in events.transition(before, f.ap, False, False, False)]
        assert texts == [f"Manual control lost: {events.MODE_NAMES[mode]}"]
        f.run(3.0)
        assert f.ap.manual_losses == 1
        if action == guards.RCL_NONE:  # holds: the last input is not flown after the loss
            held = f.pos
            f.run(2.0)
            assert math.dist(held, f.pos) < 0.05


def test_entering_position_with_an_old_stream_is_no_loss():
    f = Flight()
    f.hover(3.0)
    _sticks(f)
    f.run(2.0)  # the stream ended in Hold
    f.ap, _ = set_mode(f.ap, f.body, Mode.POSITION, f.t, f.p)
    f.run(2.0)
    assert f.ap.mode is Mode.POSITION and f.ap.manual_losses == 0


AXIS = st.one_of(st.integers(-1000, 1000), st.sampled_from([-32768, 32767, -1001, 1001]))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.tuples(st.floats(0.0, 1.2), AXIS, AXIS, AXIS, AXIS), min_size=1, max_size=25
    ),
    st.sampled_from([guards.RCL_NONE, guards.RCL_HOLD, guards.RCL_RETURN, guards.RCL_LAND]),
)
def test_any_sticks_and_loss_pattern_keep_a_finite_state_and_lose_once_per_gap(inputs, action):
    """Inputs (a gap before each, any axis value) in Position mode: the state stays
    finite and every loss the rule could see (a gap over COM_RC_LOSS_T in Position,
    armed in the air, after an input it flew) is acted on exactly once."""
    f = _in_position(AutopilotParams(manual_loss_action=action))
    expected = [0]
    last_in: list[float | None] = [f.t]

    def watch(fl: Flight) -> None:
        if last_in[0] is not None and fl.t - last_in[0] > fl.p.manual_loss_timeout_s:
            if fl.ap.mode is Mode.POSITION and fl.ap.armed and not fl.body.landed:
                expected[0] += 1
            last_in[0] = None

    for gap, x, y, z, r in inputs:
        f.run(gap, watch)
        sticks, _ = manual.decode(_msg(x, y, z, r), 1, f.t)
        if sticks is not None:
            f.ap = f.ap._replace(sticks=sticks)
            last_in[0] = f.t if f.ap.mode is Mode.POSITION else None
        f.run(0.05, watch)
        b = f.body
        for v in (*b.pos_enu_m, *b.vel_enu_mps, *f.ap.ref_enu_m, f.ap.yaw_rad):
            assert math.isfinite(v)
    f.run(1.0, watch)
    assert f.ap.manual_losses == expected[0]
    assert f.ap.manual_losses <= 1 or action == guards.RCL_NONE  # the others leave Position

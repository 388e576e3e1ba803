"""Flight-mode logic on the real vehicle model (pure core, injected time)."""

from __future__ import annotations

import math

from vehicle_sim.autopilot.modes import (
    AutopilotParams,
    Mode,
    OffboardSetpoint,
    Result,
    arm,
    initial_autopilot,
    motors_idle,
    offboard_setpoint,
    reference,
    reposition,
    set_mode,
    takeoff,
    update,
)
from vehicle_sim.core.dynamics import landed_state
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.core.vehicle import control_tick, initial_vehicle_state

P = VehicleParams()
AP = AutopilotParams()
DT = P.rates.control_dt_s


class Sim:
    """One vehicle flown by the autopilot, time injected."""

    def __init__(self) -> None:
        body = landed_state((1.0, 2.0, 0.0))
        self.vs = initial_vehicle_state(body, P)
        self.ap = initial_autopilot(body)
        self.t = 0.0

    @property
    def body(self):
        return self.vs.body

    def run(self, seconds: float, on_tick=None) -> None:
        for _ in range(round(seconds / DT)):
            if on_tick:
                on_tick(self)
            self.ap = update(self.ap, self.body, self.t, DT, AP)
            ref = reference(self.ap, self.body, AP)
            self.vs = control_tick(self.vs, ref, self.t, P, idle=motors_idle(self.ap, self.body))
            self.t += DT


def test_arm_takeoff_to_mis_takeoff_alt_hold_land_and_auto_disarm():
    s = Sim()
    s.ap, r = arm(s.ap, s.body, True, False)
    assert r is Result.ACCEPTED and s.ap.armed
    s.ap, r = takeoff(s.ap, s.body, AP, alt_m=float("nan"))  # PX4 clients send NaN
    assert r is Result.ACCEPTED and s.ap.mode is Mode.TAKEOFF
    s.run(8.0)
    assert s.ap.mode is Mode.HOLD  # takeoff completes into Hold
    assert abs(s.body.pos_enu_m[2] - AP.takeoff_alt_m) < 0.05
    assert math.dist(s.body.pos_enu_m[:2], (1.0, 2.0)) < 0.05
    s.ap, r = set_mode(s.ap, s.body, Mode.LAND, s.t, AP)
    assert r is Result.ACCEPTED
    s.run(8.0)
    assert s.body.landed and not s.ap.armed  # landed and disarmed by itself


def test_commands_in_impossible_states_are_rejected_and_repeats_are_idempotent():
    s = Sim()
    _, r = takeoff(s.ap, s.body, AP)
    assert r is Result.TEMPORARILY_REJECTED  # not armed
    _, r = set_mode(s.ap, s.body, Mode.LAND, 0.0, AP)
    assert r is Result.TEMPORARILY_REJECTED
    s.ap, r1 = arm(s.ap, s.body, True, False)
    s.ap, r2 = arm(s.ap, s.body, True, False)
    assert r1 is r2 is Result.ACCEPTED and s.ap.armed
    _, r = takeoff(s.ap, s.body, AP, alt_m=500.0)
    assert r is Result.DENIED  # bad parameter
    _, r = set_mode(s.ap, s.body, Mode.OFFBOARD, 0.0, AP)
    assert r is Result.DENIED  # no setpoint stream yet


def test_no_disarm_in_the_air_unless_forced():
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = takeoff(s.ap, s.body, AP)
    s.run(4.0)
    assert not s.body.landed
    st, r = arm(s.ap, s.body, False, False)
    assert r is Result.DENIED and st.armed
    st, r = arm(s.ap, s.body, False, True)
    assert r is Result.ACCEPTED and not st.armed


def test_preflight_disarm_when_armed_on_the_ground_without_taking_off():
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.run(AP.disarm_preflight_s - 1.0)
    assert s.ap.armed and s.body.landed
    s.run(2.0)
    assert not s.ap.armed


def test_offboard_position_setpoint_then_stream_loss_falls_back_to_hold_within_1_s():
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = takeoff(s.ap, s.body, AP)
    s.run(6.0)
    target = (3.0, 1.0, 3.0)

    def stream(sim):
        sim.ap = offboard_setpoint(sim.ap, OffboardSetpoint(target, None, 0.5, sim.t))

    stream(s)
    s.ap, r = set_mode(s.ap, s.body, Mode.OFFBOARD, s.t, AP)
    assert r is Result.ACCEPTED
    s.run(6.0, on_tick=stream)
    assert math.dist(s.body.pos_enu_m, target) < 0.1
    t_lost = s.t
    while s.ap.mode is Mode.OFFBOARD:
        s.run(DT)
    assert s.ap.mode is Mode.HOLD and s.t - t_lost < 1.0
    held = s.body.pos_enu_m
    s.run(3.0)
    assert math.dist(s.body.pos_enu_m, held) < 0.15


def test_offboard_velocity_setpoint_moves_at_that_velocity():
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = takeoff(s.ap, s.body, AP)
    s.run(6.0)

    def stream(sim):
        sim.ap = offboard_setpoint(sim.ap, OffboardSetpoint(None, (0.5, 0.0, 0.0), None, sim.t))

    stream(s)
    s.ap, _ = set_mode(s.ap, s.body, Mode.OFFBOARD, s.t, AP)
    s.run(3.0, on_tick=stream)
    assert abs(s.body.vel_enu_mps[0] - 0.5) < 0.05


def test_return_to_launch_climbs_goes_home_and_lands():
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = takeoff(s.ap, s.body, AP)
    s.run(5.0)

    def stream(sim):
        sim.ap = offboard_setpoint(sim.ap, OffboardSetpoint((6.0, 5.0, 2.5), None, None, sim.t))

    stream(s)
    s.ap, _ = set_mode(s.ap, s.body, Mode.OFFBOARD, s.t, AP)
    s.run(6.0, on_tick=stream)
    s.ap, r = set_mode(s.ap, s.body, Mode.RTL, s.t, AP)
    assert r is Result.ACCEPTED
    top = 0.0
    for _ in range(30):
        s.run(1.0)
        top = max(top, s.body.pos_enu_m[2])
    assert top > AP.rtl_alt_m - 0.2
    assert s.body.landed and not s.ap.armed
    assert math.dist(s.body.pos_enu_m[:2], (1.0, 2.0)) < 0.1


def test_formation_mode_needs_arming_and_formation_info():
    s = Sim()
    _, r = set_mode(s.ap, s.body, Mode.FORMATION, 0.0, AP)
    assert r is Result.TEMPORARILY_REJECTED
    s.ap, _ = arm(s.ap, s.body, True, False)
    _, r = set_mode(s.ap, s.body, Mode.FORMATION, 0.0, AP, formation_ready=False)
    assert r is Result.TEMPORARILY_REJECTED
    st, r = set_mode(s.ap, s.body, Mode.FORMATION, 0.0, AP, formation_ready=True)
    assert r is Result.ACCEPTED and st.mode is Mode.FORMATION


def test_takeoff_repeat_changes_nothing_and_a_new_height_retargets():
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = takeoff(s.ap, s.body, AP)
    s.run(1.0)
    again, r = takeoff(s.ap, s.body, AP)
    assert r is Result.ACCEPTED and again == s.ap  # a retry: the same state
    higher, r = takeoff(s.ap, s.body, AP, alt_m=4.0)
    assert r is Result.ACCEPTED and higher.ref_enu_m == s.ap.ref_enu_m  # no step
    s.ap = higher
    s.run(8.0)
    assert s.ap.mode is Mode.HOLD and abs(s.body.pos_enu_m[2] - 4.0) < 0.05


def test_a_bad_takeoff_height_is_denied_even_when_disarmed():
    s = Sim()
    _, r = takeoff(s.ap, s.body, AP, alt_m=500.0)
    assert r is Result.DENIED  # retrying later cannot make it right


def test_reposition_flies_to_the_point_and_holds_there():
    s = Sim()
    _, r = reposition(s.ap, s.body, (3.0, 4.0, 3.0), None)
    assert r is Result.TEMPORARILY_REJECTED  # on the ground
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = takeoff(s.ap, s.body, AP)
    s.run(5.0)
    s.ap, r = reposition(s.ap, s.body, (3.0, 4.0, 3.0), 1.0)
    assert r is Result.ACCEPTED and s.ap.mode is Mode.HOLD
    s.run(8.0)
    assert math.dist(s.body.pos_enu_m, (3.0, 4.0, 3.0)) < 0.05 and s.ap.mode is Mode.HOLD
    assert abs(s.ap.yaw_rad - 1.0) < 1e-9


def test_offboard_position_with_velocity_feed_forward_tracks_a_moving_setpoint():
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = takeoff(s.ap, s.body, AP)
    s.run(5.0)
    x0 = s.body.pos_enu_m

    def stream(sim):
        p = (x0[0] + 0.5 * sim.t, x0[1], 3.0)
        sim.ap = offboard_setpoint(sim.ap, OffboardSetpoint(p, (0.5, 0.0, 0.0), None, sim.t))

    stream(s)
    s.ap, _ = set_mode(s.ap, s.body, Mode.OFFBOARD, s.t, AP)
    assert reference(s.ap, s.body, AP).vel_enu_mps == (0.5, 0.0, 0.0)  # the feed-forward
    s.run(6.0, on_tick=stream)
    assert abs(s.body.vel_enu_mps[0] - 0.5) < 0.03
    assert abs(s.body.pos_enu_m[0] - (x0[0] + 0.5 * s.t)) < 0.1


def test_modes_picked_while_disarmed_are_kept_for_arming():
    s = Sim()
    s.ap, r = set_mode(s.ap, s.body, Mode.POSITION, 0.0, AP)
    assert r is Result.ACCEPTED
    s.run(1.0)
    assert s.ap.mode is Mode.POSITION and not s.ap.armed  # not reset to Hold
    s.ap, _ = arm(s.ap, s.body, True, False)
    assert s.ap.mode is Mode.POSITION
    s.ap, _ = arm(s.ap, s.body, False, False)
    # Offboard before arming (a PX4 pattern): with the stream it stays, and arming
    # in it takes off toward the setpoint
    target = (1.0, 2.0, 1.5)

    def stream(sim):
        sim.ap = offboard_setpoint(sim.ap, OffboardSetpoint(target, None, None, sim.t))

    stream(s)
    s.ap, r = set_mode(s.ap, s.body, Mode.OFFBOARD, s.t, AP)
    assert r is Result.ACCEPTED
    s.run(1.0, on_tick=stream)
    assert s.ap.mode is Mode.OFFBOARD and s.body.landed
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.run(5.0, on_tick=stream)
    assert s.ap.mode is Mode.OFFBOARD and math.dist(s.body.pos_enu_m, target) < 0.1
    # modes that need arming fall back to Hold on disarming
    st, _ = set_mode(s.ap, s.body, Mode.LAND, s.t, AP)
    st, _ = arm(st, s.body, False, True)
    assert st.mode is Mode.HOLD


def test_disarmed_offboard_without_its_stream_becomes_hold():
    s = Sim()
    s.ap = offboard_setpoint(s.ap, OffboardSetpoint((1.0, 2.0, 1.0), None, None, 0.0))
    s.ap, _ = set_mode(s.ap, s.body, Mode.OFFBOARD, 0.0, AP)
    s.run(AP.offboard_timeout_s + 0.1)
    assert s.ap.mode is Mode.HOLD


def test_offboard_loss_timeout_is_the_parameter():
    slow = AutopilotParams(offboard_timeout_s=1.5)
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = takeoff(s.ap, s.body, slow)
    s.run(5.0)
    s.ap = offboard_setpoint(s.ap, OffboardSetpoint(s.body.pos_enu_m, None, None, s.t))
    s.ap, _ = set_mode(s.ap, s.body, Mode.OFFBOARD, s.t, slow)
    t_last = s.t
    while s.ap.mode is Mode.OFFBOARD:
        s.ap = update(s.ap, s.body, s.t, DT, slow)
        s.t += DT
    assert 1.5 < s.t - t_last <= 1.5 + 2 * DT

"""The vehicle's flight-mode logic: arming, takeoff, hold, land, return, offboard,
mission and formation, as a pure state machine (time injected, no MAVLink bytes).

The vehicle process maps MAVLink commands onto these functions and their
`Result`s onto MAV_RESULT codes; the in-process runner can drive the same
functions from a script, so both fly the same mode sequence.

Every mode produces the tracker's `Reference`. Transitions move a "carrot"
(`ref_enu_m`) toward the mode's target at a bounded speed, so a mode switch
never hands the tracker a step.

Formation flight is its own mode, presented as PX4 presents a companion-provided
("external") mode (protocol.mavlink.FORMATION_MODE): it starts with DO_SET_MODE
Formation and stops with any other mode. Mission (PX4 AUTO.MISSION) flies the
uploaded mission (vehicle_sim.autopilot.mission); MISSION_START starts it.

Modes:
- HOLD (PX4 Hold) and POSITION: hold a point; `reposition` moves that point
  (DO_REPOSITION, in Hold), the carrot travelling at MPC_XY_CRUISE. In POSITION
  fresh MANUAL_CONTROL sticks move the carrot (vehicle_sim.autopilot.manual),
  with their velocity as the tracker's feed-forward; centred sticks hold.
- TAKEOFF: climb straight up to MIS_TAKEOFF_ALT (or the height asked) above
  home at MPC_Z_V_AUTO_UP, then HOLD.
- LAND: descend at MPC_LAND_SPEED; disarm COM_DISARM_LAND after touchdown.
- RTL: climb to RTL_RETURN_ALT above home (under a GF_MAX_VER_DIST ceiling),
  fly to the return point at MPC_XY_CRUISE, LAND.
- OFFBOARD: follow the client's setpoints (position, velocity, or both with
  the velocity as feed-forward); HOLD after COM_OF_LOSS_T without one.
- MISSION: the uploaded mission's items move the carrot (vehicle_sim.autopilot.mission);
  Hold pauses it, Mission again resumes at the current item.
- FORMATION: the formation law drives the reference (vehicle_sim.onboard).
Speeds: MPC_XY_CRUISE, or the speed of the last DO_CHANGE_SPEED (command or
mission item) until disarmed. Return flies to the nearest of home and the rally
points (PX4 RTL_TYPE 0) and lands there.
The geofence and the loss of manual control are checked after this logic, in
every mode (vehicle_sim.autopilot.guards).
Armed on the ground without taking off, the vehicle disarms after
COM_DISARM_PRFLT. Disarmed, it stays in Hold, Position, Offboard or Mission (a
client may pick them before arming, as with PX4; Offboard still needs its setpoint
stream, Mission takes off when armed); every other mode needs arming.

Results (the process maps them onto MAV_RESULT, see vehicle_sim.autopilot.commands):
TEMPORARILY_REJECTED when waiting or another step first can fix it (takeoff,
land, return or formation while disarmed; return or reposition on the ground;
formation without formation data; mission without an uploaded mission); DENIED when the request itself is wrong (a
takeoff height outside 0.3..100 m, arming or disarming in the air without
force, OFFBOARD without a fresh setpoint, as PX4 denies it).
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import NamedTuple

from vehicle_sim.autopilot import manual
from vehicle_sim.autopilot import mission as mission_mod
from vehicle_sim.autopilot.geofence import Fence, FenceWatch
from vehicle_sim.autopilot.manual import Sticks
from vehicle_sim.autopilot.mission import MissionRun, Waypoint
from vehicle_sim.autopilot.params import AutopilotParams
from vehicle_sim.core.control import Reference
from vehicle_sim.core.dynamics import RigidBodyState
from vehicle_sim.core.rotation import Vec3, euler_zyx_from_quat

TAKEOFF_MIN_M = 0.3
TAKEOFF_MAX_M = 100.0
"""Takeoff heights above home that are accepted (MIS_TAKEOFF_ALT's range)."""


class Mode(StrEnum):
    HOLD = "hold"
    POSITION = "position"
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL = "rtl"
    OFFBOARD = "offboard"
    MISSION = "mission"
    FORMATION = "formation"


class Result(StrEnum):
    """Outcome of a request; the process maps these to MAV_RESULT."""

    ACCEPTED = "accepted"
    DENIED = "denied"
    TEMPORARILY_REJECTED = "temporarily_rejected"
    UNSUPPORTED = "unsupported"


class OffboardSetpoint(NamedTuple):
    """A SET_POSITION_TARGET_LOCAL_NED in ENU: any field may be None (ignored)."""

    pos_enu_m: Vec3 | None
    vel_enu_mps: Vec3 | None
    yaw_rad: float | None
    t_s: float


class AutopilotState(NamedTuple):
    armed: bool = False
    mode: Mode = Mode.HOLD
    home_enu_m: Vec3 = (0.0, 0.0, 0.0)
    ref_enu_m: Vec3 = (0.0, 0.0, 0.0)
    """The carrot the tracker follows outside formation mode."""
    target_enu_m: Vec3 = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    rtl_phase: int = 0
    setpoint: OffboardSetpoint | None = None
    landed_since_s: float | None = None
    plan: tuple[Waypoint, ...] = ()
    """The uploaded mission, in ENU (vehicle_sim.autopilot.mission.flight_plan)."""
    mission: MissionRun = MissionRun()
    rally_enu_m: tuple[Vec3, ...] = ()
    """Rally points: Return goes to the nearest of these and home."""
    speed_mps: float | None = None
    """DO_CHANGE_SPEED's cruise speed (None: MPC_XY_CRUISE)."""
    fence: Fence = Fence()
    """The uploaded fence plan, in ENU (vehicle_sim.autopilot.geofence)."""
    fence_watch: FenceWatch = FenceWatch()
    sticks: Sticks | None = None
    """The last MANUAL_CONTROL (flown in Position mode, vehicle_sim.autopilot.manual)."""
    stick_vel_enu_mps: Vec3 = (0.0, 0.0, 0.0)
    """The velocity the sticks command now (the tracker's feed-forward in Position)."""
    manual_losses: int = 0
    """Losses of manual control acted on (vehicle_sim.autopilot.guards)."""


def initial_autopilot(body: RigidBodyState) -> AutopilotState:
    yaw = euler_zyx_from_quat(body.q_wxyz)[2]
    p = body.pos_enu_m
    return AutopilotState(False, Mode.HOLD, p, p, p, yaw)


def _at(st: AutopilotState, body: RigidBodyState) -> AutopilotState:
    """Hold where the vehicle is now."""
    p = body.pos_enu_m
    return st._replace(ref_enu_m=p, target_enu_m=p)


def hold_here(st: AutopilotState, body: RigidBodyState) -> AutopilotState:
    """Hold mode at the vehicle's position now (a failsafe's Hold: any reposition under
    way is dropped, as PX4 loiters where a geofence breach found it)."""
    return _at(st._replace(mode=Mode.HOLD), body)


DISARMED_MODES = frozenset({Mode.HOLD, Mode.POSITION, Mode.OFFBOARD, Mode.MISSION})
"""Modes a disarmed vehicle may sit in (PX4 lets a client pick Position or
Offboard before arming); any other mode becomes Hold on disarming."""


def _disarmed_mode(mode: Mode) -> Mode:
    return mode if mode in DISARMED_MODES else Mode.HOLD


def _setpoint_lost(st: AutopilotState, t_s: float, p: AutopilotParams) -> bool:
    return st.setpoint is None or t_s - st.setpoint.t_s > p.offboard_timeout_s


def arm(
    st: AutopilotState, body: RigidBodyState, arm_it: bool, force: bool
) -> tuple[AutopilotState, Result]:
    """Arm (in the mode picked while disarmed: Hold, Position or Offboard) or
    disarm; in the air either needs `force`."""
    if arm_it:
        if st.armed:
            return st, Result.ACCEPTED  # idempotent
        if not body.landed and not force:
            return st, Result.DENIED
        return _at(
            st._replace(armed=True, mode=_disarmed_mode(st.mode), landed_since_s=None), body
        ), Result.ACCEPTED
    if not st.armed:
        return st, Result.ACCEPTED
    if not body.landed and not force:
        return st, Result.DENIED  # no disarm in the air without force (kill)
    return st._replace(
        armed=False, mode=_disarmed_mode(st.mode), speed_mps=None
    ), Result.ACCEPTED


def takeoff(
    st: AutopilotState, body: RigidBodyState, p: AutopilotParams, alt_m: float | None = None
) -> tuple[AutopilotState, Result]:
    """Climb to `alt_m` above home (MIS_TAKEOFF_ALT when None or NaN), then Hold.

    A repeat while climbing to the same height changes nothing (retries are
    idempotent); a new height retargets the climb without a step.
    """
    height = p.takeoff_alt_m if alt_m is None or not math.isfinite(alt_m) else alt_m
    if not TAKEOFF_MIN_M <= height <= TAKEOFF_MAX_M:
        return st, Result.DENIED  # a bad parameter: no waiting makes it right
    if not st.armed:
        return st, Result.TEMPORARILY_REJECTED
    z = st.home_enu_m[2] + height
    if st.mode == Mode.TAKEOFF:
        if st.target_enu_m[2] == z:
            return st, Result.ACCEPTED
        return st._replace(target_enu_m=(*st.target_enu_m[:2], z)), Result.ACCEPTED
    x, y, _ = body.pos_enu_m
    target = (x, y, z)
    return st._replace(
        mode=Mode.TAKEOFF, target_enu_m=target, ref_enu_m=body.pos_enu_m
    ), Result.ACCEPTED


def set_mode(
    st: AutopilotState,
    body: RigidBodyState,
    mode: Mode,
    t_s: float,
    p: AutopilotParams,
    formation_ready: bool = True,
) -> tuple[AutopilotState, Result]:
    """Switch flight mode; the rules follow PX4 where it has them."""
    if mode == st.mode:
        return st, Result.ACCEPTED
    if mode in (Mode.HOLD, Mode.POSITION):
        if mode == Mode.POSITION and not manual.fresh(st.sticks, t_s, p.manual_loss_timeout_s):
            st = st._replace(sticks=None)  # an old stream is not a loss in this mode
        return _at(st._replace(mode=mode), body), Result.ACCEPTED
    if mode == Mode.LAND:
        if not st.armed:
            return st, Result.TEMPORARILY_REJECTED
        x, y, _ = body.pos_enu_m
        return st._replace(
            mode=Mode.LAND, target_enu_m=(x, y, st.home_enu_m[2] - 1.0), ref_enu_m=body.pos_enu_m
        ), Result.ACCEPTED
    if mode == Mode.RTL:
        if not st.armed or body.landed:
            return st, Result.TEMPORARILY_REJECTED
        return _return(st, body, p), Result.ACCEPTED
    if mode == Mode.MISSION:
        if not st.plan:
            return st, Result.TEMPORARILY_REJECTED
        here = body.pos_enu_m
        run = st.mission._replace(holding_until_s=None)
        return st._replace(
            mode=Mode.MISSION, ref_enu_m=here, target_enu_m=here, mission=run
        ), Result.ACCEPTED
    if mode == Mode.OFFBOARD:
        if _setpoint_lost(st, t_s, p):
            return st, Result.DENIED  # PX4: needs a setpoint stream first
        return st._replace(mode=Mode.OFFBOARD, ref_enu_m=body.pos_enu_m), Result.ACCEPTED
    if mode == Mode.FORMATION:
        if not st.armed or not formation_ready:
            return st, Result.TEMPORARILY_REJECTED
        return st._replace(mode=Mode.FORMATION), Result.ACCEPTED
    if mode == Mode.TAKEOFF:
        return takeoff(st, body, p)
    return st, Result.UNSUPPORTED


def _return(st: AutopilotState, body: RigidBodyState, p: AutopilotParams) -> AutopilotState:
    """Return: climb to RTL_RETURN_ALT above home (no higher than 0.5 m under a
    GF_MAX_VER_DIST ceiling, ours), fly to the return point, land there."""
    x, y, z = body.pos_enu_m
    alt = max(z, st.home_enu_m[2] + p.rtl_alt_m)
    ceiling = p.fence_max_ver_m
    if ceiling > 0.0:
        alt = min(alt, st.home_enu_m[2] + ceiling - min(0.5, 0.5 * ceiling))
    return st._replace(
        mode=Mode.RTL, rtl_phase=0, target_enu_m=(x, y, alt), ref_enu_m=body.pos_enu_m
    )


def return_point(st: AutopilotState, pos_enu_m: Vec3) -> Vec3:
    """Where Return lands: the nearest (horizontally) of home and the rally points."""
    points = (st.home_enu_m, *st.rally_enu_m)
    return min(points, key=lambda q: math.hypot(q[0] - pos_enu_m[0], q[1] - pos_enu_m[1]))


def set_plan(
    st: AutopilotState, body: RigidBodyState, plan: tuple[Waypoint, ...]
) -> AutopilotState:
    """A newly uploaded (or cleared) mission: flown from its first item; Mission mode
    without one holds where the vehicle is."""
    st = st._replace(plan=plan, mission=mission_mod.start(plan, st.mission))
    if st.mode == Mode.MISSION and not plan:
        return _at(st._replace(mode=Mode.HOLD), body)
    return st


def set_speed(st: AutopilotState, speed_mps: float | None) -> AutopilotState:
    """DO_CHANGE_SPEED: the cruise speed from now on (None: MPC_XY_CRUISE)."""
    return st._replace(speed_mps=speed_mps)


def _cruise(st: AutopilotState, p: AutopilotParams) -> float:
    return p.cruise_speed_mps if st.speed_mps is None else st.speed_mps


def reposition(
    st: AutopilotState, body: RigidBodyState, target_enu_m: Vec3, yaw_rad: float | None
) -> tuple[AutopilotState, Result]:
    """Fly to `target_enu_m` and hold there (PX4's DO_REPOSITION: Hold at a point).

    The carrot moves at MPC_XY_CRUISE; yaw None keeps the present heading. Only
    in flight: on the ground takeoff comes first.
    """
    if not st.armed or body.landed:
        return st, Result.TEMPORARILY_REJECTED
    ref = st.ref_enu_m if st.mode in (Mode.HOLD, Mode.POSITION) else body.pos_enu_m
    yaw = st.yaw_rad if yaw_rad is None else yaw_rad
    return st._replace(
        mode=Mode.HOLD, ref_enu_m=ref, target_enu_m=target_enu_m, yaw_rad=yaw
    ), Result.ACCEPTED


def offboard_setpoint(st: AutopilotState, sp: OffboardSetpoint) -> AutopilotState:
    return st._replace(setpoint=sp)


def _toward(a: Vec3, b: Vec3, step_m: float) -> Vec3:
    d = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if n <= step_m:
        return b
    k = step_m / n
    return (a[0] + d[0] * k, a[1] + d[1] * k, a[2] + d[2] * k)


def update(
    st: AutopilotState, body: RigidBodyState, t_s: float, dt_s: float, p: AutopilotParams
) -> AutopilotState:
    """Advance the mode logic one control period (transitions and the carrot)."""
    if st.mission.reached:  # the items completed in the last period only
        st = st._replace(mission=st.mission._replace(reached=()))
    if not st.armed:
        mode = _disarmed_mode(st.mode)
        if mode == Mode.OFFBOARD and _setpoint_lost(st, t_s, p):
            mode = Mode.HOLD
        return _at(st._replace(mode=mode, landed_since_s=None), body)
    mode = st.mode
    if mode == Mode.OFFBOARD and _setpoint_lost(st, t_s, p):
        return _at(st._replace(mode=Mode.HOLD), body)  # setpoint stream lost
    if mode == Mode.POSITION:
        st = _fly_sticks(st, body, t_s, dt_s, p)
    elif mode == Mode.HOLD:
        if st.ref_enu_m != st.target_enu_m:  # a reposition under way
            ref = _toward(st.ref_enu_m, st.target_enu_m, _cruise(st, p) * dt_s)
            st = st._replace(ref_enu_m=ref)
    elif mode == Mode.MISSION:
        st = _fly_mission(st, body, t_s, dt_s, p)
    elif mode == Mode.TAKEOFF:
        ref = _toward(st.ref_enu_m, st.target_enu_m, p.climb_speed_mps * dt_s)
        st = st._replace(ref_enu_m=ref)
        if ref == st.target_enu_m and abs(body.pos_enu_m[2] - ref[2]) < p.takeoff_done_tolerance_m:
            st = st._replace(mode=Mode.HOLD)
    elif mode == Mode.LAND:
        st = st._replace(ref_enu_m=_toward(st.ref_enu_m, st.target_enu_m, p.land_speed_mps * dt_s))
    elif mode == Mode.RTL:
        ref = _toward(st.ref_enu_m, st.target_enu_m, _cruise(st, p) * dt_s)
        st = st._replace(ref_enu_m=ref)
        if ref == st.target_enu_m:
            hx, hy, _ = return_point(st, ref)
            hz = st.home_enu_m[2]
            if st.rtl_phase == 0:
                st = st._replace(rtl_phase=1, target_enu_m=(hx, hy, ref[2]))
            elif st.rtl_phase == 1:
                st = st._replace(mode=Mode.LAND, target_enu_m=(hx, hy, hz - 1.0))
    elif mode == Mode.OFFBOARD and st.setpoint is not None:
        sp = st.setpoint
        if sp.pos_enu_m is not None:
            ref = _toward(st.ref_enu_m, sp.pos_enu_m, p.cruise_speed_mps * 2.0 * dt_s)
        elif sp.vel_enu_mps is not None:
            v = sp.vel_enu_mps
            ref = (
                st.ref_enu_m[0] + v[0] * dt_s,
                st.ref_enu_m[1] + v[1] * dt_s,
                st.ref_enu_m[2] + v[2] * dt_s,
            )
        else:
            ref = st.ref_enu_m
        st = st._replace(ref_enu_m=ref, yaw_rad=st.yaw_rad if sp.yaw_rad is None else sp.yaw_rad)
    # auto-disarm on the ground: soon after a landing, later if it never took off
    if body.landed and st.mode in (Mode.LAND, Mode.HOLD, Mode.POSITION):
        since = st.landed_since_s if st.landed_since_s is not None else t_s
        wait = p.disarm_after_land_s if st.mode == Mode.LAND else p.disarm_preflight_s
        if t_s - since >= wait:
            return _at(
                st._replace(armed=False, mode=Mode.HOLD, landed_since_s=None, speed_mps=None), body
            )
        return st._replace(landed_since_s=since)
    return st if st.landed_since_s is None else st._replace(landed_since_s=None)


def _fly_mission(
    st: AutopilotState, body: RigidBodyState, t_s: float, dt_s: float, p: AutopilotParams
) -> AutopilotState:
    lim = mission_mod.FlightLimits(
        p.takeoff_alt_m, p.acceptance_radius_m, p.alt_acceptance_m, p.mission_end_action
    )
    run, target, speed = mission_mod.step(
        st.plan,
        st.mission,
        body.pos_enu_m,
        body.landed,
        st.home_enu_m,
        st.target_enu_m,
        t_s,
        lim,
        st.speed_mps,
    )
    st = st._replace(mission=run, speed_mps=speed, target_enu_m=target.pos_enu_m)
    if target.yaw_rad is not None:
        st = st._replace(yaw_rad=target.yaw_rad)
    if target.then == "rtl":
        return _return(st, body, p)
    if target.then == "land":
        x, y, _ = body.pos_enu_m
        return st._replace(
            mode=Mode.LAND, target_enu_m=(x, y, st.home_enu_m[2] - 1.0), ref_enu_m=body.pos_enu_m
        )
    speed_now = p.climb_speed_mps if target.climb_only else _cruise(st, p)
    return st._replace(ref_enu_m=_toward(st.ref_enu_m, target.pos_enu_m, speed_now * dt_s))


def _fly_sticks(
    st: AutopilotState, body: RigidBodyState, t_s: float, dt_s: float, p: AutopilotParams
) -> AutopilotState:
    """Position mode: fresh sticks move the carrot (vehicle_sim.autopilot.manual)."""
    if not manual.fresh(st.sticks, t_s, p.manual_loss_timeout_s) or st.sticks is None:
        if st.stick_vel_enu_mps == (0.0, 0.0, 0.0):
            return st
        return st._replace(stick_vel_enu_mps=(0.0, 0.0, 0.0))
    lim = manual.StickLimits(
        p.manual_speed_mps,
        p.manual_climb_mps,
        p.manual_descent_mps,
        math.radians(p.manual_yaw_rate_dps),
        p.stick_deadzone,
    )
    ref, yaw, vel = manual.fly(
        st.ref_enu_m, st.yaw_rad, st.sticks, body.pos_enu_m, st.home_enu_m[2], dt_s, lim
    )
    return st._replace(ref_enu_m=ref, target_enu_m=ref, yaw_rad=yaw, stick_vel_enu_mps=vel)


def motors_idle(st: AutopilotState, body: RigidBodyState) -> bool:
    """Disarmed, or armed on the ground with nothing to climb to: rotors at idle
    (in Position mode the thrust stick may ask for a climb)."""
    if not st.armed:
        return True
    if st.mode == Mode.POSITION:
        return body.landed and st.ref_enu_m[2] <= body.pos_enu_m[2] + 0.05
    return body.landed and st.mode in (Mode.HOLD, Mode.LAND)


def reference(st: AutopilotState, body: RigidBodyState, p: AutopilotParams) -> Reference:
    """The tracker reference outside formation mode."""
    vel: Vec3 = (0.0, 0.0, 0.0)
    if st.mode == Mode.OFFBOARD and st.setpoint is not None:
        # velocity alone: the carrot integrates it; with a position: feed-forward
        vel = st.setpoint.vel_enu_mps or (0.0, 0.0, 0.0)
    elif st.mode == Mode.POSITION:
        vel = st.stick_vel_enu_mps  # the carrot moves with the sticks: feed-forward
    return Reference(st.ref_enu_m, vel, (0.0, 0.0, 0.0), st.yaw_rad)

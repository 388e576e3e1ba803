"""The vehicle's MAVLink telemetry, built as message objects from its state (pure).

Frames: the core works in ENU/FLU; MAVLink wants NED/FRD. Every conversion goes
through protocol.frames. LOCAL_POSITION_NED is about the fleet's common origin
(the geodetic home every vehicle is given), HOME_POSITION is the vehicle's own
launch point in that frame. Default rates follow a PX4 SITL's onboard link.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from protocol import frames
from protocol.mavlink import mavlink2, px4_custom_mode
from vehicle_sim.autopilot import AutopilotState, Mode
from vehicle_sim.dynamics import RigidBodyState

m = mavlink2

# PX4 main / sub modes for each of our modes
PX4_MODES: dict[Mode, tuple[int, int]] = {
    Mode.POSITION: (3, 0),
    Mode.HOLD: (4, 3),
    Mode.TAKEOFF: (4, 2),
    Mode.LAND: (4, 6),
    Mode.RTL: (4, 5),
    Mode.FORMATION: (4, 4),  # presented as AUTO.MISSION
    Mode.OFFBOARD: (6, 0),
}
MODES_BY_PX4 = {v: k for k, v in PX4_MODES.items()}

DEFAULT_INTERVALS_S: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 0.5,
    "EXTENDED_SYS_STATE": 0.2,
    "ATTITUDE": 0.02,
    "ATTITUDE_QUATERNION": 0.02,
    "LOCAL_POSITION_NED": 0.02,
    "GLOBAL_POSITION_INT": 0.02,
    "GPS_RAW_INT": 0.2,
    "HOME_POSITION": 2.0,
}
"""The API link's streams (where MAVSDK and MAVProxy connect), PX4 SITL-like."""

GCS_LINK_INTERVALS_S: dict[str, float] = {
    **DEFAULT_INTERVALS_S,
    "ATTITUDE": 0.1,
    "GLOBAL_POSITION_INT": 0.1,
    "GPS_RAW_INT": 1.0,
}
"""The ground-station link's streams: what our ground station records at the
sample rate (LOCAL_POSITION_NED, ATTITUDE_QUATERNION, 50 Hz) and the rest at
display rates; fewer datagrams per tick keep lockstep fast and large fleets in
real time. SET_MESSAGE_INTERVAL on that link changes them like on any other."""

# sensors we simulate as present, enabled and healthy
_SENSORS = (
    m.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | m.MAV_SYS_STATUS_SENSOR_3D_MAG
    | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | m.MAV_SYS_STATUS_SENSOR_GPS
    | m.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | m.MAV_SYS_STATUS_PREARM_CHECK
)


@dataclass(frozen=True)
class TelemetryContext:
    home: frames.Home
    t_boot_ms: int
    battery_remaining_pct: int = 100
    battery_voltage_mv: int = 4000


def heartbeat(ap: AutopilotState) -> Any:
    base = (
        m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | m.MAV_MODE_FLAG_STABILIZE_ENABLED
        | m.MAV_MODE_FLAG_GUIDED_ENABLED
    )
    if ap.armed:
        base |= m.MAV_MODE_FLAG_SAFETY_ARMED
    main, sub = PX4_MODES[ap.mode]
    status = m.MAV_STATE_ACTIVE if ap.armed else m.MAV_STATE_STANDBY
    return m.MAVLink_heartbeat_message(
        m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base, px4_custom_mode(main, sub), status, 3
    )


def sys_status(ctx: TelemetryContext) -> Any:
    return m.MAVLink_sys_status_message(
        _SENSORS,
        _SENSORS,
        _SENSORS,
        200,
        ctx.battery_voltage_mv,
        -1,
        ctx.battery_remaining_pct,
        0,
        0,
        0,
        0,
        0,
        0,
    )


def extended_sys_state(ap: AutopilotState, body: RigidBodyState) -> Any:
    if body.landed:
        landed = m.MAV_LANDED_STATE_ON_GROUND
    elif ap.mode == Mode.TAKEOFF:
        landed = m.MAV_LANDED_STATE_TAKEOFF
    elif ap.mode == Mode.LAND:
        landed = m.MAV_LANDED_STATE_LANDING
    else:
        landed = m.MAV_LANDED_STATE_IN_AIR
    return m.MAVLink_extended_sys_state_message(m.MAV_VTOL_STATE_UNDEFINED, landed)


def attitude(body: RigidBodyState, t_ms: int) -> Any:
    q_ned = frames.q_enu_flu_to_ned_frd(body.q_wxyz)
    roll, pitch, yaw = frames.euler_ned_frd_from_q(q_ned)
    p, q, r = body.omega_body_radps  # FLU -> FRD: (p, -q, -r)
    return m.MAVLink_attitude_message(t_ms, roll, pitch, yaw, p, -q, -r)


def attitude_quaternion(body: RigidBodyState, t_ms: int) -> Any:
    w, x, y, z = frames.q_enu_flu_to_ned_frd(body.q_wxyz)
    p, q, r = body.omega_body_radps
    return m.MAVLink_attitude_quaternion_message(t_ms, w, x, y, z, p, -q, -r, [0.0, 0.0, 0.0, 0.0])


def local_position_ned(body: RigidBodyState, t_ms: int) -> Any:
    """Local NED about the fleet's common origin (the geodetic home), so every
    vehicle and the ground station share one local frame."""
    n, e, d = frames.enu_to_ned(body.pos_enu_m)
    vn, ve, vd = frames.enu_to_ned(body.vel_enu_mps)
    return m.MAVLink_local_position_ned_message(t_ms, n, e, d, vn, ve, vd)


def global_position_int(
    body: RigidBodyState, ctx: TelemetryContext, home_enu_m: tuple[float, float, float], t_ms: int
) -> Any:
    lat, lon, alt = frames.enu_to_geodetic(ctx.home, body.pos_enu_m)
    rel_alt = body.pos_enu_m[2] - home_enu_m[2]
    vn, ve, vd = frames.enu_to_ned(body.vel_enu_mps)
    yaw_enu = math.atan2(
        2.0 * (body.q_wxyz[0] * body.q_wxyz[3] + body.q_wxyz[1] * body.q_wxyz[2]),
        1.0 - 2.0 * (body.q_wxyz[2] ** 2 + body.q_wxyz[3] ** 2),
    )
    hdg = frames.yaw_enu_to_heading_ned(yaw_enu)
    return m.MAVLink_global_position_int_message(
        t_ms,
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000),
        round(rel_alt * 1000),
        round(vn * 100),
        round(ve * 100),
        round(vd * 100),
        round(math.degrees(hdg) * 100) % 36000,
    )


def gps_raw_int(body: RigidBodyState, ctx: TelemetryContext, t_us: int) -> Any:
    lat, lon, alt = frames.enu_to_geodetic(ctx.home, body.pos_enu_m)
    speed = math.hypot(body.vel_enu_mps[0], body.vel_enu_mps[1])
    return m.MAVLink_gps_raw_int_message(
        t_us,
        m.GPS_FIX_TYPE_3D_FIX,
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000),
        80,
        120,
        round(speed * 100),
        65535,
        12,
    )


def home_position(ctx: TelemetryContext, home_enu_m: tuple[float, float, float]) -> Any:
    lat, lon, alt = frames.enu_to_geodetic(ctx.home, home_enu_m)
    n, e, d = frames.enu_to_ned(home_enu_m)
    return m.MAVLink_home_position_message(
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000),
        n,
        e,
        d,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
    )


def build(
    name: str, ap: AutopilotState, body: RigidBodyState, ctx: TelemetryContext, t_s: float
) -> Any | None:
    """The named message now, or None if this vehicle cannot send it."""
    t_ms = ctx.t_boot_ms + round(t_s * 1000.0)
    if name == "HEARTBEAT":
        return heartbeat(ap)
    if name == "SYS_STATUS":
        return sys_status(ctx)
    if name == "EXTENDED_SYS_STATE":
        return extended_sys_state(ap, body)
    if name == "ATTITUDE":
        return attitude(body, t_ms)
    if name == "ATTITUDE_QUATERNION":
        return attitude_quaternion(body, t_ms)
    if name == "LOCAL_POSITION_NED":
        return local_position_ned(body, t_ms)
    if name == "GLOBAL_POSITION_INT":
        return global_position_int(body, ctx, ap.home_enu_m, t_ms)
    if name == "GPS_RAW_INT":
        return gps_raw_int(body, ctx, t_ms * 1000)
    if name == "HOME_POSITION":
        return home_position(ctx, ap.home_enu_m)
    return None


MESSAGE_IDS: dict[int, str] = {
    getattr(m, f"MAVLINK_MSG_ID_{name}"): name for name in DEFAULT_INTERVALS_S
}

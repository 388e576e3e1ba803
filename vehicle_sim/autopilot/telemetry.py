"""The vehicle's MAVLink telemetry, built as message objects from its state (pure).

Frames: the core works in ENU/FLU; MAVLink wants NED/FRD. Every conversion goes
through protocol.frames. LOCAL_POSITION_NED is about the fleet's common origin
(the geodetic home every vehicle is given), HOME_POSITION is the vehicle's own
launch point in that frame; GLOBAL_POSITION_INT is the same point as
LOCAL_POSITION_NED, exactly converted (WGS-84), relative_alt the height above
HOME_POSITION. Heading: GLOBAL_POSITION_INT.hdg and ATTITUDE.yaw are the NED
yaw (from north, clockwise; a vehicle whose ENU yaw is 0 faces east: 90 deg).

Streams (default rates per link in DEFAULT_INTERVALS_S / GCS_LINK_INTERVALS_S,
each changed by SET_MESSAGE_INTERVAL and sent once by REQUEST_MESSAGE):
HEARTBEAT, SYS_STATUS (sensor bits; the pre-arm bit is healthy when an arm
request would be accepted; GEOFENCE present with a fence, unhealthy while
breached; battery voltage, current and remaining charge),
EXTENDED_SYS_STATE, ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
GLOBAL_POSITION_INT, GPS_RAW_INT, HOME_POSITION, BATTERY_STATUS (the model of
vehicle_sim.core.battery). AUTOPILOT_VERSION is sent on request only (interval 0
by default): its capability bits claim only what this vehicle implements.
STATUSTEXT carries vehicle_sim.autopilot.events.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from protocol import frames, mavlink_ext
from protocol.mavlink import FORMATION_MODE, MISSION_MODE, mavlink2, px4_custom_mode
from vehicle_sim.autopilot.events import Event
from vehicle_sim.autopilot.modes import AutopilotState, Mode
from vehicle_sim.core import battery
from vehicle_sim.core.battery import BatteryParams, BatteryState
from vehicle_sim.core.dynamics import RigidBodyState

m = mavlink2

# PX4 main / sub modes for each of our modes
PX4_MODES: dict[Mode, tuple[int, int]] = {
    Mode.POSITION: (3, 0),
    Mode.HOLD: (4, 3),
    Mode.TAKEOFF: (4, 2),
    Mode.LAND: (4, 6),
    Mode.RTL: (4, 5),
    Mode.MISSION: MISSION_MODE,
    Mode.FORMATION: FORMATION_MODE,  # as PX4 presents an external (companion) mode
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
    "BATTERY_STATUS": 1.0,
    "AUTOPILOT_VERSION": 0.0,
    "MISSION_CURRENT": 1.0,
    "CURRENT_MODE": 2.0,
    "PROTOCOL_VERSION": 0.0,
    "AVAILABLE_MODES": 0.0,
}
"""The API link's streams (where MAVSDK and MAVProxy connect), PX4 SITL-like;
0.0: not streamed, sent on request (REQUEST_MESSAGE) or after a SET_MESSAGE_INTERVAL."""

GCS_LINK_INTERVALS_S: dict[str, float] = {
    **DEFAULT_INTERVALS_S,
    "EXTENDED_SYS_STATE": 1.0,
    "ATTITUDE": 0.25,
    "GLOBAL_POSITION_INT": 0.25,
    "GPS_RAW_INT": 1.0,
}
"""The ground-station link's streams: what our ground station records at the
sample rate (LOCAL_POSITION_NED, ATTITUDE_QUATERNION, 50 Hz) and the rest at
display and log rates (4 Hz and slower); every message is packed by the vehicle
and parsed by the ground station, about 30 µs each on a busy host, so fewer of
them keep lockstep fast and large fleets in real time. SET_MESSAGE_INTERVAL on
that link changes them like on any other."""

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
    | m.MAV_SYS_STATUS_SENSOR_BATTERY
    | m.MAV_SYS_STATUS_PREARM_CHECK
)

CAPABILITIES = (
    m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
"""AUTOPILOT_VERSION.capabilities: MAVLink 2 framing, bytewise parameters,
COMMAND_INT, SET_POSITION_TARGET_LOCAL_NED, the mission protocol with INT items (and
the deprecated float MISSION_ITEM / MISSION_REQUEST), fences and rally points. Not
claimed: FTP, SET_ATTITUDE_TARGET, SET_POSITION_TARGET_GLOBAL_INT, terrain, flight
termination, C-cast parameters."""
SOFTWARE_VERSION = (0, 1, 0)
"""The project's version (pyproject.toml), in AUTOPILOT_VERSION.flight_sw_version."""
UID_BASE = 0x5357_4D53_0000_0000  # "SWMS": swarm-sitl; the vehicle id is the low bits

_UINT16_UNKNOWN = 0xFFFF
_INT16_UNKNOWN = 0x7FFF
_CHARGE_STATES = {
    "ok": m.MAV_BATTERY_CHARGE_STATE_OK,
    "low": m.MAV_BATTERY_CHARGE_STATE_LOW,
    "critical": m.MAV_BATTERY_CHARGE_STATE_CRITICAL,
    "empty": m.MAV_BATTERY_CHARGE_STATE_EMERGENCY,
}


@dataclass(frozen=True)
class TelemetryContext:
    home: frames.Home
    t_boot_ms: int
    uid: int = UID_BASE
    """AUTOPILOT_VERSION.uid: unique per vehicle."""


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


def _remaining_pct(bat: BatteryState, bp: BatteryParams) -> int:
    return round(100.0 * battery.state_of_charge(bat, bp))


def sys_status(
    ap: AutopilotState, body: RigidBodyState, bat: BatteryState, bp: BatteryParams
) -> Any:
    """Sensors present, enabled and healthy; the pre-arm check passes when an
    arm request would be accepted (on the ground, or armed already); battery
    unhealthy at the critical level; GEOFENCE present and enabled with a fence
    plan or a distance limit, healthy unless breached (PX4 sends no GEOFENCE bits)."""
    present = _SENSORS
    health = _SENSORS
    if not (ap.armed or body.landed):
        health &= ~m.MAV_SYS_STATUS_PREARM_CHECK
    if battery.charge_level(bat, bp) in ("critical", "empty"):
        health &= ~m.MAV_SYS_STATUS_SENSOR_BATTERY
    if ap.fence_watch.enabled:  # health bits only for what is present (swarm-sitl conform)
        present |= m.MAV_SYS_STATUS_GEOFENCE
        if not ap.fence_watch.breached:
            health |= m.MAV_SYS_STATUS_GEOFENCE
    return m.MAVLink_sys_status_message(
        present,
        present,
        health,
        200,
        min(0xFFFE, round(bat.voltage_v * 1000.0)),
        min(0x7FFF, round(bat.current_a * 100.0)),
        _remaining_pct(bat, bp),
        0,
        0,
        0,
        0,
        0,
        0,
    )


def battery_status(bat: BatteryState, bp: BatteryParams) -> Any:
    """BATTERY_STATUS: cell voltages (equal shares), current, consumption, charge."""
    n = min(bp.cells, 10)
    cell_mv = min(0xFFFE, round(bat.voltage_v / bp.cells * 1000.0))
    volts = [cell_mv] * n + [_UINT16_UNKNOWN] * (10 - n)
    left = battery.time_remaining_s(bat, bp)
    return m.MAVLink_battery_status_message(
        0,
        m.MAV_BATTERY_FUNCTION_ALL,
        m.MAV_BATTERY_TYPE_LIPO,
        _INT16_UNKNOWN,  # temperature not modelled
        volts,
        min(0x7FFF, round(bat.current_a * 100.0)),
        round(bat.consumed_mah),
        round(bat.energy_j / 100.0),  # hJ
        _remaining_pct(bat, bp),
        0 if left is None else min(2**31 - 1, round(left)),  # 0: no estimate
        _CHARGE_STATES[battery.charge_level(bat, bp)],
        [0, 0, 0, 0],
        0,
        0,
    )


def autopilot_version(ctx: TelemetryContext) -> Any:
    major, minor, patch = SOFTWARE_VERSION
    sw = major << 24 | minor << 16 | patch << 8 | m.FIRMWARE_VERSION_TYPE_DEV
    return m.MAVLink_autopilot_version_message(
        CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, ctx.uid, [0] * 18
    )


def statustext(ev: Event) -> Any:
    return m.MAVLink_statustext_message(int(ev.severity), ev.text.encode("ascii")[:50], 0, 0)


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
    name: str,
    ap: AutopilotState,
    body: RigidBodyState,
    ctx: TelemetryContext,
    t_s: float,
    bat: BatteryState,
    bp: BatteryParams,
) -> Any | None:
    """The named message now, or None if this vehicle cannot send it."""
    t_ms = ctx.t_boot_ms + round(t_s * 1000.0)
    if name == "HEARTBEAT":
        return heartbeat(ap)
    if name == "SYS_STATUS":
        return sys_status(ap, body, bat, bp)
    if name == "BATTERY_STATUS":
        return battery_status(bat, bp)
    if name == "AUTOPILOT_VERSION":
        return autopilot_version(ctx)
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


DUE_TABLE_MAX_TICKS = 12_000
"""Longest common period of a link's streams kept as a table (2 minutes of ticks)."""


def due_streams(every: dict[str, int], phase: Callable[[int], int], tick: int) -> list[str]:
    """The streams due at `tick`, in `every`'s order: stream n of period k > 0
    ticks is due when (tick + phase(k)) % k == 0."""
    return [n for n, k in every.items() if k > 0 and (tick + phase(k)) % k == 0]


def due_table(every: dict[str, int], phase: Callable[[int], int]) -> list[list[str]] | None:
    """`due_streams` for each tick t of one common period of the streams (the
    least common multiple of their periods in ticks). None when that span is
    over DUE_TABLE_MAX_TICKS (unusual periods: ask due_streams at each tick)."""
    periods = [k for k in every.values() if k > 0]
    span = math.lcm(*periods) if periods else 1
    if span > DUE_TABLE_MAX_TICKS:
        return None
    phases = {k: phase(k) for k in set(periods)}
    return [due_streams(every, phases.__getitem__, t) for t in range(span)]


_EXT_IDS = {
    "PROTOCOL_VERSION": mavlink_ext.PROTOCOL_VERSION_ID,
    "AVAILABLE_MODES": mavlink_ext.AVAILABLE_MODES_ID,
    "CURRENT_MODE": mavlink_ext.CURRENT_MODE_ID,
}
MESSAGE_IDS: dict[int, str] = {
    _EXT_IDS.get(name) or getattr(m, f"MAVLINK_MSG_ID_{name}"): name for name in DEFAULT_INTERVALS_S
}
SERVICE_MESSAGES = frozenset({"MISSION_CURRENT", "CURRENT_MODE", "PROTOCOL_VERSION", "AVAILABLE_MODES"})
"""Built by the shell with vehicle_sim.autopilot.services (they need the mission plans'
ids and the commanded mode), not by `build`."""

"""Rules: the telemetry a ground station draws, and its frames (NED, geodetic,
attitude) checked against each other."""

from __future__ import annotations

import math
from typing import Any

from protocol.frames import Home, geodetic_to_enu
from swarm_sitl.conform.client import m
from swarm_sitl.conform.registry import Context, Result, fail, na, ok, rule

STREAMS = ("SYS_STATUS", "ATTITUDE", "GLOBAL_POSITION_INT", "EXTENDED_SYS_STATE")


@rule(
    "telemetry.streams",
    "SYS_STATUS, ATTITUDE, GLOBAL_POSITION_INT, EXTENDED_SYS_STATE "
    "within 5 s of a ground station's heartbeat",
    "MAVSDK's telemetry sources (battery, "
    "attitude, position, in_air); QGroundControl's instruments",
)
def telemetry_streams(ctx: Context) -> Result:
    c = ctx.client
    c.drain()
    seen = {msg.get_type() for msg in c.collect(STREAMS, 5.0)}
    missing = [s for s in STREAMS if s not in seen]
    if missing:
        return fail(f"missing {', '.join(missing)}")
    return ok("all four heard")


@rule(
    "telemetry.sys-status",
    "SYS_STATUS values in their ranges; health bits only for "
    "present sensors; PREARM_CHECK reported",
    "common.xml SYS_STATUS; MAVSDK health (is_armable reads PREARM_CHECK)",
)
def telemetry_sys_status(ctx: Context) -> Result:
    st = ctx.client.wait("SYS_STATUS", 5.0)
    bad = []
    if not -1 <= st.battery_remaining <= 100:
        bad.append(f"battery_remaining {st.battery_remaining}")
    if st.current_battery < -1:
        bad.append(f"current_battery {st.current_battery}")
    present, health = st.onboard_control_sensors_present, st.onboard_control_sensors_health
    stray = health & ~present & ~m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    if stray:
        bad.append(f"health bits {stray:#x} without present bits")
    prearm = m.MAV_SYS_STATUS_PREARM_CHECK
    seen = (
        f"{st.voltage_battery} mV, {st.current_battery} cA, {st.battery_remaining} %, "
        f"present {present:#x}, health {health:#x}, prearm check "
        f"{'reported' if present & prearm else 'not reported'}"
    )
    if not present & prearm:
        bad.append("no PREARM_CHECK present bit")
    return fail("; ".join(bad) + f" ({seen})") if bad else ok(seen)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _euler(q: Any) -> tuple[float, float, float]:
    w, x, y, z = q.q1, q.q2, q.q3, q.q4
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _same_tick(ctx: Context, kinds: tuple[str, ...], tries: int = 40) -> dict[str, Any] | None:
    """One message of each kind with the same time_boot_ms (the same instant)."""
    by_ms: dict[int, dict[str, Any]] = {}
    for _ in range(tries * len(kinds)):
        msg = ctx.client.recv(set(kinds), 1.0)
        if msg is None:
            return None
        row = by_ms.setdefault(msg.time_boot_ms, {})
        row[msg.get_type()] = msg
        if len(row) == len(kinds):
            return row
    return None


@rule(
    "frames.attitude",
    "ATTITUDE in range; ATTITUDE_QUATERNION a unit quaternion with the "
    "same angles; GLOBAL_POSITION_INT.hdg = ATTITUDE.yaw",
    "common.xml: FRD body, NED world frames; hdg in cdeg 0..35999 (UINT16_MAX unknown)",
)
def frames_attitude(ctx: Context) -> Result:
    lim, c = ctx.limits, ctx.client
    att = c.wait("ATTITUDE", 5.0)
    bad, seen = [], []
    if not (abs(att.roll) <= math.pi and abs(att.pitch) <= math.pi / 2 and abs(att.yaw) <= math.pi):
        bad.append(f"ATTITUDE angles out of range: {att.roll}, {att.pitch}, {att.yaw}")
    pair = _same_tick(ctx, ("ATTITUDE", "ATTITUDE_QUATERNION"))
    if pair is None:
        seen.append("no ATTITUDE_QUATERNION of the same time (quaternion not checked)")
    else:
        a, q = pair["ATTITUDE"], pair["ATTITUDE_QUATERNION"]
        norm = math.sqrt(q.q1**2 + q.q2**2 + q.q3**2 + q.q4**2)
        if abs(norm - 1.0) > 1e-3:
            bad.append(f"|q| = {norm:.4f}")
        diff = max(
            abs(_wrap(u - v)) for u, v in zip(_euler(q), (a.roll, a.pitch, a.yaw), strict=True)
        )
        (bad if diff > lim.attitude_rad else seen).append(f"quaternion vs ATTITUDE: {diff:.4f} rad")
    pair = _same_tick(ctx, ("ATTITUDE", "GLOBAL_POSITION_INT"))
    if pair is None:
        seen.append("no GLOBAL_POSITION_INT of the same time (heading not checked)")
    else:
        hdg = pair["GLOBAL_POSITION_INT"].hdg
        if hdg == 65535:
            seen.append("hdg unknown")
        elif not 0 <= hdg <= 35999:
            bad.append(f"hdg {hdg} outside 0..35999")
        else:
            want = math.degrees(pair["ATTITUDE"].yaw) % 360.0 * 100.0
            d = abs((hdg - want + 18000.0) % 36000.0 - 18000.0)
            (bad if d > lim.heading_cdeg else seen).append(f"hdg {hdg} vs yaw: {d:.0f} cdeg")
    return fail("; ".join(bad + seen)) if bad else ok("; ".join(seen))


@rule(
    "frames.global-local",
    "GLOBAL_POSITION_INT, LOCAL_POSITION_NED and HOME_POSITION agree "
    "(offset from home, heights, velocities)",
    "NED: x north, y east, z down; relative_alt "
    "= height above home; alt - home altitude = relative_alt; GPI velocities cm/s",
)
def frames_global_local(ctx: Context) -> Result:
    c, lim = ctx.client, ctx.limits
    _result, home = c.request_message(m.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION")
    if home is None:
        return na("no HOME_POSITION")
    pair = _same_tick(ctx, ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"))
    if pair is None:
        return na("no LOCAL_POSITION_NED and GLOBAL_POSITION_INT of the same time")
    lpn, gpi = pair["LOCAL_POSITION_NED"], pair["GLOBAL_POSITION_INT"]
    origin = Home(home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3)
    east, north, _ = geodetic_to_enu(origin, gpi.lat * 1e-7, gpi.lon * 1e-7, origin.alt_m)
    errs = {
        "north": (north - (lpn.x - home.x), lim.horizontal_m),
        "east": (east - (lpn.y - home.y), lim.horizontal_m),
        "relative_alt": (gpi.relative_alt * 1e-3 + (lpn.z - home.z), lim.vertical_m),
        "alt - home": ((gpi.alt - home.altitude - gpi.relative_alt) * 1e-3, lim.vertical_m),
        "vx": ((gpi.vx - lpn.vx * 100) * 1e-2, lim.velocity_cmps * 1e-2),
        "vy": ((gpi.vy - lpn.vy * 100) * 1e-2, lim.velocity_cmps * 1e-2),
        "vz": ((gpi.vz - lpn.vz * 100) * 1e-2, lim.velocity_cmps * 1e-2),
    }
    seen = ", ".join(f"{k} {v:+.3f}" for k, (v, _) in errs.items())
    bad = [k for k, (v, tol) in errs.items() if abs(v) > tol]
    if bad:
        return fail(f"{', '.join(bad)} disagree (differences in m, m/s: {seen})")
    return ok(f"differences (m, m/s): {seen}")


@rule(
    "telemetry.landed-state",
    "EXTENDED_SYS_STATE.landed_state is defined; disarmed means ON_GROUND",
    "MAVSDK in_air reads only EXTENDED_SYS_STATE (UNDEFINED keeps the last value)",
)
def telemetry_landed(ctx: Context) -> Result:
    c = ctx.client
    ess = c.wait("EXTENDED_SYS_STATE", 5.0)
    armed = c.armed()
    name = m.enums["MAV_LANDED_STATE"].get(ess.landed_state)
    seen = f"landed_state {name.name if name else ess.landed_state}, {'armed' if armed else 'disarmed'}"
    if ess.landed_state == m.MAV_LANDED_STATE_UNDEFINED or name is None:
        return fail(seen)
    if not armed and ess.landed_state != m.MAV_LANDED_STATE_ON_GROUND:
        return fail(seen)
    return ok(seen)

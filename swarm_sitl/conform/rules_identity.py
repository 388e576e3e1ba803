"""Rules: heartbeat, link, identity (AUTOPILOT_VERSION, PROTOCOL_VERSION, HOME)
and the command protocol."""

from __future__ import annotations

import itertools
import math
import time
from typing import Any

from swarm_sitl.conform.client import CLIENT_COMPID, CLIENT_SYSID, CheckError, m
from swarm_sitl.conform.messages import MSG_ID_PROTOCOL_VERSION, protocol_version
from swarm_sitl.conform.registry import Context, Result, fail, na, ok, rule

UNKNOWN_COMMAND = 31337
CAP = {
    "MAVLINK2": m.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    "PARAM_ENCODE_BYTEWISE": m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    "PARAM_ENCODE_C_CAST": m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    "COMMAND_INT": m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
    "MISSION_INT": m.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
    "MISSION_FENCE": m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
    "MISSION_RALLY": m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
}


def autopilot_version(ctx: Context) -> Any:
    """The target's AUTOPILOT_VERSION (REQUEST_MESSAGE 148), asked once per run;
    None if it gave none."""
    if "autopilot_version" not in ctx.facts:
        try:
            result, av = ctx.client.request_message(
                m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION"
            )
        except CheckError:  # not answered: the capabilities are unknown
            result, av = m.MAV_RESULT_FAILED, None
        ctx.facts["autopilot_version"] = av if result == m.MAV_RESULT_ACCEPTED else None
    return ctx.facts["autopilot_version"]


def capabilities(ctx: Context) -> int | None:
    av = autopilot_version(ctx)
    return None if av is None else int(av.capabilities)


def cap_names(bits: int) -> str:
    return ", ".join(n for n, b in CAP.items() if bits & b) or "none"


def result_name(result: int) -> str:
    entry = m.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry else str(result)


# ---------------------------------------------------------------- heartbeat


@rule(
    "heartbeat.present",
    "a HEARTBEAT from the autopilot (component 1)",
    "heartbeat service; MAVSDK's first_autopilot() needs component 1",
)
def heartbeat_present(ctx: Context) -> Result:
    hb = ctx.client.heartbeat(timeout_s=5.0)
    return ok(
        f"system {hb.get_srcSystem()} component {hb.get_srcComponent()}, "
        f"type {hb.type}, autopilot {hb.autopilot}"
    )


@rule(
    "heartbeat.rate",
    "heartbeats at >= 0.6 Hz with no gap over 3 s (6 s sampled)",
    "devguide: 1 Hz typical; MAVSDK drops a system after 3 s without one",
)
def heartbeat_rate(ctx: Context) -> Result:
    c, lim = ctx.client, ctx.limits
    c.heartbeat(timeout_s=5.0)
    t = [time.monotonic()]
    end = t[0] + 6.0
    while (left := end - time.monotonic()) > 0:
        if c.recv({"HEARTBEAT"}, left) is not None:
            t.append(time.monotonic())
    span = t[-1] - t[0]
    gaps = [b - a for a, b in itertools.pairwise(t)] or [math.inf]
    rate = (len(t) - 1) / span if span > 0 else 0.0
    seen = f"{len(t) - 1} beats in {span:.1f} s ({rate:.2f} Hz), largest gap {max(gaps):.2f} s"
    if (
        not lim.heartbeat_min_hz <= rate <= lim.heartbeat_max_hz
        or max(gaps) > lim.heartbeat_max_gap_s
    ):
        return fail(seen)
    return ok(seen)


@rule(
    "heartbeat.content",
    "HEARTBEAT: a vehicle type, an autopilot, CUSTOM_MODE_ENABLED, mavlink_version 3, a MAV_STATE",
    "common.xml HEARTBEAT; MAVSDK decodes modes only with CUSTOM_MODE_ENABLED",
)
def heartbeat_content(ctx: Context) -> Result:
    hb = ctx.client.heartbeat()
    bad = []
    if hb.type in (m.MAV_TYPE_GENERIC, m.MAV_TYPE_GCS):
        bad.append(f"type {hb.type} is not a vehicle")
    if hb.autopilot == m.MAV_AUTOPILOT_INVALID:
        bad.append("autopilot INVALID (8): not an autopilot")
    if not hb.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        bad.append(f"base_mode {hb.base_mode} lacks CUSTOM_MODE_ENABLED")
    if hb.mavlink_version != 3:
        bad.append(f"mavlink_version {hb.mavlink_version}, not 3")
    if hb.system_status not in m.enums["MAV_STATE"] or hb.system_status >= m.MAV_STATE_ENUM_END:
        bad.append(f"system_status {hb.system_status} is not a MAV_STATE")
    seen = (
        f"type {hb.type}, autopilot {hb.autopilot}, base_mode {hb.base_mode}, custom_mode "
        f"{hb.custom_mode}, system_status {hb.system_status}"
    )
    return fail("; ".join(bad) + f" ({seen})") if bad else ok(seen)


@rule(
    "link.mavlink2",
    "every frame from the target is MAVLink 2",
    "QGroundControl and MAVSDK speak MAVLink 2; MAVLINK2 capability",
)
def link_mavlink2(ctx: Context) -> Result:
    c = ctx.client
    v1, v2 = c.frames_v1, c.frames_v2
    c.collect("HEARTBEAT", 2.0)
    v1, v2 = c.frames_v1 - v1, c.frames_v2 - v2
    if v2 == 0 or v1:
        return fail(f"{v1} MAVLink 1 and {v2} MAVLink 2 frames in 2 s")
    return ok(f"{v2} MAVLink 2 frames in 2 s, none MAVLink 1")


@rule(
    "link.sequence",
    "sequence numbers step by one per component: under 1 % counted as lost over 5 s",
    "how pymavlink, MAVProxy and QGroundControl count lost messages (one counter per "
    "component and link)",
)
def link_sequence(ctx: Context) -> Result:
    c = ctx.client
    n0, lost0 = c.seq_frames, c.seq_lost
    c.collect("HEARTBEAT", 5.0)
    n, lost = c.seq_frames - n0, c.seq_lost - lost0
    if n < 3:
        return fail(f"only {n} frames in 5 s")
    seen = f"{lost} counted as lost for {n} frames received"
    return fail(seen) if lost > ctx.limits.sequence_gap_fraction * (n + lost) else ok(seen)


# ---------------------------------------------------------------- identity


@rule(
    "identity.autopilot-version",
    "REQUEST_MESSAGE(AUTOPILOT_VERSION) answered; capabilities MAVLINK2 and one PARAM_ENCODE bit",
    "QGC connect step 1; parameter protocol (encoding)",
)
def identity_autopilot_version(ctx: Context) -> Result:
    c = ctx.client
    result, av = c.request_message(m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
    if result != m.MAV_RESULT_ACCEPTED:
        return fail(f"REQUEST_MESSAGE(148) answered {result_name(result)}")
    if av is None:
        return fail("ACCEPTED but no AUTOPILOT_VERSION within 3 s")
    ctx.facts["autopilot_version"] = av
    caps = int(av.capabilities)
    bad = []
    if not caps & CAP["MAVLINK2"]:
        bad.append("no MAVLINK2 capability")
    enc = [n for n in ("PARAM_ENCODE_BYTEWISE", "PARAM_ENCODE_C_CAST") if caps & CAP[n]]
    if len(enc) != 1:
        bad.append(f"parameter encodings claimed: {enc or 'none'} (need exactly one)")
    r520 = c.command(m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    sw = av.flight_sw_version
    seen = (
        f"capabilities {caps:#x} ({cap_names(caps)}), flight_sw {sw >> 24}.{sw >> 16 & 255}."
        f"{sw >> 8 & 255}; MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: {result_name(r520)}"
    )
    return fail("; ".join(bad) + f" ({seen})") if bad else ok(seen)


@rule(
    "identity.protocol-version",
    "REQUEST_MESSAGE(PROTOCOL_VERSION): MAVLink 2 frame, min <= version <= max, max >= 200",
    "QGC connect step 2: without it QGC falls back to MAVLink 1 and skips fence and rally",
)
def identity_protocol_version(ctx: Context) -> Result:
    result, msg = ctx.client.request_message(
        MSG_ID_PROTOCOL_VERSION,
        {"PROTOCOL_VERSION", "UNKNOWN_300"},
        cond=lambda x: protocol_version(x) is not None,
    )
    if result != m.MAV_RESULT_ACCEPTED:
        return fail(f"REQUEST_MESSAGE(300) answered {result_name(result)}")
    pv = protocol_version(msg) if msg is not None else None
    if pv is None:
        return fail("ACCEPTED but no PROTOCOL_VERSION (with a valid CRC) within 3 s")
    seen = f"version {pv.version}, min {pv.min_version}, max {pv.max_version}"
    if not pv.mavlink2_frame:
        return fail(f"sent in a MAVLink 1 frame ({seen})")
    if not pv.min_version <= pv.version <= pv.max_version or pv.max_version < 200:
        return fail(seen)
    return ok(seen)


@rule(
    "identity.home-position",
    "REQUEST_MESSAGE(HOME_POSITION) -> a finite HOME_POSITION",
    "MAVSDK health is_home_position_ok (it asks every 2 s)",
)
def identity_home(ctx: Context) -> Result:
    result, home = ctx.client.request_message(m.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION")
    if home is None:
        return fail(f"no HOME_POSITION (REQUEST_MESSAGE answered {result_name(result)})")
    lat, lon, alt = home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3
    if not (
        -90 <= lat <= 90
        and -180 <= lon <= 180
        and all(map(math.isfinite, (home.x, home.y, home.z)))
    ):
        return fail(f"HOME_POSITION out of range: {lat}, {lon}")
    return ok(
        f"{lat:.7f}, {lon:.7f}, {alt:.2f} m; local {home.x:.2f}, {home.y:.2f}, "
        f"{home.z:.2f} (ACK {result_name(result)})"
    )


# ---------------------------------------------------------------- commands


def _ack_from(acks: list[Any]) -> str:
    return (
        ", ".join(
            f"{result_name(a.result)} to {a.target_system}/{a.target_component}" for a in acks
        )
        or "none"
    )


@rule(
    "commands.ack",
    "an unknown COMMAND_LONG (confirmation 0, then 1): one ACK each, "
    "UNSUPPORTED, addressed to the sender",
    "command protocol; MAVSDK drops ACKs addressed to others and retries with confirmation 0",
)
def commands_ack(ctx: Context) -> Result:
    c = ctx.client
    seen = []
    for confirmation in (0, 1):
        c.drain()
        c.command_long(UNKNOWN_COMMAND, confirmation=confirmation)
        acks = c.acks(UNKNOWN_COMMAND)
        seen.append(f"confirmation {confirmation}: {_ack_from(acks)}")
        if len(acks) != 1:
            return fail(f"{len(acks)} ACKs; " + "; ".join(seen))
        a = acks[0]
        if (a.target_system, a.target_component) != (CLIENT_SYSID, CLIENT_COMPID):
            return fail("ACK not addressed to the sender; " + "; ".join(seen))
        if a.result != m.MAV_RESULT_UNSUPPORTED:
            return fail("; ".join(seen))
    return ok("; ".join(seen))


@rule(
    "commands.command-int",
    "an unknown COMMAND_INT: one ACK, UNSUPPORTED, to the sender",
    "COMMAND_INT capability; command protocol",
)
def commands_int(ctx: Context) -> Result:
    c = ctx.client
    c.drain()
    c.command_int(UNKNOWN_COMMAND, m.MAV_FRAME_GLOBAL, x=0, y=0, z=0.0)
    acks = c.acks(UNKNOWN_COMMAND)
    caps = capabilities(ctx)
    if not acks and caps is not None and not caps & CAP["COMMAND_INT"]:
        return na("no COMMAND_INT capability and no ACK")
    if len(acks) != 1:
        return fail(f"{len(acks)} ACKs ({_ack_from(acks)})")
    a = acks[0]
    good = a.result == m.MAV_RESULT_UNSUPPORTED and (a.target_system, a.target_component) == (
        CLIENT_SYSID,
        CLIENT_COMPID,
    )
    return ok(_ack_from(acks)) if good else fail(_ack_from(acks))


@rule(
    "commands.targeting",
    "commands for another system or component get no ACK; for "
    "component 0 and for broadcast (0, 0) one",
    "routing: MAVSDK sends every packet to every remote; MAV_COMP_ID_ALL is answered",
)
def commands_targeting(ctx: Context) -> Result:
    c = ctx.client
    sysid = c.target[0]
    other_sys = sysid % 250 + 1
    seen, bad = [], []
    for target, want in (((other_sys, 1), 0), ((sysid, 99), 0), ((sysid, 0), 1), ((0, 0), 1)):
        c.drain()
        c.command_long(UNKNOWN_COMMAND, target=target)
        n = len(c.acks(UNKNOWN_COMMAND, timeout_s=1.5 if want == 0 else 3.0))
        seen.append(f"to {target[0]}/{target[1]}: {n} ACK")
        if n != want:
            bad.append(seen[-1] + f" (expected {want})")
    return fail("; ".join(bad)) if bad else ok("; ".join(seen))


@rule(
    "commands.request-message",
    "REQUEST_MESSAGE of a message nobody sends: one ACK, not ACCEPTED",
    "request-message service: an ACCEPTED promises the message",
)
def commands_request_unknown(ctx: Context) -> Result:
    c = ctx.client
    c.drain()
    c.command_long(m.MAV_CMD_REQUEST_MESSAGE, 0xFFFF - 2)
    acks = c.acks(m.MAV_CMD_REQUEST_MESSAGE)
    if len(acks) != 1:
        return fail(f"{len(acks)} ACKs")
    if acks[0].result == m.MAV_RESULT_ACCEPTED:
        return fail("ACCEPTED for message id 65533")
    return ok(f"{result_name(acks[0].result)} for message id 65533")


def _attitude_ms(ctx: Context, n: int = 6) -> list[int]:
    c = ctx.client
    c.drain()
    return [a.time_boot_ms for a in c.collect("ATTITUDE", 4.0, limit=n)]


@rule(
    "commands.message-interval",
    "SET_MESSAGE_INTERVAL(ATTITUDE) 200 ms -> ATTITUDE 200 ms "
    "apart; -1 stops it; 0 restores the default",
    "devguide message intervals (replaces REQUEST_DATA_STREAM)",
)
def commands_message_interval(ctx: Context) -> Result:
    c, att = ctx.client, m.MAVLINK_MSG_ID_ATTITUDE
    if not _attitude_ms(ctx, 2):
        return na("no ATTITUDE stream to change")
    r = c.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, att, 200_000)
    if r == m.MAV_RESULT_UNSUPPORTED:
        return na("SET_MESSAGE_INTERVAL is UNSUPPORTED")
    try:
        if r != m.MAV_RESULT_ACCEPTED:
            return fail(f"200 ms interval answered {result_name(r)}")
        t = _attitude_ms(ctx)
        periods = [b - a for a, b in itertools.pairwise(t)]
        if not periods or any(abs(p - 200) > ctx.limits.interval_ms for p in periods):
            return fail(f"periods after a 200 ms interval: {periods} ms")
        if c.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, att, -1) != m.MAV_RESULT_ACCEPTED:
            return fail("interval -1 (off) not ACCEPTED")
        c.drain()
        if late := c.collect("ATTITUDE", 1.5):
            return fail(f"{len(late)} ATTITUDE in 1.5 s after interval -1")
        seen = f"200 ms: periods {sorted(set(periods))} ms; -1: none in 1.5 s"
    finally:
        r0 = c.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, att, 0)
    if r0 != m.MAV_RESULT_ACCEPTED or not _attitude_ms(ctx, 2):
        return fail(seen + f"; interval 0 (default) answered {result_name(r0)}, stream not back")
    return ok(seen + "; 0: default back")


def require(cond: bool, what: str) -> None:
    if not cond:
        raise CheckError(what)

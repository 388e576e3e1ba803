"""Rules: flight modes (the PX4 custom-mode layout, the standard modes
protocol), component metadata, PING, TIMESYNC and QGroundControl's connect
sequence."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from protocol.mavlink import PX4Mode, decode_px4_custom_mode, mode_name
from swarm_sitl.conform.client import CLIENT_COMPID, CLIENT_SYSID, m
from swarm_sitl.conform.messages import (
    CMD_DO_SET_STANDARD_MODE,
    MSG_ID_AVAILABLE_MODES,
    MSG_ID_COMPONENT_METADATA,
    MSG_ID_CURRENT_MODE,
)
from swarm_sitl.conform.qgc import QgcConnect
from swarm_sitl.conform.registry import Context, Result, fail, na, ok, rule
from swarm_sitl.conform.rules_identity import result_name


@rule(
    "modes.heartbeat-decode",
    "a PX4 autopilot's custom_mode is a PX4 main/sub mode",
    "MAVSDK and pymavlink/MAVProxy decode custom_mode = main << 16 | sub << 24 for PX4",
)
def modes_decode(ctx: Context) -> Result:
    hb = ctx.client.heartbeat()
    if hb.autopilot != m.MAV_AUTOPILOT_PX4:
        return na(f"autopilot {hb.autopilot} is not PX4 (its own mode table)")
    main, sub = decode_px4_custom_mode(hb.custom_mode)
    if PX4Mode.from_main_sub(main, sub) is None and mode_name(main, sub) == "Unknown":
        return fail(f"custom_mode {hb.custom_mode}: main {main} sub {sub} is no PX4 mode")
    return ok(f"custom_mode {hb.custom_mode} = {mode_name(main, sub)} (main {main}, sub {sub})")


def _mode_index(index: int) -> Callable[[Any], bool]:
    def match(msg: Any) -> bool:
        return bool(msg.mode_index == index)

    return match


def available_modes(ctx: Context) -> tuple[str, list[Any]]:
    """AVAILABLE_MODES as QGC asks (index 1, 2, ... one at a time): ('ok', modes)
    or (why not, modes so far). Cached for the run."""
    if "modes" in ctx.facts:
        cached: tuple[str, list[Any]] = ctx.facts["modes"]
        return cached
    c, modes = ctx.client, []
    index, number = 1, 1
    why = "ok"
    while index <= number:
        result, msg = c.request_message(
            MSG_ID_AVAILABLE_MODES,
            "AVAILABLE_MODES",
            index,
            cond=_mode_index(index),
        )
        if result != m.MAV_RESULT_ACCEPTED:
            why = f"mode {index}: {result_name(result)}"
            break
        if msg is None:
            why = f"mode {index}: ACCEPTED but no AVAILABLE_MODES"
            break
        modes.append(msg)
        number = int(msg.number_modes)
        index += 1
    ctx.facts["modes"] = (why, modes)
    return why, modes


@rule(
    "modes.available",
    "AVAILABLE_MODES by index (as QGC asks): consistent number_modes, "
    "each index once, unique custom modes, the current mode among them",
    "standard modes protocol; QGC connect step 3 (optional: refused means QGC's own table)",
    timeout_s=40.0,
)
def modes_available(ctx: Context) -> Result:
    why, modes = available_modes(ctx)
    if why != "ok":
        if not modes:
            return na(f"not supported ({why})")
        return fail(why)
    hb = ctx.client.heartbeat()
    bad = []
    if len({x.number_modes for x in modes}) != 1:
        bad.append("number_modes varies")
    customs = [x.custom_mode for x in modes]
    if len(set(customs)) != len(customs):
        bad.append(f"custom modes repeat: {customs}")
    if hb.custom_mode not in customs:
        bad.append(f"the current custom_mode {hb.custom_mode} is not listed")
    names = ", ".join(f"{x.mode_name or 'std ' + str(x.standard_mode)}" for x in modes)
    return fail("; ".join(bad) + f" ({names})") if bad else ok(f"{len(modes)} modes: {names}")


@rule(
    "modes.current",
    "CURRENT_MODE (streamed or requested) has HEARTBEAT's custom_mode",
    "standard modes protocol (CURRENT_MODE on change and at a low rate)",
)
def modes_current(ctx: Context) -> Result:
    c = ctx.client
    result, cur = c.request_message(MSG_ID_CURRENT_MODE, "CURRENT_MODE")
    if cur is None:
        cur = c.recv({"CURRENT_MODE"}, 3.0)
    if cur is None:
        why, _ = available_modes(ctx)
        if why != "ok":
            return na(
                f"no CURRENT_MODE (REQUEST_MESSAGE {result_name(result)}); no standard modes either"
            )
        return fail(f"standard modes served but no CURRENT_MODE ({result_name(result)})")
    hb = c.heartbeat()
    if cur.custom_mode != hb.custom_mode:
        return fail(f"CURRENT_MODE custom_mode {cur.custom_mode}, HEARTBEAT {hb.custom_mode}")
    return ok(f"custom_mode {cur.custom_mode}, standard_mode {cur.standard_mode}")


@rule(
    "modes.set-same",
    "DO_SET_MODE to the mode the vehicle is in: ACCEPTED, unchanged "
    "(with standard modes also DO_SET_STANDARD_MODE of it)",
    "command protocol: a request for what already is must succeed (clients repeat commands)",
)
def modes_set_same(ctx: Context) -> Result:
    c = ctx.client
    hb = c.heartbeat()
    if hb.autopilot == m.MAV_AUTOPILOT_PX4:
        main, sub = decode_px4_custom_mode(hb.custom_mode)
        params = (hb.base_mode | m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
    else:
        params = (hb.base_mode | m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, hb.custom_mode, 0)
    r = c.command(m.MAV_CMD_DO_SET_MODE, *params)
    after = c.heartbeat()
    seen = f"DO_SET_MODE{params}: {result_name(r)}, custom_mode {after.custom_mode}"
    if r != m.MAV_RESULT_ACCEPTED or after.custom_mode != hb.custom_mode:
        return fail(seen)
    why, modes = available_modes(ctx)
    mine = [x for x in modes if x.custom_mode == hb.custom_mode and x.standard_mode]
    if why == "ok" and mine:
        rs = c.command(CMD_DO_SET_STANDARD_MODE, mine[0].standard_mode)
        seen += f"; DO_SET_STANDARD_MODE({mine[0].standard_mode}): {result_name(rs)}"
        if rs != m.MAV_RESULT_ACCEPTED:
            return fail(seen)
    return ok(seen)


@rule(
    "metadata.component",
    "REQUEST_MESSAGE(COMPONENT_METADATA): the message, or a quick refusal",
    "QGC connect step 4: it waits for its timeouts when nothing answers",
)
def metadata_component(ctx: Context) -> Result:
    result, msg = ctx.client.request_message(
        MSG_ID_COMPONENT_METADATA, {"COMPONENT_METADATA", "UNKNOWN_397"}
    )
    if result == m.MAV_RESULT_ACCEPTED and msg is None:
        return fail("ACCEPTED but no COMPONENT_METADATA")
    return ok("sent" if msg is not None else f"refused at once ({result_name(result)})")


@rule(
    "ping",
    "PING (target 0/0) -> PING with our seq and time, addressed to us",
    "ping protocol (MAVSDK measures link latency with it; optional)",
)
def ping(ctx: Context) -> Result:
    c = ctx.client
    c.drain()
    t_us = int(time.time() * 1e6)
    c.send(m.MAVLink_ping_message(t_us, 4242, 0, 0))
    reply = c.recv({"PING"}, 3.0, lambda p: p.seq == 4242)
    if reply is None:
        return na("no answer (PING is optional)")
    if (reply.time_usec, reply.target_system, reply.target_component) != (
        t_us,
        CLIENT_SYSID,
        CLIENT_COMPID,
    ):
        return fail(
            f"answer time {reply.time_usec} (sent {t_us}), addressed to "
            f"{reply.target_system}/{reply.target_component}"
        )
    return ok("answered, addressed to us")


@rule(
    "timesync",
    "TIMESYNC(tc1 0, ts1 ours) -> tc1 != 0 and ts1 ours",
    "timesync protocol (MAVSDK and PX4 estimate clock offsets with it; optional)",
)
def timesync(ctx: Context) -> Result:
    c = ctx.client
    c.drain()
    ts1 = time.monotonic_ns()
    c.send(m.MAVLink_timesync_message(0, ts1))
    reply = c.recv({"TIMESYNC"}, 3.0, lambda t: t.ts1 == ts1)
    if reply is None:
        return na("no answer (TIMESYNC is optional)")
    if reply.tc1 == 0:
        return fail("answer with tc1 = 0")
    return ok(f"answered, tc1 {reply.tc1}")


@rule(
    "qgc.connect",
    "QGroundControl's connect sequence completes every step on the first try",
    "QGC InitialConnectStateMachine: autopilot version, protocol version, standard modes, "
    "component metadata, parameters, mission, fence, rally",
    timeout_s=180.0,
)
def qgc_connect(ctx: Context) -> Result:
    q = QgcConnect(ctx.client)
    steps = q.run()
    ctx.facts["qgc_steps"] = steps
    text = "; ".join(
        f"{s.name}: {s.status}" + (f" x{s.tries}" if s.tries > 1 else "") + f" ({s.detail})"
        for s in steps
    )
    return ok(text) if q.first_try() else fail(text)

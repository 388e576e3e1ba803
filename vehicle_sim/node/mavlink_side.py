"""A vehicle process's MAVLink side: what comes in on its two links and what
goes out on them, as functions on the process (vehicle_sim.node.process).

In: every received message passes the input boundary (an exception while
handling one is counted, logged once per kind and period and reported in a
STATUSTEXT; the vehicle flies on: protocol.faults), then goes to its handler:
commands (vehicle_sim.autopilot.commands decides; exactly one COMMAND_ACK goes
to the sender on the link it came in on), setpoints, manual control,
parameters (vehicle_sim.autopilot.param_server), and the mission protocol and
small services (vehicle_sim.node.mav_services). Messages addressed to another
system or component are dropped and counted.

Out: the streams due at each tick on each link (vehicle_sim.node.links), one
datagram per link, stamped with simulated time; a message due on both links is
built once; the formation telemetry (FORM_AVD, DHAT) beside each 50 Hz sample
on the ground-station link.
"""

from __future__ import annotations

import select
from typing import TYPE_CHECKING, Any

from protocol.mavlink import AUTOPILOT_COMPID, mavlink2
from protocol.named_values import DHAT_NAME, FORM_AVD_NAME
from vehicle_sim.autopilot import commands as mav_commands
from vehicle_sim.autopilot import events, manual, telemetry
from vehicle_sim.autopilot import modes as ap_mod
from vehicle_sim.node import mav_services
from vehicle_sim.node.links import GCS, LinkState

if TYPE_CHECKING:
    from vehicle_sim.node.process import VehicleProcess

m = mavlink2
SIGNING_REPORT_PERIOD_S = 5.0
"""Rejected (unsigned, wrongly signed, replayed) MAVLink is reported in a
STATUSTEXT when the counts grew, at most this often [s of vehicle time]."""


# --- in -------------------------------------------------------------------------
def _for_me(v: VehicleProcess, msg: Any) -> bool:
    ts = getattr(msg, "target_system", 0)
    tc = getattr(msg, "target_component", 0)
    return ts in (0, v.vid) and tc in (0, AUTOPILOT_COMPID)


def handle_mavlink(v: VehicleProcess) -> None:
    """Everything that arrived on both links since the last call."""
    if v.mav_poller is None:  # one poll(2) for both sockets: most ticks nothing arrived
        v.mav_poller = select.poll()
        for ls in v.links:
            v.mav_poller.register(ls.link.fileno(), select.POLLIN)
    ready = {fd for fd, _ in v.mav_poller.poll(0)}
    for ls in v.links:
        if ls.link.fileno() not in ready and not ls.link.holds_delayed:
            continue
        for msg, addr in ls.link.receive():
            ls.client_heard = True
            try:
                if not _for_me(v, msg):
                    v.ignored_other_target += 1
                    continue
                _take(v, ls, msg)
            except Exception as exc:  # the boundary: one message, never the vehicle
                _input_fault(v, msg, exc, addr)
    v.services.poll()


def _take(v: VehicleProcess, ls: LinkState, msg: Any) -> None:
    kind = msg.get_type()
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        _command(v, ls, msg, kind)
    elif kind == "SET_POSITION_TARGET_LOCAL_NED":
        _setpoint(v, msg)
    elif kind == "MANUAL_CONTROL":
        _manual(v, msg)
    elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
        _param(v, ls, msg, kind)
    elif kind in mav_services.KINDS:
        v.services.handle(ls.link, ls.index, msg, kind)


def _input_fault(v: VehicleProcess, msg: Any, exc: Exception, addr: tuple[str, int]) -> None:
    """A message whose handling raised: counted, logged once per kind and
    period, reported in a STATUSTEXT when logged; the vehicle flies on."""
    kind = msg.get_type()
    sender = f"{msg.get_srcSystem()}/{msg.get_srcComponent()} at {addr[0]}:{addr[1]}"
    if v.faults.failed(kind, exc, sender):
        text = f"Input dropped: {kind} ({type(exc).__name__})"
        announce(v, events.Event(events.Severity.WARNING, text[: events.STATUSTEXT_MAX]))


def _command(v: VehicleProcess, ls: LinkState, msg: Any, kind: str) -> None:
    """One command: execute it (or recognise a retry), then exactly one
    COMMAND_ACK to its sender, then what it asked to be sent."""
    c = (
        mav_commands.from_command_long(msg)
        if kind == "COMMAND_LONG"
        else mav_commands.from_command_int(msg)
    )
    sender = (msg.get_srcSystem(), msg.get_srcComponent())
    now = v.clock()  # retries are a wall-clock matter, whatever the sim clock does
    result = ls.retries.lookup(sender, c, now)
    out = None
    if result is None:
        body = v.state.vehicle.body
        before = v.ap
        out = mav_commands.execute(c, _command_view(v))
        v.ap, result = out.ap, out.result
        ls.retries.store(sender, c, result, now)
        if out.interval is not None:
            ls.set_interval(*out.interval)
        if out.send_once is not None:
            ls.pending_once.add(out.send_once)
            v.services.modes_index[ls.index] = out.modes_index
        if v.ap.mode != before.mode:
            v.services.intended = v.ap.mode
        v.services.after_change()
    ls.link.send(m.MAVLink_command_ack_message(c.command, result, 0, 0, *sender))
    if out is not None:
        landed = body.landed
        for ev in (*out.events, *events.transition(before, v.ap, landed, landed, True)):
            announce(v, ev)


def _command_view(v: VehicleProcess) -> mav_commands.VehicleView:
    fl = v.fleet_link
    return mav_commands.VehicleView(
        v.ap,
        v.state.vehicle.body,
        v.t_s,
        v.tunables().autopilot,
        fl is not None and fl.inbox.ready(),
        v.home,
        telemetry.MESSAGE_IDS,
    )


def _param(v: VehicleProcess, ls: LinkState, msg: Any, kind: str) -> None:
    fl = v.fleet_link
    refused = v.param_server.handle(
        msg, kind, fl.inbox.scenario if fl is not None else None, ls.link.send
    )
    if refused is not None:
        v.faults.refuse(kind, refused, f"{msg.get_srcSystem()}/{msg.get_srcComponent()}")


def _manual(v: VehicleProcess, msg: Any) -> None:
    """MANUAL_CONTROL: the sticks Position mode flies (vehicle_sim.autopilot.manual)."""
    sticks, why = manual.decode(msg, v.vid, v.t_s)
    if sticks is not None:
        v.ap = v.ap._replace(sticks=sticks)
    elif why is None:
        v.ignored_other_target += 1
    else:
        v.faults.refuse("MANUAL_CONTROL", why, f"{msg.get_srcSystem()}/{msg.get_srcComponent()}")


def _setpoint(v: VehicleProcess, msg: Any) -> None:
    sp, why = mav_commands.decode_setpoint(msg, v.t_s)
    if sp is not None:
        v.ap = ap_mod.offboard_setpoint(v.ap, sp)
        return
    v.dropped_setpoints += 1
    frame = msg.coordinate_frame
    if why is not None and frame not in v.warned_frames and len(v.warned_frames) < 8:
        v.warned_frames.add(frame)  # one STATUSTEXT per unsupported frame
        announce(v, events.rejection("Setpoint", why))


# --- out ------------------------------------------------------------------------
def announce(v: VehicleProcess, ev: events.Event) -> None:
    """A STATUSTEXT on both links."""
    msg = telemetry.statustext(ev)
    for ls in v.links:
        ls.link.send(msg)


def signing_rejections(v: VehicleProcess) -> dict[str, int]:
    """MAVLink refused for signing on both links, by kind (empty without a key)."""
    total: dict[str, int] = {}
    for ls in v.links:
        for kind, n in ls.link.signing_rejections().items():
            total[kind] = total.get(kind, 0) + n
    return total


def report_rejections(v: VehicleProcess) -> None:
    """A WARNING STATUSTEXT with the totals when more MAVLink was refused
    since the last report, at most every SIGNING_REPORT_PERIOD_S."""
    counts = signing_rejections(v)
    total = sum(counts.values())
    if total <= v.rejections_reported[0]:
        return
    if v.t_s - v.rejections_reported[1] < SIGNING_REPORT_PERIOD_S:
        return
    v.rejections_reported = (total, v.t_s)
    text = (
        f"Rejected {counts['unsigned']} unsigned, {counts['bad_signature']} bad sig, "
        f"{counts['replay']} replayed"
    )
    announce(v, events.Event(events.Severity.WARNING, text[: events.STATUSTEXT_MAX]))


def send_telemetry(v: VehicleProcess) -> None:
    """The messages due at this tick on each link (stamped with the simulated
    time t_s), in one datagram per link; a message due on both links is
    built once."""
    body = v.state.vehicle.body
    bp = v.tunables().battery
    built: dict[str, Any] = {}
    for ls in v.links:
        due = ls.due(v.tick, v.phase)
        if not ls.client_heard:
            due = [n for n in due if n == "HEARTBEAT"]
        due += sorted(ls.pending_once - set(due))
        ls.pending_once.clear()
        batch = []
        for name in due:
            if name in telemetry.SERVICE_MESSAGES:
                batch.extend(v.services.build(name, ls.index))
                continue
            if name not in built:
                built[name] = telemetry.build(name, v.ap, body, v.ctx, v.t_s, v.battery, bp)
            if built[name] is not None:
                batch.append(built[name])
        gcs_every = ls.every.get("LOCAL_POSITION_NED", 2) if ls.index == GCS else 0
        if gcs_every and v.tick % gcs_every == 0:  # formation telemetry, beside each sample
            batch += _formation_telemetry(v)
        if batch:
            ls.link.send_batch(batch)


def _formation_telemetry(v: VehicleProcess) -> list[Any]:
    t_ms = round(v.t_s * 1000.0)
    dh = v.state.vehicle.position.dist_hat_mps2
    out = []
    if v.flags_since_sample:  # a sample without FORM_AVD has no flag set
        out.append(
            m.MAVLink_named_value_int_message(
                t_ms, FORM_AVD_NAME.encode(), int(v.flags_since_sample)
            )
        )
    out.append(m.MAVLink_debug_vect_message(DHAT_NAME.encode(), t_ms * 1000, *dh))
    v.flags_since_sample = 0
    return out

"""The vehicle process's mission protocol and small services, between the links and the
pure modules: vehicle_sim.autopilot.mission_protocol (upload, download, clear of the
mission, fence and rally plans), vehicle_sim.autopilot.mission (the plan flown),
vehicle_sim.autopilot.services (PROTOCOL_VERSION, AVAILABLE_MODES, CURRENT_MODE, PING,
TIMESYNC, MISSION_CURRENT).

Replies go on the link the request came in on; MISSION_ITEM_REACHED, and MISSION_CURRENT
and CURRENT_MODE when what they say changes, go on both links at the next telemetry
send (besides their streams: MISSION_CURRENT 1 Hz, CURRENT_MODE 0.5 Hz). Transfers run
on the process's wall clock (`clock`), like command retries.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from protocol.mavlink import mavlink2
from vehicle_sim.autopilot import geofence, mission, mission_protocol, services
from vehicle_sim.autopilot import modes as ap_mod
from vehicle_sim.autopilot.events import Event, Severity, rejection
from vehicle_sim.autopilot.mission_items import FENCE, MISSION, RALLY, Item
from vehicle_sim.autopilot.modes import Mode

if TYPE_CHECKING:
    from vehicle_sim.node.mav_link import UdpMavLink
    from vehicle_sim.node.process import VehicleProcess

m = mavlink2

KINDS = mission_protocol.MESSAGES | {"PING", "TIMESYNC", "MISSION_SET_CURRENT"}
"""The received messages `handle` takes."""


class MavServices:
    def __init__(self, proc: VehicleProcess) -> None:
        self.proc = proc
        self.missions = mission_protocol.MissionServer()
        self.missions.fence_refusal = self._fence_refusal
        self.intended = Mode.HOLD
        """The mode last commanded (CURRENT_MODE.intended_custom_mode)."""
        self.modes_index = [0, 0]
        """Per link: the AVAILABLE_MODES index asked by the last REQUEST_MESSAGE."""
        self._said: tuple[object, ...] | None = None
        self._mode: Mode | None = None

    # --- in ---------------------------------------------------------------------
    def handle(self, link: UdpMavLink, index: int, msg: Any, kind: str) -> None:
        p = self.proc
        if kind in mission_protocol.MESSAGES:
            for out in self.missions.handle(msg, index, p.clock()):
                p.links[out.link].link.send(out.msg)
            self._apply()
        elif kind == "PING":
            reply = services.ping_reply(msg, (p.vid, 1))
            if reply is not None:
                link.send(reply)
        elif kind == "TIMESYNC":
            now_ns = round((p.ctx.t_boot_ms + p.t_s * 1000.0) * 1e6)
            reply = services.timesync_reply(msg, now_ns)
            if reply is not None:
                link.send(reply)
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(int(msg.seq))

    def _fence_refusal(self, items: tuple[Item, ...]) -> str | None:
        """PX4's rules for a new fence: home inside it, and a flying vehicle too."""
        p = self.proc
        fence = geofence.fence_from_items(items, p.home)
        home = p.ap.home_enu_m
        if not geofence.inside_fence(fence, home[0], home[1]):
            return "home outside"
        body = p.state.vehicle.body
        x, y, _ = body.pos_enu_m
        if p.ap.armed and not body.landed and not geofence.inside_fence(fence, x, y):
            return "vehicle outside"
        return None

    def _set_current(self, seq: int) -> None:
        p = self.proc
        if not 0 <= seq < len(p.ap.plan):
            p.announce(rejection("Set current", f"item {seq} not in mission"))
            return
        p.ap = p.ap._replace(mission=mission.set_current(p.ap.plan, p.ap.mission, seq, False))
        self._said = None  # MISSION_CURRENT at once, even if nothing changed (devguide)
        self.after_change()

    def poll(self) -> None:
        """Re-requests and cancellations of a timed-out upload."""
        for out in self.missions.poll(self.proc.clock()):
            self.proc.links[out.link].link.send(out.msg)
        self._apply()

    def _apply(self) -> None:
        """Fly what was uploaded or cleared; tell the operator what went wrong."""
        p = self.proc
        changes = self.missions.take_changes()
        body = p.state.vehicle.body
        if MISSION in changes:
            plan = mission.flight_plan(self.missions.plans[MISSION], p.home, p.ap.home_enu_m)
            p.ap = ap_mod.set_plan(p.ap, body, plan)
        if RALLY in changes:
            rally = mission.flight_plan(self.missions.plans[RALLY], p.home, p.ap.home_enu_m)
            p.ap = p.ap._replace(rally_enu_m=tuple(w.pos_enu_m for w in rally if w.pos_enu_m))
        if FENCE in changes:
            fence = geofence.fence_from_items(self.missions.plans[FENCE], p.home)
            p.ap = p.ap._replace(fence=fence)
        for text in self.missions.notices:
            p.announce(Event(Severity.WARNING, text[:50]))
        self.missions.notices.clear()
        if changes:
            self.after_change()

    # --- out --------------------------------------------------------------------
    def after_change(self) -> None:
        """After a tick or a command: MISSION_ITEM_REACHED for the items just completed,
        MISSION_CURRENT and CURRENT_MODE at once when what they say changed."""
        p = self.proc
        ap = p.ap
        if ap.mission.reached:
            for seq in ap.mission.reached:
                msg = m.MAVLink_mission_item_reached_message(seq)
                for ls in p.links:
                    ls.link.send(msg)
            ap = p.ap = ap._replace(mission=ap.mission._replace(reached=()))  # sent once
        self.missions.current_seq = ap.mission.seq
        said = services.mission_current_key(ap, self.missions.ids)
        if said != self._said:
            self._said = said
            for ls in p.links:
                ls.pending_once.add("MISSION_CURRENT")
        if ap.mode != self._mode:
            self._mode = ap.mode
            for ls in p.links:
                ls.pending_once.add("CURRENT_MODE")

    def build(self, name: str, index: int) -> list[Any]:
        """The service messages of telemetry.SERVICE_MESSAGES (AVAILABLE_MODES: several)."""
        ap = self.proc.ap
        if name == "MISSION_CURRENT":
            return [services.mission_current(ap, self.missions.ids)]
        if name == "CURRENT_MODE":
            return [services.current_mode(ap, self.intended)]
        if name == "PROTOCOL_VERSION":
            return [services.protocol_version()]
        if name == "AVAILABLE_MODES":
            return services.available_modes(self.modes_index[index])
        return []

"""`swarm-sitl vehicle --id I`: one simulated quadrotor as its own OS process.

The shell around the pure core. It holds:
- two MAVLink 2 UDP links, as a PX4 SITL has: the API link where MAVSDK
  connects and the ground-station link (ports in protocol.ports);
- the autopilot mode logic, the tracker and the physics (`vehicle_tick`, the
  same code the in-process runner steps);
- a zenoh client session (`FleetLink`) for the formation.

Two clocks drive the same `step()` (their loops are vehicle_sim.node.clocks):
- real time: ticks follow the wall clock, scaled by `speed`, and the loop
  catches up in simulated time when the OS wakes it late instead of dropping
  steps;
- lockstep: the ground station's ClockTick k starts tick k (stepped on
  zenoh's thread as it arrives), and the vehicle's state of tick k + 1
  reports it done.

Telemetry is stamped with simulated time and sent on tick boundaries, so a
lockstep run is deterministic whatever order datagrams arrive in.

The MAVLink surface, by role: vehicle_sim.autopilot.commands decides every command
(COMMAND_LONG and COMMAND_INT; this shell sends its one COMMAND_ACK to the
sender and applies interval changes per link), vehicle_sim.autopilot.telemetry builds
every message, vehicle_sim.autopilot.events words the STATUSTEXTs (found by comparing
the autopilot state before and after a command or a tick, sent on both
links), vehicle_sim.core.battery drains with the rotors' thrust each tick, and
vehicle_sim.autopilot.param_server answers the parameter protocol, MANUAL_CONTROL is
decoded by vehicle_sim.autopilot.manual (refused values counted in the input faults).
Messages addressed to another system or component are dropped and counted.
"""

from __future__ import annotations

import collections
import errno
import math
import select
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from protocol import frames, payloads
from protocol.faults import InputFaults
from protocol.impair import Impairment
from protocol.mavlink import (
    AUTOPILOT_COMPID,
    mavlink2,
)
from protocol.named_values import DHAT_NAME, FORM_AVD_NAME
from protocol.ports import PortPlan
from protocol.session import client_config, open_session, use_single_worker_runtime
from vehicle_sim.autopilot import commands as mav_commands
from vehicle_sim.autopilot import events, failsafe, manual, parameters, telemetry
from vehicle_sim.autopilot import modes as ap_mod
from vehicle_sim.autopilot.modes import AutopilotParams
from vehicle_sim.autopilot.param_server import ParamServer
from vehicle_sim.core import battery
from vehicle_sim.core.dynamics import landed_state
from vehicle_sim.core.params import AirframeParams, VehicleParams
from vehicle_sim.core.vehicle import initial_vehicle_state
from vehicle_sim.formation.law import AgentState, LeaderState
from vehicle_sim.formation.safety import SafetyParams
from vehicle_sim.node import mav_services
from vehicle_sim.node.clocks import ClockLoops
from vehicle_sim.node.fleet_link import FleetLink
from vehicle_sim.node.mav_link import UdpMavLink
from vehicle_sim.onboard import (
    FormationInputs,
    OnboardConfig,
    OnboardState,
    form_avd,
    onboard_config,
    vehicle_tick,
)

m = mavlink2

BATTERY_CHECK_TICKS = 100
"""How often (ticks) the battery's charge level is compared for a warning."""
SIGNING_REPORT_PERIOD_S = 5.0
"""Rejected (unsigned, wrongly signed, replayed) MAVLink is reported in a
STATUSTEXT when the counts grew, at most this often [s of vehicle time]."""
ROUTER_WAIT_S = 60.0  # a vehicle may start before the ground station's router  # lockstep: longest wait for a neighbour's state of this tick


@dataclass
class VehicleProcess(ClockLoops):
    vid: int
    plan: PortPlan
    home: frames.Home = field(default_factory=frames.Home)
    start_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    params: VehicleParams = field(default_factory=VehicleParams)
    ap_params: AutopilotParams = field(default_factory=AutopilotParams)
    fleet: str | None = None
    """zenoh fleet name; None flies alone without a formation link."""
    clock: Callable[[], float] = time.monotonic
    lockstep: bool = False
    """Driven by the ground station's ClockTick (run_lockstep) rather than the
    wall clock: decides what the fleet link subscribes to."""
    should_stop: Callable[[], bool] = lambda: False
    """Checked while waiting for the router, so a stop request is never stuck."""
    signing_key: bytes | None = None
    """MAVLink 2 signing (protocol.signing): both links sign what they send
    (link ids 0 and 1) and take in only fresh messages signed with this key."""
    api_accepts_unsigned: bool = False
    """With a key: the API link takes unsigned messages too (for MAVSDK; the
    command line allows it on a loopback-bound link only)."""
    safety: bool | None = None
    """The safety filter: on or off whatever the ground station says; None: as
    its ScenarioConfig says."""
    impairment: Impairment | None = None
    """Loss and delay of what this vehicle receives (protocol.impair), applied
    independently to the zenoh mailbox and each MAVLink link (random streams
    3 seed, 3 seed + 1, 3 seed + 2: vehicles seeded S + id share none); None:
    clean links."""
    # real-time failsafes (vehicle_sim.autopilot.failsafe): vehicle times [s]
    leader_watch: failsafe.LeaderWatch = field(default_factory=failsafe.LeaderWatch, init=False)
    last_leader_arrival_s: float = field(default=-math.inf, init=False)
    formation_since_s: float = field(default=-math.inf, init=False)
    last_leader_mission_t_s: float = field(default=-math.inf, init=False)

    def __post_init__(self) -> None:
        body = landed_state(self.start_enu_m)
        vs = initial_vehicle_state(body, self.params)
        self.state = OnboardState(vs, AgentState(body.pos_enu_m, (0.0, 0.0, 0.0)))
        self.ap = ap_mod.initial_autopilot(body)
        self.battery = battery.initial_battery(battery.BatteryParams())  # full; cells as default
        self.battery_level = "ok"
        self.tick = 0
        self.faults = InputFaults(f"vehicle {self.vid}", _print, self.clock)
        """MAVLink and zenoh input dropped at this vehicle's boundaries."""
        self.impairments = [
            self._impairment(0) if self.fleet is not None else None,
            self._impairment(1),
            self._impairment(2),
        ]
        """zenoh, API link, ground-station link (None where clean or absent)."""
        self.links = [
            UdpMavLink.open(
                local,
                remote,
                self.vid,
                AUTOPILOT_COMPID,
                signing_key=self.signing_key,
                link_id=index,
                impairment=self.impairments[1 + index],
                accept_unsigned=self.api_accepts_unsigned and index == 0,
            )
            for index, (local, remote) in enumerate(
                (
                    (self.plan.vehicle_api_local(self.vid), self.plan.vehicle_api_remote(self.vid)),
                    (self.plan.vehicle_gcs_local(self.vid), self.plan.vehicle_gcs_remote(self.vid)),
                )
            )
        ]
        self._mav_poller = select.poll()
        for link in self.links:
            self._mav_poller.register(link.fileno(), select.POLLIN)
        self._rejections_reported = 0
        self._rejections_report_t_s = -math.inf
        self.defaults_s = (telemetry.DEFAULT_INTERVALS_S, telemetry.GCS_LINK_INTERVALS_S)
        """Per link (API, ground station): default message intervals."""
        self.every = [{n: self._ticks(s) for n, s in d.items()} for d in self.defaults_s]
        """Per link: message name -> period in ticks (0 = off), SET_MESSAGE_INTERVAL."""
        self.pending_once: list[set[str]] = [set(), set()]
        self.client_heard = [False, True]
        """Per link: streams beyond the heartbeat go out. The API link starts
        streaming when a client is first heard on it (every GCS, MAVSDK and
        MAVProxy sends a heartbeat as soon as it sees ours); until then it
        sends the 1 Hz HEARTBEAT only, so a fleet nobody watches through its
        API ports spends nothing there. The ground-station link always streams."""
        self.ctx = telemetry.TelemetryContext(self.home, 0, telemetry.UID_BASE | self.vid)
        self.ignored_other_target = 0
        self.retries = [mav_commands.RetryCache(), mav_commands.RetryCache()]
        """Per link: the last command of each sender, for retries (confirmation > 0)."""
        self.dropped_setpoints = 0
        self._warned_frames: set[int] = set()
        self.param_server = ParamServer(self.params, self.ap_params)
        self.services = mav_services.MavServices(self)
        """The mission protocol and the small services (vehicle_sim.node.mav_services)."""
        self._due_tables: list[list[list[str]] | None] = [None, None]
        """Per link: the streams due at each tick of one common period of the
        link's streams (see _due); None: rebuilt at the next tick; []: no table
        (periods whose common span is too long)."""
        self._in_nbrs: tuple[object, list[tuple[int, float]]] = (None, [])
        """(scenario, its topology's in-neighbours of this vehicle)."""
        self._others: tuple[
            object, list[tuple[float, float, float]], list[tuple[float, float, float]]
        ] = (None, [], [])
        """(proximity message, the other vehicles' positions in it)."""
        self._config_key: tuple[object, ...] | None = None
        self._config_cache: OnboardConfig | None = None
        self.mission_offset_s: float | None = None
        self.leader_latency_ms: collections.deque[float] = collections.deque(maxlen=20000)
        self.max_lag_s = 0.0
        self.max_lag_at_s = 0.0
        """Vehicle time of the worst clock lag (real time), for the stop line."""
        self.mission_cpu_start: tuple[float, float] | None = None
        """Real time: (process CPU time, wall clock) at the first mission tick."""
        self.flags_since_sample = 0
        self.session: Any = None
        self.fleet_link: FleetLink | None = None
        if self.fleet is not None:
            self.session = open_session(
                lambda: client_config([self.plan.zenoh_endpoint]),
                retry_for_s=ROUTER_WAIT_S,
                should_stop=self.should_stop,
            )
            self.fleet_link = FleetLink(
                self.session,
                self.fleet,
                self.vid,
                self.faults,
                self.impairments[0],
                lockstep=self.lockstep,
            )

    def _impairment(self, stream: int) -> Impairment | None:
        """Stream 0 (zenoh), 1 (API link), 2 (ground-station link): its own
        random stream and counters."""
        imp = self.impairment
        if imp is None or not imp.active:
            return None
        return replace(imp, seed=3 * imp.seed + stream, dropped=0, passed=0)

    def signing_rejections(self) -> dict[str, int]:
        """MAVLink refused for signing on both links, by kind (empty without a key)."""
        total: dict[str, int] = {}
        for link in self.links:
            for kind, n in link.signing_rejections().items():
                total[kind] = total.get(kind, 0) + n
        return total

    def _report_rejections(self) -> None:
        """A WARNING STATUSTEXT with the totals when more MAVLink was refused
        since the last report, at most every SIGNING_REPORT_PERIOD_S."""
        counts = self.signing_rejections()
        total = sum(counts.values())
        if total <= self._rejections_reported:
            return
        if self.t_s - self._rejections_report_t_s < SIGNING_REPORT_PERIOD_S:
            return
        self._rejections_reported, self._rejections_report_t_s = total, self.t_s
        text = (
            f"Rejected {counts['unsigned']} unsigned, {counts['bad_signature']} bad sig, "
            f"{counts['replay']} replayed"
        )
        self.announce(events.Event(events.Severity.WARNING, text[: events.STATUSTEXT_MAX]))

    def _phase(self, period_ticks: int) -> int:
        """Where in its period this vehicle does periodic work of a period above
        5 ticks (streams below 20 Hz, the 1 Hz checks and reports): spread by
        vehicle id, so a fleet whose clocks run together does not do it all in
        one tick (24 vehicles' once-a-second work at once stalled every clock).
        The 50 Hz samples the ground station records stay on the common grid,
        and the phase is even, so a slow message shares its tick (and its time
        stamp) with a 50 Hz sample, as GPS_RAW_INT with GLOBAL_POSITION_INT."""
        return 0 if period_ticks <= 5 else 2 * (self.vid * 37 % (period_ticks // 2))

    def _due(self, index: int) -> list[str]:
        """The streams due on link `index` at this tick, in stream order, from
        the link's table (telemetry.due_table), rebuilt when a rate changes,
        instead of testing every stream of both links at every tick."""
        every = self.every[index]
        table = self._due_tables[index]
        if table is None:  # [] keeps a declined table from being retried each tick
            table = self._due_tables[index] = telemetry.due_table(every, self._phase) or []
        if not table:  # an unusual set of periods: stream by stream
            return telemetry.due_streams(every, self._phase, self.tick)
        return list(table[self.tick % len(table)])

    def _ticks(self, interval_s: float) -> int:
        """Period in ticks; 0 (not streamed) for an interval of 0 or less."""
        if interval_s <= 0.0:
            return 0
        return max(1, round(interval_s / self.params.rates.control_dt_s))

    @property
    def t_s(self) -> float:
        return self.tick * self.params.rates.control_dt_s

    # --- MAVLink in -------------------------------------------------------
    def _for_me(self, msg: Any) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.vid) and tc in (0, AUTOPILOT_COMPID)

    def handle_mavlink(self) -> None:
        # one poll(2) for both sockets: most ticks nothing arrived on either
        ready = {fd for fd, _ in self._mav_poller.poll(0)}
        for index, link in enumerate(self.links):
            if link.fileno() not in ready and not link.holds_delayed:
                continue
            for msg, addr in link.receive():
                self.client_heard[index] = True
                try:
                    if not self._for_me(msg):
                        self.ignored_other_target += 1
                        continue
                    self._take_mavlink(link, index, msg)
                except Exception as exc:  # the boundary: one message, never the vehicle
                    self._input_fault(msg, exc, addr)
        self.services.poll()

    def _take_mavlink(self, link: UdpMavLink, index: int, msg: Any) -> None:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(link, index, msg, kind)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(msg)
        elif kind == "MANUAL_CONTROL":
            self._manual(msg)
        elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self._param(link, msg, kind)
        elif kind in mav_services.KINDS:
            self.services.handle(link, index, msg, kind)

    def _input_fault(self, msg: Any, exc: Exception, addr: tuple[str, int]) -> None:
        """A message whose handling raised: counted, logged once per kind and
        period, reported in a STATUSTEXT when logged; the vehicle flies on."""
        kind = msg.get_type()
        sender = f"{msg.get_srcSystem()}/{msg.get_srcComponent()} at {addr[0]}:{addr[1]}"
        if self.faults.failed(kind, exc, sender):
            text = f"Input dropped: {kind} ({type(exc).__name__})"
            self.announce(events.Event(events.Severity.WARNING, text[: events.STATUSTEXT_MAX]))

    def _formation_ready(self) -> bool:
        fl = self.fleet_link
        return fl is not None and fl.inbox.ready()

    def _command(self, link: UdpMavLink, index: int, msg: Any, kind: str) -> None:
        """One command: execute it (or recognise a retry), then exactly one
        COMMAND_ACK to its sender, then what it asked to be sent."""
        c = (
            mav_commands.from_command_long(msg)
            if kind == "COMMAND_LONG"
            else mav_commands.from_command_int(msg)
        )
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        now = self.clock()  # retries are a wall-clock matter, whatever the sim clock does
        result = self.retries[index].lookup(sender, c, now)
        out = None
        if result is None:
            body = self.state.vehicle.body
            before = self.ap
            out = mav_commands.execute(c, self._command_view())
            self.ap, result = out.ap, out.result
            self.retries[index].store(sender, c, result, now)
            if out.interval is not None:
                self._set_interval(index, *out.interval)
            if out.send_once is not None:
                self.pending_once[index].add(out.send_once)
                self.services.modes_index[index] = out.modes_index
            if self.ap.mode != before.mode:
                self.services.intended = self.ap.mode
            self.services.after_change()
        link.send(m.MAVLink_command_ack_message(c.command, result, 0, 0, *sender))
        if out is not None:
            landed = body.landed
            for ev in (*out.events, *events.transition(before, self.ap, landed, landed, True)):
                self.announce(ev)

    def _command_view(self) -> mav_commands.VehicleView:
        return mav_commands.VehicleView(
            self.ap,
            self.state.vehicle.body,
            self.t_s,
            self.tunables().autopilot,
            self._formation_ready(),
            self.home,
            telemetry.MESSAGE_IDS,
        )

    def _set_interval(self, index: int, name: str, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL on one link (PX4 sets rates per MAVLink instance)."""
        every = self.every[index]
        self._due_tables[index] = None
        if interval_us == 0:
            every[name] = self._ticks(self.defaults_s[index][name])
        elif interval_us < 0:
            every[name] = 0  # disabled
        else:
            every[name] = self._ticks(interval_us * 1e-6)

    def announce(self, ev: events.Event) -> None:
        """A STATUSTEXT on both links."""
        msg = telemetry.statustext(ev)
        for link in self.links:
            link.send(msg)

    # --- parameters (devguide parameter protocol: vehicle_sim.autopilot.param_server) ----
    def tunables(self) -> parameters.Tunables:
        """Scenario (or default) values with this vehicle's parameter sets on top."""
        fl = self.fleet_link
        return self.param_server.tunables(fl.inbox.scenario if fl is not None else None)

    def _param(self, link: UdpMavLink, msg: Any, kind: str) -> None:
        fl = self.fleet_link
        refused = self.param_server.handle(
            msg, kind, fl.inbox.scenario if fl is not None else None, link.send
        )
        if refused is not None:
            self.faults.refuse(kind, refused, f"{msg.get_srcSystem()}/{msg.get_srcComponent()}")

    def _manual(self, msg: Any) -> None:
        """MANUAL_CONTROL: the sticks Position mode flies (vehicle_sim.autopilot.manual)."""
        sticks, why = manual.decode(msg, self.vid, self.t_s)
        if sticks is not None:
            self.ap = self.ap._replace(sticks=sticks)
        elif why is None:
            self.ignored_other_target += 1
        else:
            sender = f"{msg.get_srcSystem()}/{msg.get_srcComponent()}"
            self.faults.refuse("MANUAL_CONTROL", why, sender)

    def _setpoint(self, msg: Any) -> None:
        sp, why = mav_commands.decode_setpoint(msg, self.t_s)
        if sp is not None:
            self.ap = ap_mod.offboard_setpoint(self.ap, sp)
            return
        self.dropped_setpoints += 1
        frame = msg.coordinate_frame
        if why is not None and frame not in self._warned_frames and len(self._warned_frames) < 8:
            self._warned_frames.add(frame)  # one STATUSTEXT per unsupported frame
            self.announce(events.rejection("Setpoint", why))

    # --- one tick --------------------------------------------------------------
    def _inputs(
        self,
        leader: LeaderState | None,
        others: list[tuple[float, float, float]],
        neighbour_agents: dict[int, AgentState],
        others_vel: list[tuple[float, float, float]] | None = None,
    ) -> FormationInputs | None:
        """`others`: the other vehicles' positions, in vehicle id order (and
        `others_vel` their velocities, for the safety filter)."""
        fl = self.fleet_link
        if fl is None or fl.inbox.scenario is None:
            return None
        scn = fl.inbox.scenario
        offsets = scn.schedule.offsets_at(self.world_t_s)
        i = self.vid - 1
        if self._in_nbrs[0] is not scn:  # the topology's row, once per scenario
            self._in_nbrs = (scn, scn.topology.in_neighbours(i))
        neighbours = [
            (w, neighbour_agents[j + 1], offsets[j])
            for j, w in self._in_nbrs[1]
            if j + 1 in neighbour_agents
        ]
        # cut off from the leader by lost neighbours: follow the leader state itself
        a_i0 = failsafe.leader_weight(
            scn.topology.leader_weights[i], len(neighbours), leader is not None
        )
        return FormationInputs(offsets[i], leader, a_i0, neighbours, others, others_vel or ())

    def _config(self) -> OnboardConfig:
        """The core's configuration, rebuilt only when the scenario, the method or
        a parameter changed (it is read every tick)."""
        fl = self.fleet_link
        tun = self.tunables()  # refreshes the parameter version
        safety = self.safety if self.safety is not None else fl is None or fl.inbox.safety
        key: tuple[object, ...] = (
            self.param_server.version,
            fl.inbox.method if fl is not None else None,
            safety,
        )
        if self._config_key != key:
            if fl is not None and fl.inbox.scenario is not None:
                cfg = onboard_config(fl.inbox.scenario, fl.inbox.method, safety)
                if self.param_server.sets:
                    cfg = OnboardConfig(
                        tun.vehicle, tun.formation, cfg.method, cfg.disturbance, cfg.safety
                    )
            else:
                cfg = OnboardConfig(
                    tun.vehicle, tun.formation, "proposed", safety=SafetyParams(enabled=safety)
                )
            self._config_cache, self._config_key = cfg, key
        assert self._config_cache is not None
        return self._config_cache

    @property
    def world_t_s(self) -> float:
        """Mission time: the vehicle's own time in lockstep, estimated in real time."""
        return self.t_s + (self.mission_offset_s or 0.0)

    def step(self, inputs: FormationInputs | None) -> None:
        """One control tick from t_s to t_s + dt."""
        fl = self.fleet_link
        obstacles = fl.inbox.obstacles() if fl is not None else ()
        ap_before, landed_before = self.ap, self.state.vehicle.body.landed
        self.state, self.ap, info = vehicle_tick(
            self.state,
            self.ap,
            self.t_s,
            inputs,
            obstacles,
            self._config(),
            self.tunables().autopilot,
            world_t_s=self.world_t_s,
        )
        self.flags_since_sample |= form_avd(info)
        body = self.state.vehicle.body
        if self.ap.mission is not ap_before.mission or self.ap.mode != ap_before.mode:
            self.services.after_change()
        if events.changed(ap_before, self.ap, landed_before, body.landed):
            for ev in events.transition(ap_before, self.ap, landed_before, body.landed, False):
                self.announce(ev)
        bp = self.tunables().battery
        self.battery = battery.step(
            self.battery, body.rotor_radps, self.params.rates.control_dt_s, self._air(), bp
        )
        self.tick += 1
        if self.tick % BATTERY_CHECK_TICKS == self._phase(BATTERY_CHECK_TICKS):
            if self.signing_key is not None:
                self._report_rejections()
            level = battery.charge_level(self.battery, bp)
            warning = events.battery_event(self.battery_level, level)
            self.battery_level = level
            if warning is not None:
                self.announce(warning)

    def _air(self) -> AirframeParams:
        return self._config().vehicle.airframe

    def send_telemetry(self) -> None:
        """The messages due at this tick on each link (stamped with the simulated
        time t_s), in one datagram per link; a message due on both links is
        built once."""
        body = self.state.vehicle.body
        bp = self.tunables().battery
        built: dict[str, Any] = {}
        for index, link in enumerate(self.links):
            every, once = self.every[index], self.pending_once[index]
            due = self._due(index)
            if not self.client_heard[index]:
                due = [n for n in due if n == "HEARTBEAT"]
            due += sorted(once - set(due))
            once.clear()
            batch = []
            for name in due:
                if name in telemetry.SERVICE_MESSAGES:
                    batch.extend(self.services.build(name, index))
                    continue
                if name not in built:
                    built[name] = telemetry.build(
                        name, self.ap, body, self.ctx, self.t_s, self.battery, bp
                    )
                if built[name] is not None:
                    batch.append(built[name])
            gcs_every = every.get("LOCAL_POSITION_NED", 2) if index == 1 else 0
            if gcs_every and self.tick % gcs_every == 0:  # formation telemetry, beside each sample
                t_ms = round(self.t_s * 1000.0)
                dh = self.state.vehicle.position.dist_hat_mps2
                if self.flags_since_sample:  # a sample without FORM_AVD has no flag set
                    batch.append(
                        m.MAVLink_named_value_int_message(
                            t_ms, FORM_AVD_NAME.encode(), int(self.flags_since_sample)
                        )
                    )
                batch.append(m.MAVLink_debug_vect_message(DHAT_NAME.encode(), t_ms * 1000, *dh))
                self.flags_since_sample = 0
            if batch:
                link.send_batch(batch)

    def publish_state(self) -> None:
        fl = self.fleet_link
        if fl is None:
            return
        b, a = self.state.vehicle.body, self.state.agent
        fl.publish_state(
            payloads.VehicleState(
                vid=self.vid,
                t_s=self.world_t_s,
                tick=self.tick,
                agent_pos_enu_m=a.pos_enu_m,
                agent_vel_enu_mps=a.vel_enu_mps,
                pos_enu_m=b.pos_enu_m,
                vel_enu_mps=b.vel_enu_mps,
                q_wxyz=b.q_wxyz,
                armed=self.ap.armed,
                landed=b.landed,
                mode=self.ap.mode.value,
            )
        )

    # --- clocks ------------------------------------------------------------------
    def _fds(self) -> list[int]:
        fl = self.fleet_link
        return [link.fileno() for link in self.links] + (fl.fds() if fl is not None else [])

    def close(self) -> None:
        for link in self.links:
            link.close()
        if self.fleet_link is not None:
            self.fleet_link.close()
        if self.session is not None:
            self.session.close()


def run_vehicle_cli(
    vid: int,
    plan: PortPlan,
    fleet: str | None,
    clock_mode: str,
    speed: float,
    home: frames.Home,
    start_enu_m: tuple[float, float, float],
    signing_key: bytes | None = None,
    impairment: Impairment | None = None,
    api_accepts_unsigned: bool = False,
    safety: bool | None = None,
) -> int:
    """Run one vehicle until SIGTERM/SIGINT. A port already in use raises the
    OSError (the command line names the port and its holder)."""
    stop = {"flag": False}

    def on_signal(signum: int, frame: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    # a vehicle's zenoh traffic is light: one worker thread, not seven (a
    # fleet of processes on two cores holds real time this way)
    use_single_worker_runtime()
    try:
        proc = VehicleProcess(
            vid,
            plan,
            home,
            start_enu_m,
            fleet=fleet,
            lockstep=clock_mode == "lockstep",
            should_stop=lambda: stop["flag"],
            signing_key=signing_key,
            impairment=impairment,
            api_accepts_unsigned=api_accepts_unsigned,
            safety=safety,
        )
    except Exception as exc:  # zenoh refused, or stopped while waiting for the router
        if stop["flag"]:
            return 0
        if isinstance(exc, OSError) and exc.errno == errno.EADDRINUSE:
            raise
        print(f"vehicle {vid}: cannot start: {exc}", flush=True)
        return 1
    api_host, api = plan.vehicle_api_remote(vid)
    gcs_host, gcs_port = plan.vehicle_gcs_remote(vid)
    print(  # where each link sends: --api-host and --gcs-host, not --host
        f"vehicle {vid}: MAVLink 2 API link -> udp {api_host}:{api} (MAVSDK: {plan.mavsdk_url(vid)}), "
        f"ground-station link -> udp {gcs_host}:{gcs_port}"
        + (f", zenoh {plan.zenoh_endpoint} fleet {fleet!r} ({clock_mode})" if fleet else ""),
        flush=True,
    )
    if signing_key is not None and api_accepts_unsigned:
        print(
            f"vehicle {vid}: MAVLink 2 signing required on the ground-station link; the API "
            f"link (loopback) also takes unsigned messages (--api-unsigned-loopback)",
            flush=True,
        )
    elif signing_key is not None:
        print(f"vehicle {vid}: MAVLink 2 signing required on both links", flush=True)
    if impairment is not None and impairment.active:
        print(
            f"vehicle {vid}: impaired reception (zenoh and both links): loss {impairment.loss:.0%}, "
            f"delay {impairment.delay_s * 1000.0:g} ms, seed {impairment.seed}",
            flush=True,
        )
    try:
        if clock_mode == "lockstep":
            proc.run_lockstep(lambda: stop["flag"])
        else:
            proc.run_realtime(speed, lambda: stop["flag"])
    finally:
        proc.close()
        rejected = dict(proc.fleet_link.inbox.rejected) if proc.fleet_link else {}
        print(
            f"vehicle {vid}: stopped at t = {proc.t_s:.2f} s (worst clock lag "
            f"{proc.max_lag_s * 1000.0:.0f} ms at t = {proc.max_lag_at_s:.2f} s); "
            f"rejected payloads {rejected}; ignored MAVLink for "
            f"other systems {proc.ignored_other_target}; dropped input {proc.faults.as_dict()}"
            + (f"; signing rejections {proc.signing_rejections()}" if signing_key else "")
            + (
                f"; unsigned accepted on the API link {proc.links[0].unsigned_accepted}"
                if signing_key and api_accepts_unsigned
                else ""
            )
            + _impairment_summary(proc.impairments),
            flush=True,
        )
    return 0


def _print(line: str) -> None:
    print(line, flush=True)


def _impairment_summary(impairments: list[Impairment | None]) -> str:
    """The stop line's tail: messages dropped of those received, per input."""
    if all(imp is None for imp in impairments):
        return ""
    parts = [
        f"{name} {imp.dropped}/{imp.dropped + imp.passed}"
        for name, imp in zip(("zenoh", "api", "gcs"), impairments, strict=True)
        if imp is not None
    ]
    return "; impairment dropped " + ", ".join(parts)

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
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from protocol import frames, payloads
from protocol.faults import InputFaults
from protocol.impair import Impairment
from protocol.mavlink import AUTOPILOT_COMPID
from protocol.ports import PortPlan
from protocol.session import client_config, open_session
from vehicle_sim.autopilot import events, failsafe, parameters, telemetry
from vehicle_sim.autopilot import modes as ap_mod
from vehicle_sim.autopilot.param_server import ParamServer
from vehicle_sim.autopilot.params import AutopilotParams
from vehicle_sim.core import battery
from vehicle_sim.core.barriers import SafetyParams
from vehicle_sim.core.dynamics import landed_state
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.core.vehicle import initial_vehicle_state
from vehicle_sim.formation.law import AgentState, LeaderState
from vehicle_sim.node import mav_services, mavlink_side
from vehicle_sim.node.fleet_link import FleetLink
from vehicle_sim.node.links import API, GCS, LinkState
from vehicle_sim.node.mav_link import UdpMavLink
from vehicle_sim.onboard import (
    FormationInputs,
    OnboardConfig,
    OnboardState,
    onboard_config,
    vehicle_tick,
)
from vehicle_sim.tick_info import form_avd

BATTERY_CHECK_TICKS = 100
"""How often (ticks) the battery's charge level is compared for a warning."""
ROUTER_WAIT_S = 60.0
"""A vehicle may start before the ground station's router: it waits this long."""


def _print(line: str) -> None:
    print(line, flush=True)


@dataclass
class VehicleProcess:
    """One vehicle: its state, its links and what one tick does. The
    constructor does no I/O: `VehicleProcess.open` binds the two UDP links and
    opens the zenoh session; a test may build one around stand-ins."""

    vid: int
    plan: PortPlan
    links: list[LinkState]
    """API link, ground-station link (vehicle_sim.node.links)."""
    fleet_link: FleetLink | None = None
    """The zenoh side; None flies alone without a formation link."""
    session: Any = None
    home: frames.Home = field(default_factory=frames.Home)
    start_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    params: VehicleParams = field(default_factory=VehicleParams)
    ap_params: AutopilotParams = field(default_factory=AutopilotParams)
    clock: Callable[[], float] = time.monotonic
    """Wall clock: command retries, the mission protocol's timeouts, real time."""
    cpu_clock: Callable[[], float] = time.process_time
    sleep: Callable[[float], None] = time.sleep
    signing_key: bytes | None = None
    """MAVLink 2 signing (protocol.signing): both links sign what they send
    (link ids 0 and 1) and take in only fresh messages signed with this key."""
    safety: bool | None = None
    """The safety filter: on or off whatever the ground station says; None: as
    its ScenarioConfig says."""
    impairments: list[Impairment | None] = field(default_factory=lambda: [None, None, None])
    """zenoh, API link, ground-station link (None where clean or absent)."""
    faults: InputFaults = field(
        default_factory=lambda: InputFaults("vehicle", _print, time.monotonic)
    )
    """MAVLink and zenoh input dropped at this vehicle's boundaries."""

    def __post_init__(self) -> None:
        body = landed_state(self.start_enu_m)
        vs = initial_vehicle_state(body, self.params)
        self.state = OnboardState(vs, AgentState(body.pos_enu_m, (0.0, 0.0, 0.0)))
        self.ap = ap_mod.initial_autopilot(body)
        self.battery = battery.initial_battery(battery.BatteryParams())  # full; cells as default
        self.battery_level = "ok"
        self.tick = 0
        self.mav_poller: Any = None
        """select.poll of both links' sockets, made at the first read."""
        self.rejections_reported = (0, -math.inf)
        """(signing rejections reported, vehicle time of the report)."""
        self.ctx = telemetry.TelemetryContext(self.home, 0, telemetry.UID_BASE | self.vid)
        self.ignored_other_target = 0
        self.dropped_setpoints = 0
        self.warned_frames: set[int] = set()
        self.param_server = ParamServer(self.params, self.ap_params)
        self.services = mav_services.MavServices(self)
        """The mission protocol and the small services (vehicle_sim.node.mav_services)."""
        self.in_nbrs_cache: tuple[object, list[tuple[int, float]]] = (None, [])
        """(scenario, its topology's in-neighbours of this vehicle)."""
        self.others_cache: tuple[
            object, list[tuple[float, float, float]], list[tuple[float, float, float]]
        ] = (None, [], [])
        """(proximity message, the other vehicles' positions and velocities in it)."""
        self._config_key: tuple[object, ...] | None = None
        self._config_cache: OnboardConfig | None = None
        self.flags_since_sample = 0
        # real time (vehicle_sim.node.clocks): the mission clock, failsafes, figures
        self.mission_offset_s: float | None = None
        self.leader_watch = failsafe.LeaderWatch()
        self.last_leader_arrival_s = -math.inf
        self.formation_since_s = -math.inf
        self.last_leader_mission_t_s = -math.inf
        self.leader_latency_ms: collections.deque[float] = collections.deque(maxlen=20000)
        self.max_lag_s = 0.0
        self.max_lag_at_s = 0.0
        """Vehicle time of the worst clock lag (real time), for the stop line."""
        self.mission_cpu_start: tuple[float, float] | None = None
        """Real time: (process CPU time, wall clock) at the first mission tick."""

    @classmethod
    def open(
        cls,
        vid: int,
        plan: PortPlan,
        fleet: str | None = None,
        lockstep: bool = False,
        should_stop: Callable[[], bool] = lambda: False,
        signing_key: bytes | None = None,
        api_accepts_unsigned: bool = False,
        impairment: Impairment | None = None,
        **kwargs: Any,
    ) -> VehicleProcess:
        """A vehicle with both MAVLink links bound and, with a `fleet`, its zenoh
        session open (retried while the router is not up, until
        `should_stop()`). `lockstep`: the fleet link takes the ground station's
        clock ticks instead of the real-time feeds. `api_accepts_unsigned`:
        with a key, the API link takes unsigned messages too (for MAVSDK; the
        command line allows it on a loopback-bound link only). `impairment`:
        loss and delay of what this vehicle receives (protocol.impair), applied
        independently to the zenoh mailbox and each MAVLink link (random streams
        3 seed, 3 seed + 1, 3 seed + 2: vehicles seeded S + id share none)."""
        clock = kwargs.get("clock", time.monotonic)
        impairments = [
            _impairment(impairment, 0) if fleet is not None else None,
            _impairment(impairment, 1),
            _impairment(impairment, 2),
        ]
        dt = kwargs.get("params", VehicleParams()).rates.control_dt_s
        ends = (
            (plan.vehicle_api_local(vid), plan.vehicle_api_remote(vid)),
            (plan.vehicle_gcs_local(vid), plan.vehicle_gcs_remote(vid)),
        )
        defaults = (telemetry.DEFAULT_INTERVALS_S, telemetry.GCS_LINK_INTERVALS_S)
        links: list[LinkState] = []
        session = None
        try:
            for index, (local, remote) in enumerate(ends):
                link = UdpMavLink.open(
                    local,
                    remote,
                    vid,
                    AUTOPILOT_COMPID,
                    signing_key=signing_key,
                    link_id=index,
                    impairment=impairments[1 + index],
                    accept_unsigned=api_accepts_unsigned and index == API,
                    clock=clock,
                )
                links.append(LinkState(link, index, defaults[index], dt, index == GCS))
            faults = InputFaults(f"vehicle {vid}", _print, clock)
            fleet_link = None
            if fleet is not None:
                session = open_session(
                    lambda: client_config([plan.zenoh_endpoint]),
                    retry_for_s=ROUTER_WAIT_S,
                    should_stop=should_stop,
                )
                fleet_link = FleetLink(
                    session, fleet, vid, faults, impairments[0], lockstep=lockstep
                )
        except BaseException:
            for ls in links:
                ls.link.close()
            if session is not None:
                session.close()
            raise
        return cls(
            vid,
            plan,
            links,
            fleet_link,
            session,
            signing_key=signing_key,
            impairments=impairments,
            faults=faults,
            **kwargs,
        )

    @property
    def t_s(self) -> float:
        return self.tick * self.params.rates.control_dt_s

    @property
    def world_t_s(self) -> float:
        """Mission time: the vehicle's own time in lockstep, estimated in real time."""
        return self.t_s + (self.mission_offset_s or 0.0)

    def phase(self, period_ticks: int) -> int:
        """Where in its period this vehicle does periodic work of a period above
        5 ticks (streams below 20 Hz, the 1 Hz checks and reports): spread by
        vehicle id, so a fleet whose clocks run together does not do it all in
        one tick (24 vehicles' once-a-second work at once stalled every clock).
        The 50 Hz samples the ground station records stay on the common grid,
        and the phase is even, so a slow message shares its tick (and its time
        stamp) with a 50 Hz sample, as GPS_RAW_INT with GLOBAL_POSITION_INT."""
        return 0 if period_ticks <= 5 else 2 * (self.vid * 37 % (period_ticks // 2))

    def announce(self, ev: Any) -> None:
        """A STATUSTEXT on both links."""
        mavlink_side.announce(self, ev)

    def signing_rejections(self) -> dict[str, int]:
        return mavlink_side.signing_rejections(self)

    # --- parameters (devguide parameter protocol: vehicle_sim.autopilot.param_server) ----
    def tunables(self) -> parameters.Tunables:
        """Scenario (or default) values with this vehicle's parameter sets on top."""
        fl = self.fleet_link
        return self.param_server.tunables(fl.inbox.scenario if fl is not None else None)

    # --- one tick --------------------------------------------------------------
    def inputs(
        self,
        leader: LeaderState | None,
        others: list[tuple[float, float, float]],
        neighbour_agents: dict[int, AgentState],
        others_vel: list[tuple[float, float, float]] | None = None,
        trapped: frozenset[int] = frozenset(),
    ) -> FormationInputs | None:
        """`others`: the other vehicles' positions, in vehicle id order (and
        `others_vel` their velocities, for the safety filter); `trapped`: the
        ids of the vehicles in a concave trap."""
        fl = self.fleet_link
        if fl is None or fl.inbox.scenario is None:
            return None
        scn = fl.inbox.scenario
        offsets = scn.schedule.offsets_at(self.world_t_s)
        i = self.vid - 1
        if self.in_nbrs_cache[0] is not scn:  # the topology's row, once per scenario
            self.in_nbrs_cache = (scn, scn.topology.in_neighbours(i))
        neighbours = [
            (w, neighbour_agents[j + 1], offsets[j])
            for j, w in self.in_nbrs_cache[1]
            if j + 1 in neighbour_agents
        ]
        # cut off from the leader by lost neighbours: follow the leader state itself
        a_i0 = failsafe.leader_weight(
            scn.topology.leader_weights[i], len(neighbours), leader is not None
        )
        held = (
            [j + 1 in trapped for j, _ in self.in_nbrs_cache[1] if j + 1 in neighbour_agents]
            if trapped
            else ()
        )
        return FormationInputs(offsets[i], leader, a_i0, neighbours, others, others_vel or (), held)

    def config(self) -> OnboardConfig:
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
            self.config(),
            self.tunables().autopilot,
            world_t_s=self.world_t_s,
        )
        self.flags_since_sample |= form_avd(info)
        body = self.state.vehicle.body
        if self.ap.mission is not ap_before.mission or self.ap.mode != ap_before.mode:
            self.services.after_change()
        if events.changed(ap_before, self.ap, landed_before, body.landed):
            for ev in events.transition(ap_before, self.ap, landed_before, body.landed, False):
                mavlink_side.announce(self, ev)
        bp = self.tunables().battery
        self.battery = battery.step(
            self.battery,
            body.rotor_radps,
            self.params.rates.control_dt_s,
            self.config().vehicle.airframe,
            bp,
        )
        self.tick += 1
        if self.tick % BATTERY_CHECK_TICKS == self.phase(BATTERY_CHECK_TICKS):
            if self.signing_key is not None:
                mavlink_side.report_rejections(self)
            level = battery.charge_level(self.battery, bp)
            warning = events.battery_event(self.battery_level, level)
            self.battery_level = level
            if warning is not None:
                mavlink_side.announce(self, warning)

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
                trapped=self.state.trap.trapped,
            )
        )

    def fds(self) -> list[int]:
        fl = self.fleet_link
        return [ls.link.fileno() for ls in self.links] + (fl.fds() if fl is not None else [])

    def close(self) -> None:
        for ls in self.links:
            ls.link.close()
        if self.fleet_link is not None:
            self.fleet_link.close()
        if self.session is not None:
            self.session.close()


def _impairment(imp: Impairment | None, stream: int) -> Impairment | None:
    """Stream 0 (zenoh), 1 (API link), 2 (ground-station link): its own random
    stream and counters."""
    if imp is None or not imp.active:
        return None
    return replace(imp, seed=3 * imp.seed + stream, dropped=0, passed=0)

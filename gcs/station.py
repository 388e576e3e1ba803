"""`swarm-sitl gcs SCENARIO`: the ground station process.

It runs the zenoh router inside the process (no daemon to install) and
publishes what the vehicles need: the scenario (formation schedule, topology,
gains), the obstacles (mesh data and motion law), and the clock and virtual
leader. Over MAVLink it arms the vehicles, starts formation flight (its own
mode "Formation", presented as a PX4 external mode), lands them at the end, keeps one .tlog per vehicle, and
rebuilds the trajectory from the telemetry it received, so metrics.json,
trajectory.npz, plots and report.md come from MAVLink, not from the vehicles'
memory.

Lockstep: tick k is published only when every vehicle has reported tick k-1,
and mission commands are sent and acknowledged between ticks, so a run is
deterministic and as fast as the processes can go.

By role: this module holds the station's state, its inputs, what it publishes
and how it commands the fleet; `gcs.mission` flies the two clocks' missions,
`gcs.station_results` writes the results, `gcs.bus` is its zenoh side and
`gcs.mav_hub` its MAVLink side. The constructor does no I/O: `GroundStation.open`
opens the hub's socket and the router; a test builds a station around fakes
(a stand-in socket, a fake bus) and a fake clock (tests/unit/test_station.py).
"""

from __future__ import annotations

import gc
import math
import select
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from gcs.bus import StationBus
from gcs.commands import PendingCommand
from gcs.mav_hub import MavHub
from gcs.recorder import TelemetryRecorder
from protocol import payloads
from protocol.mavlink import mavlink2
from protocol.ports import PortPlan
from world.scenario import Scenario

m = mavlink2
LANDING_TIMEOUT_S = 30.0
START_RETRY_S = 60.0  # arming and formation start: retries of TEMPORARILY_REJECTED
TICK_TIMEOUT_S = 30.0
WORLD_REPUBLISH_S = 0.5
"""While the fleet starts, the world (scenario, meshes, poses) goes out again
this often: a lossy network loses some of it."""
SETTLED_TICK = 100
"""Real time: a vehicle counts as settled once its clock has run this many
ticks (1 s) since the world (scenario, meshes) was published to it: parsing the
formation data is a CPU burst of a few ms in every vehicle at once, and the
fleet's clocks must have caught up before the mission clock starts."""


def initial_poses(scn: Scenario) -> payloads.ObstaclePoses:
    """Every obstacle's motion at mission time 0, as the world publishes it."""
    return payloads.ObstaclePoses(
        t_s=0.0,
        poses=tuple(
            payloads.ObstaclePose(
                name=ob.name,
                pos_enu_m=ob.motion.pos0_enu_m,
                vel_enu_mps=ob.motion.vel_enu_mps,
                yaw_rad=ob.motion.yaw0_rad,
                yaw_rate_radps=ob.motion.yaw_rate_radps,
            )
            for ob in scn.obstacles
        ),
    )


def _next_on_grid_s(t_s: float, period_s: float) -> float:
    """The first multiple of `period_s` after `t_s` (a feed's next due time)."""
    return (int(t_s / period_s) + 1) * period_s


def freeze_startup_heap() -> None:
    """Move the start-up heap out of the garbage collector's reach (gc.freeze):
    a full collection of it takes tens of ms, a stall in the mission loop."""
    gc.collect()
    gc.freeze()


class StationError(RuntimeError):
    """The run cannot go on (a vehicle missing, a command refused)."""


class WebHook(Protocol):
    """The browser view (gcs/web/view.py): called on the station's thread only."""

    def on_mavlink(self, sysid: int, msg: Any) -> None: ...

    def update(self, now_s: float) -> None:
        """Redraw if due (at most every 50 ms)."""

    def between_ticks(self) -> None:
        """Run the commands its buttons queued; in lockstep, hold while paused."""


class Bus(Protocol):
    """What the station needs of its zenoh side (gcs.bus.StationBus)."""

    def put(self, what: str, payload: Any) -> None: ...
    def put_mesh(self, mesh: payloads.ObstacleMesh) -> None: ...
    def poll_states(self, n_vehicles: int) -> None: ...
    def drain(self) -> list[tuple[str, float, bytes]]: ...
    def wait(self, timeout_s: float) -> list[tuple[str, float, bytes]]: ...
    def fileno(self) -> int: ...
    def close(self) -> None: ...


def _select(fds: list[int], timeout_s: float) -> None:
    select.select(fds, [], [], timeout_s)


@dataclass
class GroundStation:
    scenario: Scenario
    method: str
    fleet: str
    hub: MavHub
    bus: Bus
    out_dir: Path | None = None
    plan: PortPlan = field(default_factory=PortPlan)
    """The port plan (for what the start-up log says)."""
    clock: Callable[[], float] = time.monotonic
    """The station's clock: timeouts, heartbeats, the real-time mission clock."""
    mono: Callable[[], float] = time.monotonic
    """CLOCK_MONOTONIC, the one clock every process of the machine shares: the
    send stamp of a real-time leader message (the vehicles measure latency)."""
    wall: Callable[[], float] = time.perf_counter
    """Wall time of the phases (metrics.json's phase_wall_s)."""
    sleep: Callable[[float], None] = time.sleep
    wait_io: Callable[[list[int], float], None] = _select
    """Wait until one of the file descriptors is readable or the timeout passes."""
    log: Callable[[str], None] = lambda line: print(line, flush=True)
    web: WebHook | None = None
    safety: bool = True
    """The vehicles fly with the safety filter (sent in the ScenarioConfig)."""

    def __post_init__(self) -> None:
        n = self.scenario.n_vehicles
        self.hub.on_message = self._on_mavlink
        self.config_text: str | None = None
        """The scenario text to publish; None: the scenario file as it is (the
        browser view's formation switch sets an edited copy)."""
        self.recorder = TelemetryRecorder(n)
        self.states: dict[int, dict[int, payloads.VehicleState]] = {}
        self.lost: dict[int, float] = {}
        """Vehicles whose heartbeat stopped, with the mission time it was noticed."""
        self.accepted_s: dict[tuple[int, int], float] = {}
        """(vehicle, command) -> station clock when its last acceptance was taken in."""
        self.last_tick = 0
        self.rejected = 0
        self.mission_t0: float | None = None
        """Real time: the station clock at mission time 0 (None in lockstep)."""
        self.wall_t0: float | None = None
        self.host_ticks0: tuple[int, int] | None = None
        self.host_idle: float | None = None
        """Real time: the host's idle CPU share over the mission (gcs.host)."""
        self.realtime_wall_s: float | None = None
        self.world_ticks: dict[int, int] = {}
        """Each vehicle's last state tick when the world was first published."""
        self.speed = 1.0
        self.realtime = False
        self.recorded_until_ms: int | None = None
        self.landed: bool | None = None
        """Whether every vehicle was on the ground at the end (None: not landed yet)."""
        self.phase_wall_s: dict[str, float] | None = None
        """Lockstep: wall time of the start, the mission's ticks and the landing."""
        self._next_leader_s = 0.0
        self.leader_period_s = 0.02  # 50 Hz
        self._next_proximity_s = 0.0
        self.proximity_period_s = 0.04
        """25 Hz, a rate of onboard relative sensing (UWB, vision) for which the
        feed stands in: a fleet-wide message to every vehicle, at 32 vehicles
        800 fewer deliveries and decodes a second than at the leader's rate."""

    @classmethod
    def open(
        cls,
        scenario: Scenario,
        method: str,
        plan: PortPlan,
        fleet: str,
        out_dir: Path | None,
        signing_key: bytes | None = None,
        **kwargs: Any,
    ) -> GroundStation:
        """A station with its MAVLink socket bound and its zenoh router running
        on `plan`'s ports (OSError, zenoh.ZError if a port cannot be had).
        `signing_key`: everything sent to the vehicles is signed, and only their
        messages signed with this key are taken in (protocol.signing)."""
        plan.check(scenario.n_vehicles)
        clock = kwargs.get("clock", time.monotonic)
        log = kwargs.get("log", lambda line: print(line, flush=True))
        tlog_dir = out_dir / "tlogs" if out_dir is not None else None
        hub = MavHub.open(
            (plan.host, plan.gcs_port), tlog_dir=tlog_dir, clock=clock, signing_key=signing_key, log=log
        )
        try:
            bus = StationBus.open(plan, fleet, [o.name for o in scenario.obstacles])
        except BaseException:
            hub.close()
            raise
        return cls(scenario, method, fleet, hub, bus, out_dir, plan, **kwargs)

    # --- inputs ---------------------------------------------------------------
    def _on_mavlink(self, sysid: int, msg: Any) -> None:
        if not 1 <= sysid <= self.scenario.n_vehicles:
            return
        if self.mission_t0 is not None:  # real time: put on the mission clock by arrival
            self.recorder.add(sysid, msg, round(self.mission_time_s() * 1000.0))
        elif not self.realtime:  # lockstep: stamped with simulated time
            self.recorder.add(sysid, msg)
        if self.web is not None:
            self.web.on_mavlink(sysid, msg)

    def mission_time_s(self) -> float:
        assert self.mission_t0 is not None
        return (self.clock() - self.mission_t0) * self.speed

    def poll(self) -> None:
        if self.mission_t0 is not None:
            self._publish_feeds_if_due()
        self.hub.poll()
        self._poll_zenoh()
        self._check_links()
        if self.web is not None:
            self.web.update(self.clock())

    def active(self) -> list[int]:
        """The vehicles of the scenario not marked lost, in id order."""
        return [v for v in range(1, self.scenario.n_vehicles + 1) if v not in self.lost]

    def _check_links(self) -> None:
        """A vehicle with no heartbeat for HEARTBEAT_TIMEOUT_S (3 s) is lost: it
        leaves the clock's wait, the proximity feed, the commands and the
        metrics; it comes back when its heartbeats do."""
        now = self.clock()
        for vid, link in self.hub.vehicles.items():
            if not 1 <= vid <= self.scenario.n_vehicles or link.last_heartbeat_s < -1e8:
                continue  # not ours, or no heartbeat yet: it cannot have stopped
            alive = link.alive(now)
            if not alive and vid not in self.lost:
                self.lost[vid] = self._now_s()
                self.log(
                    f"gcs: vehicle {vid} lost (no heartbeat for 3 s) at t = {self.lost[vid]:.1f} s"
                )
            elif alive and vid in self.lost:
                del self.lost[vid]
                self.log(f"gcs: vehicle {vid} is back at t = {self._now_s():.1f} s")

    def _now_s(self) -> float:
        """Mission time: the wall clock's in real time, the last tick's in lockstep."""
        if self.mission_t0 is not None:
            return self.mission_time_s()
        return self.last_tick * self.scenario.vehicle.rates.control_dt_s

    def _poll_zenoh(self) -> None:
        self._take_states(self.bus.drain())

    def _take_states(self, items: list[tuple[str, float, bytes]]) -> None:
        n = self.scenario.n_vehicles
        for tag, _, data in items:
            try:
                st = payloads.decode(data, payloads.VehicleState)
            except payloads.PayloadError:
                self.rejected += 1
                continue
            except Exception as exc:  # the boundary: one sample, never the loop
                self.rejected += 1
                self.hub.faults.failed(f"zenoh {tag}", exc)
                continue
            if st.vid > n:
                self.rejected += 1  # not a vehicle of this scenario
                continue
            self.states.setdefault(st.vid, {})[st.tick] = st

    def _wait(
        self,
        ready: Callable[[], bool],
        timeout_s: float,
        what: str,
        meanwhile: Callable[[], None] | None = None,
    ) -> None:
        """Service the links until `ready()`; `meanwhile` runs every
        WORLD_REPUBLISH_S while waiting."""
        deadline = self.clock() + timeout_s
        next_s = self.clock() + WORLD_REPUBLISH_S
        while not ready():
            if self.clock() > deadline:
                raise StationError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            self.wait_io(self._fds(), 0.05)
            self.poll()
            if meanwhile is not None and self.clock() >= next_s:
                meanwhile()
                next_s = self.clock() + WORLD_REPUBLISH_S

    def _fds(self) -> list[int]:
        return [self.hub.fileno(), self.bus.fileno()]

    def _pause(self, seconds: float) -> None:
        """Keep the links serviced for a moment."""
        end = self.clock() + seconds
        while self.clock() < end:
            self.wait_io(self._fds(), 0.005)
            self.poll()

    # --- publishing -------------------------------------------------------------
    # --- publishing -------------------------------------------------------------
    def publish_config(self) -> None:
        self.bus.put(
            "config",
            payloads.ScenarioConfig(
                toml_text=self.config_text or self.scenario.source.read_text(encoding="utf-8"),
                method=self.method,
                obstacle_names=tuple(o.name for o in self.scenario.obstacles),
                safety=self.safety,
            ),
        )

    def publish_world(self) -> None:
        scn = self.scenario
        self.publish_config()
        for ob in scn.obstacles:
            self.bus.put_mesh(payloads.obstacle_mesh_from_arrays(ob.name, ob.vertices_m, ob.faces))
        self.bus.put("poses", initial_poses(scn))

    def _leader_payload(self, t_s: float, sent_mono_s: float = 0.0) -> payloads.LeaderState:
        """The leader at mission time t_s; `sent_mono_s` stamps a real-time
        publication (0: not stamped, as in a ClockTick)."""
        ls = self.scenario.leader.at(t_s)
        return payloads.LeaderState(
            t_s=t_s,
            pos_enu_m=ls.pos_enu_m,
            vel_enu_mps=ls.vel_enu_mps,
            acc_enu_mps2=ls.acc_enu_mps2,
            sent_mono_s=sent_mono_s,
        )

    # --- mission ----------------------------------------------------------------
    def _publish_feeds_if_due(self) -> None:
        """Real time: the leader (leader_period_s) and, on every other of its
        periods, the proximity feed (proximity_period_s), each on its grid of
        mission time."""
        t = self.mission_time_s()
        if t < self._next_leader_s:
            return
        self._next_leader_s = _next_on_grid_s(t, self.leader_period_s)
        self.bus.put("leader", self._leader_payload(t, self.mono()))
        if t < self._next_proximity_s:
            return
        self._next_proximity_s = _next_on_grid_s(t, self.proximity_period_s)
        latest = {
            v: max(ticks.items())[1]
            for v, ticks in self.states.items()
            if ticks and v not in self.lost  # a lost vehicle's last position is stale
        }
        positions = tuple((v, latest[v].agent_pos_enu_m) for v in sorted(latest))
        velocities = tuple((v, latest[v].agent_vel_enu_mps) for v in sorted(latest))
        self.bus.put(
            "proximity", payloads.Proximity(t_s=t, positions=positions, velocities=velocities)
        )

    # --- commanding the fleet -----------------------------------------------------
    def command_all(
        self,
        command: int,
        params: tuple[float, ...],
        what: str,
        retry_s: float = 20.0,
        targets: Iterable[int] | None = None,
        rearm: bool = False,
    ) -> None:
        """Send one command to every vehicle (or to `targets`) and wait until each
        accepts it; TEMPORARILY_REJECTED (e.g. the formation data not yet
        received) is retried. `rearm`: a vehicle still waiting that has disarmed
        since it accepted its arming (a heartbeat heard after that acceptance
        says disarmed: COM_DISARM_PRFLT, 10 s on the ground, or a user) is armed
        again before the retry."""
        deadline = self.clock() + retry_s
        pending = set(self.active() if targets is None else targets) - set(self.lost)
        while pending:
            cmds = {vid: self.hub.command(vid, command, *params) for vid in sorted(pending)}
            batch = list(cmds.values())

            def settled(batch: list[PendingCommand] = batch) -> bool:
                return all(c.result is not None or c in self.hub.tracker.failed for c in batch)

            self._wait(settled, 30.0, f"{what} acknowledgements")
            now = self.clock()
            for vid, c in cmds.items():
                if c.result == m.MAV_RESULT_ACCEPTED:
                    self.accepted_s[(vid, command)] = now
                if c.result == m.MAV_RESULT_ACCEPTED or vid in self.lost:
                    pending.discard(vid)
                elif c.result not in (m.MAV_RESULT_TEMPORARILY_REJECTED, None):
                    raise StationError(f"vehicle {vid} refused {what} (MAV_RESULT {c.result})")
            if pending:
                if self.clock() > deadline:
                    raise StationError(
                        f"vehicles {sorted(pending)} did not accept {what}: "
                        + "; ".join(self._link_summary(v) for v in sorted(pending))
                    )
                self.publish_world()
                self._pause(0.2)
                disarmed = [v for v in sorted(pending) if rearm and self._disarmed_since_arming(v)]
                if disarmed:
                    self.log(f"gcs: vehicles {disarmed} disarmed while waiting; arming again")
                    self.command_all(
                        m.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), "arm", retry_s, disarmed
                    )

    def _disarmed_since_arming(self, vid: int) -> bool:
        """A heartbeat heard after the vehicle's last accepted arming says disarmed
        (an older one may predate the arming: heartbeats come at 1 Hz)."""
        link = self.hub.vehicles.get(vid)
        armed_s = self.accepted_s.get((vid, m.MAV_CMD_COMPONENT_ARM_DISARM))
        return (
            link is not None
            and armed_s is not None
            and link.last_heartbeat_s > armed_s
            and not link.armed
        )

    def _link_summary(self, vid: int) -> str:
        """What the ground station last heard of a vehicle, for an error message."""
        v = self.hub.vehicles.get(vid)
        if v is None:
            return f"vehicle {vid} never heard"
        said = f", last said {v.last_text!r}" if v.last_text else ""
        return f"vehicle {vid} {'armed' if v.armed else 'disarmed'}{said}"

    def _land_all(self) -> None:
        """The mission is over (and recorded): land every armed vehicle. A vehicle
        that does not accept is reported, not fatal: the results still get written
        (`landed` in the results says whether everyone came down)."""
        try:
            self.command_all(
                m.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, math.nan), "land", targets=self._armed()
            )
        except StationError as exc:
            self.log(f"gcs: landing: {exc}")

    def _armed(self) -> list[int]:
        """Vehicles armed now (a vehicle landed from the browser view is not)."""
        n = self.scenario.n_vehicles
        return [
            v
            for v, link in sorted(self.hub.vehicles.items())
            if 1 <= v <= n and link.armed and v not in self.lost
        ]

    # --- the mission and its results (gcs.mission, gcs.station_results) ----------------
    def run_lockstep(self, progress: Callable[[float], None] | None = None) -> None:
        from gcs.mission import fly_lockstep

        fly_lockstep(self, progress)

    def run_realtime(
        self, speed: float = 1.0, progress: Callable[[float], None] | None = None
    ) -> None:
        from gcs.mission import fly_realtime

        fly_realtime(self, speed, progress)

    def write_results(self, wall_time_s: float) -> dict[str, Any]:
        from gcs.station_results import write_station_results

        return write_station_results(self, wall_time_s)

    def close(self) -> None:
        self.hub.close()
        self.bus.close()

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
"""

from __future__ import annotations

import contextlib
import gc
import math
import select
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import zenoh

from gcs import host
from gcs.commands import PendingCommand
from gcs.mav_hub import MavHub
from gcs.recorder import TelemetryRecorder
from protocol import keys, payloads
from protocol.mavlink import FORMATION_MODE, mavlink2
from protocol.ports import PortPlan
from protocol.session import Mailbox, open_session, router_config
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


@dataclass
class GroundStation:
    scenario: Scenario
    method: str
    plan: PortPlan
    fleet: str
    out_dir: Path | None
    clock: Callable[[], float] = time.monotonic
    log: Callable[[str], None] = lambda line: print(line, flush=True)
    states: dict[int, dict[int, payloads.VehicleState]] = field(default_factory=dict)
    lost: dict[int, float] = field(default_factory=dict)
    """Vehicles whose heartbeat stopped, with the mission time it was noticed."""
    accepted_s: dict[tuple[int, int], float] = field(default_factory=dict)
    """(vehicle, command) -> station clock when its last acceptance was taken in."""
    last_tick: int = 0
    web: WebHook | None = None
    signing_key: bytes | None = None
    """MAVLink 2 signing (protocol.signing): everything sent to the vehicles is
    signed, and only their messages signed with this key are taken in."""

    def __post_init__(self) -> None:
        self.config_text: str | None = None
        """The scenario text to publish; None: the scenario file as it is (the
        browser view's formation switch sets an edited copy)."""
        n = self.scenario.n_vehicles
        self.plan.check(n)
        self.session: zenoh.Session = open_session(router_config([self.plan.zenoh_listen_endpoint]))
        self.recorder = TelemetryRecorder(n)
        tlog_dir = self.out_dir / "tlogs" if self.out_dir is not None else None
        self.hub = MavHub(
            (self.plan.host, self.plan.gcs_port),
            tlog_dir,
            self.clock,
            self._on_mavlink,
            signing_key=self.signing_key,
            log=self.log,
        )
        f = self.fleet
        block = zenoh.CongestionControl.BLOCK  # never drop these
        self.pubs = {
            "config": self.session.declare_publisher(
                keys.scenario_config(f), congestion_control=block
            ),
            "poses": self.session.declare_publisher(
                keys.obstacle_poses(f), congestion_control=block
            ),
            "tick": self.session.declare_publisher(keys.clock_tick(f), congestion_control=block),
            "leader": self.session.declare_publisher(keys.leader_state(f)),
            "proximity": self.session.declare_publisher(keys.proximity(f)),
        }
        self.mesh_pubs = {
            ob.name: self.session.declare_publisher(
                keys.obstacle_mesh(f, ob.name), congestion_control=block
            )
            for ob in self.scenario.obstacles
        }
        self.mailbox = Mailbox(self.session)
        self.mailbox.subscribe("state", keys.vehicle_state_any(f))
        self.rejected = 0
        self.mission_t0: float | None = None
        """Real time: CLOCK_MONOTONIC at mission time 0 (None in lockstep)."""
        self.host_ticks0: tuple[int, int] | None = None
        self.host_idle: float | None = None
        """Real time: the host's idle CPU share over the mission (gcs.host)."""
        self.world_ticks: dict[int, int] = {}
        """Each vehicle's last state tick when the world was first published."""
        self.speed = 1.0
        self.realtime = False
        self._next_leader_s = 0.0
        self.leader_period_s = 0.02  # 50 Hz
        self._next_proximity_s = 0.0
        self.proximity_period_s = 0.04
        """25 Hz, a rate of onboard relative sensing (UWB, vision) for which the
        feed stands in: a fleet-wide message to every vehicle, at 32 vehicles
        800 fewer deliveries and decodes a second than at the leader's rate."""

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
        self._take_states(self.mailbox.drain())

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
            select.select(self._fds(), [], [], 0.05)
            self.poll()
            if meanwhile is not None and self.clock() >= next_s:
                meanwhile()
                next_s = self.clock() + WORLD_REPUBLISH_S

    def _fds(self) -> list[int]:
        return [self.hub.fileno(), self.mailbox.fileno()]

    def _pause(self, seconds: float) -> None:
        """Keep the links serviced for a moment."""
        end = self.clock() + seconds
        while self.clock() < end:
            select.select(self._fds(), [], [], 0.005)
            self.poll()

    # --- publishing -------------------------------------------------------------
    def publish_config(self) -> None:
        self.pubs["config"].put(
            payloads.encode(
                payloads.ScenarioConfig(
                    toml_text=self.config_text or self.scenario.source.read_text(encoding="utf-8"),
                    method=self.method,
                    obstacle_names=tuple(o.name for o in self.scenario.obstacles),
                )
            )
        )

    def publish_world(self) -> None:
        scn = self.scenario
        self.publish_config()
        for ob in scn.obstacles:
            self.mesh_pubs[ob.name].put(
                payloads.encode(
                    payloads.obstacle_mesh_from_arrays(ob.name, ob.vertices_m, ob.faces)
                )
            )
        self.pubs["poses"].put(payloads.encode(initial_poses(scn)))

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

    def run_lockstep(self, progress: Callable[[float], None] | None = None) -> None:
        freeze_startup_heap()
        scn = self.scenario
        n = scn.n_vehicles
        dt = scn.vehicle.rates.control_dt_s
        n_ticks = round(scn.duration_s / dt)
        t0 = time.perf_counter()
        self._start_fleet(lambda v: 0 in self.states.get(v, {}))
        t1 = time.perf_counter()
        self.log(
            f"gcs: {n} vehicles armed in formation mode ({t1 - t0:.1f} s); "
            f"lockstep for {scn.duration_s:.0f} s"
        )
        for k in range(n_ticks + 1):
            if self.web is not None:
                self.web.between_ticks()
            self._tick(k)
            if progress is not None and k % 100 == 0:
                progress(k * dt)
        # let the last telemetry arrive
        end_ms = round(n_ticks * dt * 1000)
        self._wait(
            lambda: all(end_ms in self.recorder.pos[v] for v in self.active()),
            10.0,
            "the last telemetry",
        )
        self.recorded_until_ms = end_ms
        t2 = time.perf_counter()
        # land everyone (not recorded): keep ticking until all have disarmed
        self._land_all()
        k = n_ticks + 1
        limit = k + round(LANDING_TIMEOUT_S / dt)
        while k < limit and bool(self._armed()):
            if self.web is not None:
                self.web.between_ticks()
            self._tick(k)
            k += 1
        self.landed = not bool(self._armed())
        self.phase_wall_s = {
            "start": t1 - t0,
            "mission": t2 - t1,
            "landing": time.perf_counter() - t2,
        }

    def _publish_feeds_if_due(self) -> None:
        """Real time: the leader (leader_period_s) and, on every other of its
        periods, the proximity feed (proximity_period_s), each on its grid of
        mission time."""
        t = self.mission_time_s()
        if t < self._next_leader_s:
            return
        self._next_leader_s = _next_on_grid_s(t, self.leader_period_s)
        self.pubs["leader"].put(payloads.encode(self._leader_payload(t, time.monotonic())))
        if t < self._next_proximity_s:
            return
        self._next_proximity_s = _next_on_grid_s(t, self.proximity_period_s)
        latest = {
            v: max(ticks.items())[1]
            for v, ticks in self.states.items()
            if ticks and v not in self.lost  # a lost vehicle's last position is stale
        }
        positions = tuple((v, latest[v].agent_pos_enu_m) for v in sorted(latest))
        self.pubs["proximity"].put(payloads.encode(payloads.Proximity(t_s=t, positions=positions)))

    def run_realtime(
        self, speed: float = 1.0, progress: Callable[[float], None] | None = None
    ) -> None:
        """Real time: the mission clock runs on the wall clock (scaled by speed);
        the leader goes out at 50 Hz and the proximity feed at 25 Hz of mission
        time."""
        scn = self.scenario
        n = scn.n_vehicles
        self.speed = speed
        self.realtime = True  # nothing is recorded before the mission clock starts
        # the vehicles' states are samples taken once a loop (polled, in a ring
        # of eight per vehicle): no thread of ours wakes per state, where the
        # lockstep loop blocks on each one (Mailbox.wait)
        self.mailbox.subscribe(
            "state", keys.vehicle_state_any(self.fleet), polled=True, slots=8 * n
        )
        freeze_startup_heap()

        def start_clock() -> None:
            self.mission_t0 = self.clock()
            self.wall_t0 = time.monotonic()
            self.host_ticks0 = host.cpu_ticks()

        # a vehicle counts once its loop has run a second (SETTLED_TICK ticks)
        # since the world was published: the last ones to start are otherwise
        # still in their slow first ticks (cold code paths), and every vehicle
        # is catching up after parsing the formation data
        self._start_fleet(
            lambda v: (
                max(self.states.get(v, ()), default=0) >= self.world_ticks.get(v, 0) + SETTLED_TICK
            ),
            before_commands=start_clock,
        )
        self.log(
            f"gcs: {n} vehicles armed in formation mode; real time x{speed:g} for {scn.duration_s:.0f} s"
        )
        next_progress = 0.0
        while self.mission_time_s() < scn.duration_s:
            # one wake-up per leader period (and a few between): what arrived
            # meanwhile waits in the socket buffers and is taken in in one batch
            until_leader_s = (self._next_leader_s - self.mission_time_s()) / speed
            time.sleep(min(max(until_leader_s, 0.0), 0.01))
            self.poll()
            if self.web is not None:
                self.web.between_ticks()
            for v in self.states.values():  # memory stays flat
                if len(v) > 4:
                    for k in sorted(v)[:-2]:
                        del v[k]
            if progress is not None and self.mission_time_s() >= next_progress:
                progress(self.mission_time_s())
                next_progress += 1.0
        self.recorded_until_ms = round(scn.duration_s * 1000.0)
        self.realtime_wall_s = time.monotonic() - self.wall_t0
        self.host_idle = host.idle_fraction(self.host_ticks0, host.cpu_ticks())
        self._land_all()
        deadline = self.clock() + LANDING_TIMEOUT_S / speed
        while bool(self._armed()) and self.clock() < deadline:
            select.select(self._fds(), [], [], 0.02)
            self.poll()
        self.landed = not bool(self._armed())

    def write_results(self, wall_time_s: float) -> dict[str, Any]:
        """metrics.json, trajectory.npz, plots and report.md from the telemetry."""
        from results.metrics import compute_metrics
        from results.writer import metric_params, write_outputs

        until = getattr(self, "recorded_until_ms", None)
        if self.mission_t0 is not None and until is not None:
            self.recorder.resample(round(self.leader_period_s * 1000), until)
        # a vehicle lost during the mission is left out of the arrays and metrics
        traj = self.recorder.trajectory(self.scenario, until, vids=self.active())
        metrics: dict[str, Any] = {
            "scenario": self.scenario.name,
            "method": self.method,
            "source": "mavlink telemetry",
        }
        failure = None
        try:
            metrics.update(compute_metrics(traj, metric_params(self.scenario)).as_dict())
        except Exception as exc:  # e.g. no telemetry at all: the files still get written
            failure = f"the metrics could not be computed ({type(exc).__name__}: {exc})"
            metrics["error"] = failure
        metrics["wall_time_s"] = wall_time_s
        metrics["real_time_factor"] = (
            metrics.get("sim_time_s", 0.0) / wall_time_s if wall_time_s > 0 else math.inf
        )
        metrics["rejected_payloads"] = self.rejected
        metrics["clock"] = "lockstep" if self.mission_t0 is None else f"realtime x{self.speed:g}"
        if self.mission_t0 is not None:
            reports = self.recorder.reports
            vals = [r for r in reports.values() if "LDR_P50" in r]
            metrics["leader_latency_p50_ms"] = max((r["LDR_P50"] for r in vals), default=math.nan)
            metrics["leader_latency_p99_ms"] = max((r["LDR_P99"] for r in vals), default=math.nan)
            metrics["max_clock_lag_ms"] = max(
                (r.get("LAG_MAX", math.nan) for r in vals), default=math.nan
            )
            metrics["real_time_factor"] = self.scenario.duration_s / self.realtime_wall_s
            # each vehicle process's CPU share over the mission (every thread),
            # without start-up and landing: what a larger fleet would need per vehicle
            cpu = [r["CPU_PCT"] for r in vals if math.isfinite(r.get("CPU_PCT", math.nan))]
            metrics["vehicle_cpu_mean_pct"] = sum(cpu) / len(cpu) if cpu else math.nan
            metrics["vehicle_cpu_max_pct"] = max(cpu, default=math.nan)
            # how much CPU the whole host had left over the mission (None off Linux)
            metrics["host_cpu_idle_fraction"] = self.host_idle
        metrics["bad_mavlink_datagrams"] = self.hub.bad_datagrams
        metrics["dropped_mavlink"] = self.hub.faults.as_dict()
        metrics["dropped_mavlink_total"] = self.hub.faults.total
        metrics["lost_vehicles"] = {str(v): t for v, t in sorted(self.lost.items())}
        metrics["landed"] = getattr(self, "landed", None)
        metrics["signing_rejections"] = self.hub.signing_rejections()
        phases = getattr(self, "phase_wall_s", None)
        if phases is not None:
            # lockstep: wall time of each phase; the mission's is the clock's speed
            metrics["phase_wall_s"] = phases
            metrics["mission_real_time_factor"] = self.scenario.duration_s / max(
                phases["mission"], 1e-9
            )
        if self.out_dir is not None:
            write_outputs(self.out_dir, self.scenario, self.method, traj, metrics, log=self.log)
        if failure is not None:
            raise StationError(f"{failure}; trajectory.npz and metrics.json were written")
        return metrics

    def _start_fleet(
        self, has_state: Callable[[int], bool], before_commands: Callable[[], None] | None = None
    ) -> None:
        """Wait for every vehicle (heartbeat, and a state on zenoh that passes
        `has_state`), publish the world, arm all, call `before_commands` (the
        real-time mission clock's start) and start formation flight."""
        n = self.scenario.n_vehicles
        self.log(
            f"gcs: waiting for {n} vehicles on udp {self.plan.gcs_port} and zenoh {self.plan.zenoh_endpoint}"
        )
        self._wait(
            lambda: all(v in self.hub.vehicles for v in range(1, n + 1)), 60.0, "vehicle heartbeats"
        )
        # the world first, while the fleet settles: every vehicle parses the
        # formation data at once (a CPU burst), which must be over, and the
        # vehicles' clocks caught up, before a real-time mission clock starts
        self.publish_world()
        self.world_ticks = {v: max(self.states.get(v, ()), default=0) for v in range(1, n + 1)}
        # a lossy network may lose some of it: it goes out again every
        # WORLD_REPUBLISH_S while the fleet settles (a repeat costs a vehicle a
        # comparison of bytes), so that the fleet holds it when it is armed
        self._wait(
            lambda: all(has_state(v) for v in range(1, n + 1)),
            60.0,
            "vehicle states on zenoh",
            meanwhile=self.publish_world,
        )
        # a vehicle arms without the formation data but refuses the formation
        # start (TEMPORARILY_REJECTED) until it holds it, and one armed on the
        # ground disarms by itself after COM_DISARM_PRFLT (10 s): the start
        # retries, arms again a vehicle that disarmed meanwhile, and is patient
        # with a loaded machine
        self.command_all(m.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), "arm", retry_s=START_RETRY_S)
        # the mission clock starts once the whole fleet holds the formation data
        # and is armed: in real time, a fleet parsing the scenario at once is a
        # CPU burst that must not count against the mission's clock
        if before_commands is not None:
            before_commands()
        main, sub = FORMATION_MODE
        self.command_all(
            m.MAV_CMD_DO_SET_MODE,
            (float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)),
            "formation start (Formation mode)",
            retry_s=START_RETRY_S,
            rearm=True,
        )

    def _tick(self, k: int) -> None:
        """Publish tick k and wait until every vehicle not lost has stepped it (its
        state of tick k + 1 has arrived). A lost vehicle leaves the tick."""
        self.last_tick = k
        t_k = k * self.scenario.vehicle.rates.control_dt_s
        agents = tuple(
            (v, self.states[v][k].agent_pos_enu_m, self.states[v][k].agent_vel_enu_mps)
            for v in self.active()
            if k in self.states.get(v, {})
        )
        tick = payloads.ClockTick(tick=k, t_s=t_k, leader=self._leader_payload(t_k), agents=agents)
        self.pubs["tick"].put(payloads.encode(tick))
        # the telemetry of the previous tick is parsed while the vehicles step
        # this one, then the wait blocks on zenoh alone (one wake-up per state,
        # no MAVLink polls in between), so the ground station's MAVLink work
        # stays off the lockstep's critical path
        self.hub.poll()
        self._check_links()
        active = self.active()
        deadline = self.clock() + TICK_TIMEOUT_S
        while not all(k + 1 in self.states.get(v, {}) for v in active):
            got = self.mailbox.wait(0.05)
            if got:
                self._take_states(got)
                continue
            self.hub.poll()  # a quiet 50 ms: a vehicle may be gone
            self._check_links()
            active = self.active()
            if self.clock() > deadline:
                raise StationError(
                    f"timed out after {TICK_TIMEOUT_S:.0f} s waiting for tick {k} from every vehicle"
                )
        for states in self.states.values():  # keep memory flat
            states.pop(k - 1, None)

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

    def close(self) -> None:
        self.hub.close()
        self.mailbox.close()
        with contextlib.suppress(Exception):
            self.session.close()

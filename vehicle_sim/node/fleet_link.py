"""A vehicle's zenoh side: what it publishes and the little it listens to.

It publishes its own state, for its neighbours and the ground station (in
lockstep, its state of tick k + 1 is also the report that tick k is done). It
subscribes only to what the vehicle of the paper knows: the scenario (formation schedule, topology,
gains), the obstacles (mesh data and motion, no file paths), the clock and
leader (ClockTick in lockstep, LeaderState in real time), the positions of
the vehicles around it (the ground station's proximity feed, standing in for
onboard sensing) and the states of its in-neighbours only. In lockstep the
ClockTick carries the leader and the neighbours' states of that tick, so the
real-time keys (leader, proximity, neighbour states) are not subscribed: each
would be one more delivery per tick through the router for nothing. The
ClockTick itself is handed to the owner's `on_tick` on zenoh's thread, as it
arrives, rather than through the mailbox (vehicle_sim.node.clocks).

Every payload is decoded by protocol.payloads; anything malformed is counted
per key and dropped, and the last good value is kept.
"""

from __future__ import annotations

import contextlib
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import zenoh

from protocol import keys, payloads
from protocol.impair import Impairment
from protocol.session import Mailbox
from world.obstacles import Obstacle, ObstacleMotion
from world.scenario import Scenario, ScenarioError, load_scenario_text


class FleetLink:
    def __init__(
        self,
        session: zenoh.Session,
        fleet: str,
        vid: int,
        impairment: Impairment | None = None,
        lockstep: bool = False,
    ) -> None:
        """`impairment`: drop and delay what arrives (protocol.impair; None:
        clean). `lockstep`: the clock ticks instead of the real-time feeds."""
        self.session, self.fleet, self.vid = session, fleet, vid
        self.lockstep = lockstep
        self.rejected: dict[str, int] = defaultdict(int)
        self.scenario: Scenario | None = None
        self.method = "proposed"
        self.safety = True
        """The safety filter, as the ground station's ScenarioConfig says."""
        self.obstacle_names: tuple[str, ...] = ()
        self.meshes: dict[str, payloads.ObstacleMesh] = {}
        self.poses: payloads.ObstaclePoses | None = None
        self._obstacles: tuple[Obstacle, ...] | None = None
        self.leader: payloads.LeaderState | None = None
        self.leader_arrivals: list[tuple[float, payloads.LeaderState]] = []
        """Leader messages since the owner last cleared the list (latency, clock)."""
        self.proximity: payloads.Proximity | None = None
        self.latest_neighbour: dict[int, payloads.VehicleState] = {}
        self.ticks: list[payloads.ClockTick] = []
        self._last_config: bytes | None = None
        """The last accepted scenario config, as received."""
        self._last_poses: bytes | None = None
        self._mesh_bytes: dict[str, bytes] = {}
        """The last accepted poses and each obstacle's mesh, as received."""
        # real time: the owner polls once a tick and never waits on the mailbox
        self.mailbox = Mailbox(session, impairment, wake_pipe=lockstep)
        clock_keys = (
            ()
            if lockstep
            else (("leader", keys.leader_state(fleet)), ("proximity", keys.proximity(fleet)))
        )
        self.on_tick: Callable[[bytes], None] | None = None
        """Lockstep: called with each ClockTick payload on zenoh's thread."""
        self._tick_sub: zenoh.Subscriber[None] | None = None
        if lockstep:

            def on_sample(sample: zenoh.Sample) -> None:
                handler = self.on_tick
                if handler is not None:
                    handler(sample.payload.to_bytes())

            self._tick_sub = session.declare_subscriber(keys.clock_tick(fleet), on_sample)
        for tag, key in (
            ("config", keys.scenario_config(fleet)),
            ("mesh", keys.obstacle_mesh_any(fleet)),
            ("poses", keys.obstacle_poses(fleet)),
            *clock_keys,
        ):
            # the proximity feed is a stream of samples taken once per wake-up
            # (polled: no thread of ours wakes per sample); the leader keeps its
            # callback, whose arrival time is the measured zenoh latency, and the
            # world's messages (rare, never to be dropped) theirs
            self.mailbox.subscribe(tag, key, polled=tag == "proximity")
        self._neighbours: set[int] = set()
        # lockstep must not lose a state (it is the report that a tick is done);
        # in real time a state is a sample that the next one supersedes, and a
        # put that blocks because the router is busy would stall this vehicle's
        # clock (the whole fleet's at once, when the ground station is the busy one)
        congestion = zenoh.CongestionControl.BLOCK if lockstep else zenoh.CongestionControl.DROP
        self._state_pub = session.declare_publisher(
            keys.vehicle_state(fleet, vid), congestion_control=congestion
        )

    # --- receiving ---------------------------------------------------------
    def fds(self) -> list[int]:
        """File descriptors that become readable when something arrives."""
        return [self.mailbox.fileno()]

    def poll(self) -> None:
        """Take in everything that arrived since the last call (non-blocking)."""
        for tag, arrived_mono_s, data in self.mailbox.drain():
            try:
                self._take(tag, arrived_mono_s, data)
            except payloads.PayloadError:
                self.rejected[tag] += 1

    def _take(self, tag: str, arrived_mono_s: float, data: bytes) -> None:
        # the ground station republishes the world while it waits for the fleet:
        # the same scenario, mesh or poses again change nothing, and re-parsing
        # the scenario (about 5 ms for 24 vehicles) or decoding a mesh again in
        # every vehicle at once would stall the whole fleet's clocks, so a
        # repeat is recognised by its bytes before anything is decoded
        if tag == "config" and data == self._last_config:
            return
        if tag == "poses" and data == self._last_poses:
            return
        if tag == "mesh" and data in self._mesh_bytes.values():
            return
        if tag == "leader":
            ls = payloads.decode(data, payloads.LeaderState)
            self.leader = ls
            self.leader_arrivals.append((arrived_mono_s, ls))
        elif tag == "proximity":
            self.proximity = payloads.decode(data, payloads.Proximity)
        elif tag.startswith("vehicle/"):
            j = int(tag.removeprefix("vehicle/"))
            st = payloads.decode(data, payloads.VehicleState)
            if st.vid != j:
                self.rejected[tag] += 1
                return
            self.latest_neighbour[j] = st
        elif tag == "config":
            cfg = payloads.decode(data, payloads.ScenarioConfig)
            try:
                scn = load_scenario_text(
                    cfg.toml_text, Path(f"<zenoh {self.fleet} config>"), with_obstacles=False
                )
            except ScenarioError:
                self.rejected[tag] += 1
                return
            if scn.n_vehicles < self.vid:
                self.rejected[tag] += 1
                return
            self.scenario, self.method, self.safety = scn, cfg.method, cfg.safety
            if cfg.obstacle_names != self.obstacle_names:
                # obstacles built before (meshes and poses may come first) were
                # filtered by the old names
                self.obstacle_names = cfg.obstacle_names
                self._obstacles = None
            self._last_config = data
            self._subscribe_neighbours(scn)
        elif tag == "mesh":
            mesh = payloads.decode(data, payloads.ObstacleMesh)
            self._mesh_bytes[mesh.name] = data
            if self.meshes.get(mesh.name) != mesh:
                self.meshes[mesh.name] = mesh
                self._obstacles = None
        elif tag == "poses":
            poses = payloads.decode(data, payloads.ObstaclePoses)
            self._last_poses = data
            if poses != self.poses:
                self.poses = poses
                self._obstacles = None

    def _subscribe_neighbours(self, scn: Scenario) -> None:
        if self.lockstep:
            return  # the ClockTick carries them
        wanted = {j + 1 for j, _ in scn.topology.in_neighbours(self.vid - 1)}
        for j in self._neighbours - wanted:
            self.mailbox.unsubscribe(f"vehicle/{j}")
        for j in sorted(wanted - self._neighbours):
            self.mailbox.subscribe(
                f"vehicle/{j}", keys.vehicle_state(self.fleet, j), polled=True
            )  # samples, like the proximity feed
        self._neighbours = wanted

    def ready(self) -> bool:
        """Scenario and every obstacle it names (mesh and motion) received."""
        if self.scenario is None:
            return False
        poses = {p.name for p in self.poses.poses} if self.poses is not None else set()
        return all(n in self.meshes and n in poses for n in self.obstacle_names) and len(
            self.obstacles()
        ) == len(self.obstacle_names)

    def obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles as the core needs them, rebuilt when new data arrived."""
        if self._obstacles is None:
            built = []
            poses = {p.name: p for p in self.poses.poses} if self.poses is not None else {}
            for name, mesh in sorted(self.meshes.items()):
                pose = poses.get(name)
                if pose is None:
                    continue
                vertices, faces = mesh.arrays()
                motion = ObstacleMotion(
                    pose.pos_enu_m, pose.vel_enu_mps, pose.yaw_rad, pose.yaw_rate_radps
                )
                try:
                    built.append(Obstacle(name, np.asarray(vertices), np.asarray(faces), motion))
                except ValueError:
                    self.rejected[f"mesh/{name}"] += 1
            order = list(self.obstacle_names)  # the scenario file's order
            built = [o for o in built if o.name in order]
            built.sort(key=lambda o: order.index(o.name))
            self._obstacles = tuple(built)
        return self._obstacles

    # --- publishing ----------------------------------------------------------
    def publish_state(self, st: payloads.VehicleState) -> None:
        self._state_pub.put(payloads.encode(st))

    def close(self) -> None:
        self.on_tick = None
        if self._tick_sub is not None:
            with contextlib.suppress(Exception):
                self._tick_sub.undeclare()
        self.mailbox.close()

"""A vehicle's zenoh side: what it publishes and the little it listens to.

It publishes its own state (for its neighbours and the ground station) and,
in lockstep, a TickDone after each tick. It subscribes only to what the
vehicle of the paper knows: the scenario (formation schedule, topology,
gains), the obstacles (mesh data and motion, no file paths), the clock and
leader (ClockTick in lockstep, LeaderState in real time), the positions of
the vehicles around it (the ground station's proximity feed, standing in for
onboard sensing) and the states of its in-neighbours only.

Every payload is decoded by protocol.payloads; anything malformed is counted
per key and dropped, and the last good value is kept.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from protocol import keys, payloads
from protocol.session import WakingSubscriber
from vehicle_sim.obstacles import Obstacle, ObstacleMotion
from vehicle_sim.scenario import Scenario, ScenarioError, load_scenario_text


class FleetLink:
    def __init__(self, session: zenoh.Session, fleet: str, vid: int) -> None:
        self.session, self.fleet, self.vid = session, fleet, vid
        self.rejected: dict[str, int] = defaultdict(int)
        self.scenario: Scenario | None = None
        self.method = "proposed"
        self.obstacle_names: tuple[str, ...] = ()
        self.meshes: dict[str, payloads.ObstacleMesh] = {}
        self.poses: payloads.ObstaclePoses | None = None
        self._obstacles: tuple[Obstacle, ...] | None = None
        self.leader: payloads.LeaderState | None = None
        self.leader_arrivals: list[tuple[float, payloads.LeaderState]] = []
        """Leader messages since the owner last cleared the list (latency, clock)."""
        self.proximity: payloads.Proximity | None = None
        self.neighbour_states: dict[int, dict[int, payloads.VehicleState]] = defaultdict(dict)
        self.latest_neighbour: dict[int, payloads.VehicleState] = {}
        self.ticks: list[payloads.ClockTick] = []
        self._subs: dict[str, WakingSubscriber] = {
            "config": WakingSubscriber(session, keys.scenario_config(fleet)),
            "mesh": WakingSubscriber(session, keys.obstacle_mesh_any(fleet)),
            "poses": WakingSubscriber(session, keys.obstacle_poses(fleet)),
            "tick": WakingSubscriber(session, keys.clock_tick(fleet)),
            "leader": WakingSubscriber(session, keys.leader_state(fleet)),
            "proximity": WakingSubscriber(session, keys.proximity(fleet)),
        }
        self._neighbour_subs: dict[int, WakingSubscriber] = {}
        block = zenoh.CongestionControl.BLOCK  # lockstep must not lose a message
        self._state_pub = session.declare_publisher(
            keys.vehicle_state(fleet, vid), congestion_control=block
        )
        self._done_pub = session.declare_publisher(
            keys.tick_done(fleet, vid), congestion_control=block
        )

    # --- receiving ---------------------------------------------------------
    def _drain(self, name: str, sub: WakingSubscriber, type_: type[Any]) -> list[Any]:
        out: list[Any] = []
        for data in sub.drain():
            try:
                out.append(payloads.decode(data, type_))
            except payloads.PayloadError:
                self.rejected[name] += 1
        return out

    def fds(self) -> list[int]:
        """File descriptors that become readable when something arrives."""
        return [s.fileno() for s in (*self._subs.values(), *self._neighbour_subs.values())]

    def poll(self) -> None:
        """Take in everything that arrived since the last call (non-blocking)."""
        for cfg in self._drain("config", self._subs["config"], payloads.ScenarioConfig):
            try:
                scn = load_scenario_text(
                    cfg.toml_text, Path(f"<zenoh {self.fleet} config>"), with_obstacles=False
                )
            except ScenarioError:
                self.rejected["config"] += 1
                continue
            if scn.n_vehicles < self.vid:
                self.rejected["config"] += 1
                continue
            self.scenario, self.method = scn, cfg.method
            self.obstacle_names = cfg.obstacle_names
            self._subscribe_neighbours(scn)
        for mesh in self._drain("mesh", self._subs["mesh"], payloads.ObstacleMesh):
            self.meshes[mesh.name] = mesh
            self._obstacles = None
        for poses in self._drain("poses", self._subs["poses"], payloads.ObstaclePoses):
            self.poses = poses
            self._obstacles = None
        self.ticks.extend(self._drain("tick", self._subs["tick"], payloads.ClockTick))
        for arrived_mono_s, data in self._subs["leader"].drain_stamped():
            try:
                ls = payloads.decode(data, payloads.LeaderState)
            except payloads.PayloadError:
                self.rejected["leader"] += 1
                continue
            self.leader = ls
            self.leader_arrivals.append((arrived_mono_s, ls))
        for px in self._drain("proximity", self._subs["proximity"], payloads.Proximity):
            self.proximity = px
        for j, sub in self._neighbour_subs.items():
            for st in self._drain(f"vehicle/{j}", sub, payloads.VehicleState):
                if st.vid != j:
                    self.rejected[f"vehicle/{j}"] += 1
                    continue
                self.neighbour_states[j][st.tick] = st
                self.latest_neighbour[j] = st
                old = [k for k in self.neighbour_states[j] if k < st.tick - 50]
                for k in old:
                    del self.neighbour_states[j][k]

    def _subscribe_neighbours(self, scn: Scenario) -> None:
        wanted = {j + 1 for j, _ in scn.topology.in_neighbours(self.vid - 1)}
        for j in list(self._neighbour_subs):
            if j not in wanted:
                self._neighbour_subs.pop(j).undeclare()
        for j in sorted(wanted - set(self._neighbour_subs)):
            self._neighbour_subs[j] = WakingSubscriber(
                self.session, keys.vehicle_state(self.fleet, j)
            )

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

    def publish_done(self, tick: int) -> None:
        self._done_pub.put(payloads.encode(payloads.TickDone(vid=self.vid, tick=tick)))

    def close(self) -> None:
        for sub in [*self._subs.values(), *self._neighbour_subs.values()]:
            sub.undeclare()

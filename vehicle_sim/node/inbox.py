"""What a vehicle knows of its fleet from zenoh, as values: the scenario, the
obstacles (mesh data and motion), the leader, the proximity feed, its
in-neighbours' states and the lockstep clock ticks.

Pure: `FleetInbox.take(tag, arrived_mono_s, data)` decodes one sample (through
protocol.payloads) into the inbox's state; the zenoh shell
(vehicle_sim.node.fleet_link) feeds it and owns the subscriptions. A payload
that cannot be used is counted per tag in `rejected` and dropped, the last
good value kept; `take_all` is the input boundary: a sample whose handling
raises anything else is counted and logged there (protocol.faults) and the
vehicle flies on. Tested without sockets (tests/unit/test_fleet_inbox.py).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from protocol import payloads
from protocol.faults import InputFaults
from world.obstacles import Obstacle, ObstacleMotion
from world.scenario import Scenario, ScenarioError, load_scenario_text


class FleetInbox:
    def __init__(self, fleet: str, vid: int, faults: InputFaults, lockstep: bool = False) -> None:
        self.fleet, self.vid, self.lockstep = fleet, vid, lockstep
        self.faults = faults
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

    def take_all(self, items: Iterable[tuple[str, float, bytes]]) -> None:
        """Take in samples (tag, arrival CLOCK_MONOTONIC s, payload bytes): the
        input boundary (see the module docstring)."""
        for tag, arrived_mono_s, data in items:
            try:
                self.take(tag, arrived_mono_s, data)
            except payloads.PayloadError:
                self.rejected[tag] += 1
            except Exception as exc:  # the boundary: one sample, never the vehicle
                self.rejected[tag] += 1
                self.faults.failed(f"zenoh {tag}", exc)

    def take(self, tag: str, arrived_mono_s: float, data: bytes) -> None:
        """One sample; raises PayloadError for one that cannot be used."""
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
            self._take_neighbour(tag, data)
        elif tag == "config":
            self._take_config(tag, data)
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
        elif tag == "tick":
            self.ticks.append(payloads.decode(data, payloads.ClockTick))
        else:
            self.rejected[tag] += 1  # a tag nobody subscribed to

    def _take_neighbour(self, tag: str, data: bytes) -> None:
        j = int(tag.removeprefix("vehicle/"))
        st = payloads.decode(data, payloads.VehicleState)
        if st.vid != j:
            self.rejected[tag] += 1
            return
        self.latest_neighbour[j] = st

    def _take_config(self, tag: str, data: bytes) -> None:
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

    def wanted_neighbours(self) -> set[int]:
        """The in-neighbours whose states this vehicle needs (real time; the
        lockstep ClockTick carries them)."""
        if self.lockstep or self.scenario is None:
            return set()
        return {j + 1 for j, _ in self.scenario.topology.in_neighbours(self.vid - 1)}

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
                    ob = Obstacle(name, np.asarray(vertices), np.asarray(faces), motion)
                    built.append(ob.prepared())
                except ValueError:
                    self.rejected[f"mesh/{name}"] += 1
            order = list(self.obstacle_names)  # the scenario file's order
            built = [o for o in built if o.name in order]
            built.sort(key=lambda o: order.index(o.name))
            self._obstacles = tuple(built)
        return self._obstacles

"""The ground station's zenoh side: the router it runs, what it publishes to
the fleet (the world: scenario, meshes, poses; the clock tick in lockstep; the
leader and the proximity feed in real time) and the vehicles' states it reads.

`StationBus.open(plan, fleet, obstacle_names)` opens the router session and
declares everything; the constructor takes what `open` made, so a station can
be built in a test around a fake bus with the same methods (tests/unit).
Payloads are built and checked by protocol.payloads; this module only moves
their bytes.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any

import zenoh

from protocol import keys, payloads
from protocol.ports import PortPlan
from protocol.session import Mailbox, open_session, router_config


class StationBus:
    def __init__(
        self,
        session: Any,
        fleet: str,
        pubs: dict[str, Any],
        mesh_pubs: dict[str, Any],
        mailbox: Mailbox,
    ) -> None:
        self.session, self.fleet = session, fleet
        self.pubs, self.mesh_pubs, self.mailbox = pubs, mesh_pubs, mailbox

    @classmethod
    def open(cls, plan: PortPlan, fleet: str, obstacle_names: Sequence[str]) -> StationBus:
        """The router on the plan's zenoh endpoint, every publisher and the
        subscription to the vehicles' states."""
        session: zenoh.Session = open_session(router_config([plan.zenoh_listen_endpoint]))
        block = zenoh.CongestionControl.BLOCK  # never drop these
        pubs = {
            "config": session.declare_publisher(keys.scenario_config(fleet), congestion_control=block),
            "poses": session.declare_publisher(keys.obstacle_poses(fleet), congestion_control=block),
            "tick": session.declare_publisher(keys.clock_tick(fleet), congestion_control=block),
            "leader": session.declare_publisher(keys.leader_state(fleet)),
            "proximity": session.declare_publisher(keys.proximity(fleet)),
        }
        mesh_pubs = {
            name: session.declare_publisher(keys.obstacle_mesh(fleet, name), congestion_control=block)
            for name in obstacle_names
        }
        mailbox = Mailbox(session)
        mailbox.subscribe("state", keys.vehicle_state_any(fleet))
        return cls(session, fleet, pubs, mesh_pubs, mailbox)

    # --- publishing -------------------------------------------------------------------
    def put(self, what: str, payload: Any) -> None:
        """Publish one payload on "config", "poses", "tick", "leader" or "proximity"."""
        self.pubs[what].put(payloads.encode(payload))

    def put_mesh(self, mesh: payloads.ObstacleMesh) -> None:
        self.mesh_pubs[mesh.name].put(payloads.encode(mesh))

    # --- the vehicles' states ---------------------------------------------------------
    def poll_states(self, n_vehicles: int) -> None:
        """Real time: take the states as polled samples (a ring of eight per
        vehicle), so no thread of ours wakes per state; lockstep waits on each."""
        self.mailbox.subscribe(
            "state", keys.vehicle_state_any(self.fleet), polled=True, slots=8 * n_vehicles
        )

    def drain(self) -> list[tuple[str, float, bytes]]:
        return self.mailbox.drain()

    def wait(self, timeout_s: float) -> list[tuple[str, float, bytes]]:
        return self.mailbox.wait(timeout_s)

    def fileno(self) -> int:
        return self.mailbox.fileno()

    def close(self) -> None:
        self.mailbox.close()
        with contextlib.suppress(Exception):
            self.session.close()

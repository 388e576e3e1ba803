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

What arrives is taken in by the pure `FleetInbox` (vehicle_sim.node.inbox):
every payload is decoded by protocol.payloads, anything malformed is counted
per key and dropped, and the last good value is kept.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import zenoh

from protocol import keys, payloads
from protocol.faults import InputFaults
from protocol.impair import Impairment
from protocol.session import Mailbox
from vehicle_sim.node.inbox import FleetInbox


class FleetLink:
    def __init__(
        self,
        session: zenoh.Session,
        fleet: str,
        vid: int,
        faults: InputFaults,
        impairment: Impairment | None = None,
        lockstep: bool = False,
    ) -> None:
        """`impairment`: drop and delay what arrives (protocol.impair; None:
        clean). `lockstep`: the clock ticks instead of the real-time feeds."""
        self.session, self.fleet, self.vid = session, fleet, vid
        self.lockstep = lockstep
        self.inbox = FleetInbox(fleet, vid, faults, lockstep)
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
        self.inbox.take_all(self.mailbox.drain())
        wanted = self.inbox.wanted_neighbours()
        if wanted != self._neighbours:
            self._subscribe_neighbours(wanted)

    def _subscribe_neighbours(self, wanted: set[int]) -> None:
        for j in self._neighbours - wanted:
            self.mailbox.unsubscribe(f"vehicle/{j}")
        for j in sorted(wanted - self._neighbours):
            self.mailbox.subscribe(
                f"vehicle/{j}", keys.vehicle_state(self.fleet, j), polled=True
            )  # samples, like the proximity feed
        self._neighbours = wanted

    # --- publishing ----------------------------------------------------------
    def publish_state(self, st: payloads.VehicleState) -> None:
        self._state_pub.put(payloads.encode(st))

    def close(self) -> None:
        self.on_tick = None
        if self._tick_sub is not None:
            with contextlib.suppress(Exception):
                self._tick_sub.undeclare()
        self.mailbox.close()

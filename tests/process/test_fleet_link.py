"""A vehicle's zenoh side on real sessions (loopback router, multicast off):
it subscribes to what its clock needs, and garbage on the real-time keys
(leader, proximity, its neighbour's state) is counted and dropped while the
last good value is kept. The lockstep keys are fuzzed in a whole flight
(tests/test_fuzz.py)."""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable, Iterator

import msgspec
import pytest
import zenoh
from sitl import ROOT

from protocol import keys, payloads
from protocol.faults import InputFaults
from protocol.ports import PortPlan, free_port_offset
from protocol.session import Mailbox, client_config, open_session, router_config
from vehicle_sim.node.fleet_link import FleetLink


def _faults() -> InputFaults:
    return InputFaults("test", print, time.monotonic)


SCENARIO = ROOT / "world" / "scenarios" / "paper-dynamic.toml"


@pytest.fixture()
def sessions() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    plan = PortPlan(free_port_offset(4))
    router = open_session(router_config([plan.zenoh_endpoint]))
    client = open_session(lambda: client_config([plan.zenoh_endpoint]), retry_for_s=10.0)
    yield router, client
    client.close()
    router.close()


def _until(cond: Callable[[], bool], fl: FleetLink, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)
        fl.poll()


def _put_until(
    router: zenoh.Session, puts: list[tuple[str, bytes]], cond: Callable[[], bool], fl: FleetLink
) -> None:
    """Publish `puts` again every 0.2 s until `cond`: a subscription just
    declared may not have reached the router yet (the ground station, too,
    republishes the world until the fleet has it)."""
    deadline = time.monotonic() + 10.0
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        for key, data in puts:
            router.put(key, data)
        for _ in range(20):
            time.sleep(0.01)
            fl.poll()
            if cond():
                return


def _config() -> bytes:
    return payloads.encode(
        payloads.ScenarioConfig(
            toml_text=SCENARIO.read_text(encoding="utf-8"),
            method="proposed",
            obstacle_names=(),
        )
    )


def _state(vid: int, tick: int) -> payloads.VehicleState:
    return payloads.VehicleState(
        vid=vid,
        t_s=tick * 0.01,
        tick=tick,
        agent_pos_enu_m=(1.0, 2.0, 3.0),
        agent_vel_enu_mps=(0.0, 0.0, 0.0),
        pos_enu_m=(1.0, 2.0, 3.0),
        vel_enu_mps=(0.0, 0.0, 0.0),
        q_wxyz=(1.0, 0.0, 0.0, 0.0),
        armed=True,
        landed=False,
        mode="Mission",
    )


def test_realtime_keys_refuse_garbage_and_keep_the_last_good_value(
    sessions: tuple[zenoh.Session, zenoh.Session],
) -> None:
    router, client = sessions
    fleet = "fleetlink"
    fl = FleetLink(client, fleet, 1, _faults())
    assert "tick" not in fl.mailbox.tags()  # real time: no clock ticks
    _put_until(
        router, [(keys.scenario_config(fleet), _config())], lambda: fl.inbox.scenario is not None, fl
    )
    assert "vehicle/2" in fl.mailbox.tags()  # paper-dynamic: vehicle 1 hears vehicle 2
    time.sleep(0.3)  # the new subscription reaches the router
    good_leader = payloads.LeaderState(
        t_s=1.0, pos_enu_m=(0.6, 0.0, 2.0), vel_enu_mps=(0.6, 0.1, 0.0), acc_enu_mps2=(0, 0, 0)
    )
    good = [
        (keys.leader_state(fleet), payloads.encode(good_leader)),
        (keys.vehicle_state(fleet, 2), payloads.encode(_state(2, 5))),
    ]
    _put_until(router, good, lambda: fl.inbox.leader is not None and 2 in fl.inbox.latest_neighbour, fl)
    enc = msgspec.msgpack.encode
    nan_leader = enc(
        {
            "type": "LeaderState",
            "schema": 1,
            "t_s": 2.0,
            "pos_enu_m": [math.nan, 0.0, 2.0],
            "vel_enu_mps": [0.0, 0.0, 0.0],
            "acc_enu_mps2": [0.0, 0.0, 0.0],
        }
    )
    garbage = [b"", b"\xc1\xff", enc([1, 2, 3]), nan_leader]
    for data in garbage:
        router.put(keys.leader_state(fleet), data)
        router.put(keys.proximity(fleet), data)
        router.put(keys.vehicle_state(fleet, 2), data)
    # vehicle 3 claiming to be vehicle 2 on vehicle 2's key
    router.put(keys.vehicle_state(fleet, 2), payloads.encode(_state(3, 6)))
    n = len(garbage)
    _until(
        lambda: (
            fl.inbox.rejected["leader"] == n
            and fl.inbox.rejected["proximity"] == n
            and fl.inbox.rejected["vehicle/2"] == n + 1
        ),
        fl,
    )
    assert fl.inbox.leader == good_leader
    assert fl.inbox.latest_neighbour[2] == _state(2, 5)
    assert fl.inbox.proximity is None


def test_lockstep_subscribes_to_the_clock_only(
    sessions: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """No real-time feeds; each ClockTick goes straight to `on_tick`."""
    router, client = sessions
    fl = FleetLink(client, "fleetlock", 1, _faults(), lockstep=True)
    got: list[bytes] = []
    fl.on_tick = got.append
    _put_until(
        router,
        [(keys.scenario_config("fleetlock"), _config())],
        lambda: fl.inbox.scenario is not None,
        fl,
    )
    assert sorted(fl.mailbox.tags()) == ["config", "mesh", "poses"]
    time.sleep(0.3)  # the subscriptions reach the router
    router.put(keys.leader_state("fleetlock"), b"not for a lockstep vehicle")
    router.put(keys.clock_tick("fleetlock"), b"tick 0")
    _until(lambda: got == [b"tick 0"], fl)
    assert fl.inbox.rejected == {} and fl.inbox.leader is None
    fl.close()


def test_polled_subscription_is_taken_by_drain_keeps_the_newest_and_wakes_nothing(
    sessions,
) -> None:
    """Mailbox.subscribe(polled=True): samples wait in zenoh's ring until drain();
    a full ring drops the oldest; the pipe that wakes select() stays quiet."""
    router, client = sessions
    box = Mailbox(client)
    try:
        box.subscribe("s", "test/polled", polled=True, slots=4)
        box.subscribe("c", "test/called")
        pub_s = router.declare_publisher("test/polled")
        pub_c = router.declare_publisher("test/called")
        time.sleep(0.5)  # the subscriptions reach the router
        for k in range(10):
            pub_s.put(bytes([k]))
        pub_c.put(b"called")
        deadline = time.monotonic() + 10.0
        while not select.select([box.fileno()], [], [], 0.1)[0]:
            assert time.monotonic() < deadline, "the called-back sample never woke the pipe"
        time.sleep(0.3)  # the polled samples have arrived too
        got = box.drain()
        assert [(tag, data) for tag, _, data in got] == [
            ("c", b"called"),
            *(("s", bytes([k])) for k in range(6, 10)),
        ]
        assert all(math.isfinite(t) for _, t, _ in got)
        for k in range(3):
            pub_s.put(bytes([20 + k]))
        time.sleep(0.3)
        assert not select.select([box.fileno()], [], [], 0.0)[0]  # polled: no wake-up
        assert [data for _, _, data in box.drain()] == [b"\x14", b"\x15", b"\x16"]
        assert box.drain() == []
        box.unsubscribe("s")
        assert box.tags() == ["c"]
    finally:
        box.close()


def test_the_world_may_arrive_in_any_order(
    sessions: tuple[zenoh.Session, zenoh.Session],
) -> None:
    """Meshes and poses before the scenario (a lossy link lost the first
    scenario message): the obstacles the control loop asked for meanwhile do
    not stay cached once the scenario names them."""
    from gcs.station import initial_poses
    from world.scenario import load_scenario

    router, client = sessions
    fleet = "worldorder"
    scn = load_scenario(str(SCENARIO))
    names = tuple(o.name for o in scn.obstacles)
    assert len(names) >= 2
    fl = FleetLink(client, fleet, 1, _faults())
    meshes = [
        (
            keys.obstacle_mesh(fleet, o.name),
            payloads.encode(payloads.obstacle_mesh_from_arrays(o.name, o.vertices_m, o.faces)),
        )
        for o in scn.obstacles
    ]
    poses = initial_poses(scn)  # as the ground station publishes them
    world = [*meshes, (keys.obstacle_poses(fleet), payloads.encode(poses))]
    _put_until(router, world, lambda: len(fl.inbox.meshes) == len(names) and fl.inbox.poses is not None, fl)
    assert fl.inbox.obstacles() == ()  # no scenario yet: it names no obstacle
    assert not fl.inbox.ready()
    config = payloads.ScenarioConfig(
        toml_text=SCENARIO.read_text(encoding="utf-8"), method="proposed", obstacle_names=names
    )
    _put_until(
        router,
        [(keys.scenario_config(fleet), payloads.encode(config))],
        lambda: fl.inbox.scenario is not None,
        fl,
    )
    assert fl.inbox.ready()
    assert tuple(o.name for o in fl.inbox.obstacles()) == names

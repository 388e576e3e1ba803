"""zenoh key expressions: layout, validation, zenoh's own acceptance and matching."""

from __future__ import annotations

from pathlib import Path

import pytest
import zenoh

from protocol import keys

ROOT = Path(__file__).resolve().parents[2]
FLEET = "alpha-1"


def all_concrete(fleet: str) -> list[str]:
    return [
        keys.leader_state(fleet),
        keys.vehicle_state(fleet, 1),
        keys.vehicle_state(fleet, 250),
        keys.scenario_config(fleet),
        keys.proximity(fleet),
        keys.obstacle_mesh(fleet, "rock"),
        keys.obstacle_poses(fleet),
        keys.clock_tick(fleet),
    ]


def all_wildcards(fleet: str) -> list[str]:
    return [keys.vehicle_state_any(fleet), keys.obstacle_mesh_any(fleet)]


def test_layout_is_the_documented_one() -> None:
    assert keys.leader_state(FLEET) == "swarm/alpha-1/leader/state"
    assert keys.vehicle_state(FLEET, 3) == "swarm/alpha-1/vehicle/3/state"
    assert keys.vehicle_state_any(FLEET) == "swarm/alpha-1/vehicle/*/state"
    assert keys.scenario_config(FLEET) == "swarm/alpha-1/scenario/config"
    assert keys.proximity(FLEET) == "swarm/alpha-1/proximity"
    assert keys.obstacle_mesh(FLEET, "arch_2") == "swarm/alpha-1/obstacle/mesh/arch_2"
    assert keys.obstacle_mesh_any(FLEET) == "swarm/alpha-1/obstacle/mesh/*"
    assert keys.obstacle_poses(FLEET) == "swarm/alpha-1/obstacle/poses"
    assert keys.clock_tick(FLEET) == "swarm/alpha-1/clock/tick"


def test_zenoh_accepts_every_key_as_canonical() -> None:
    for key in all_concrete(FLEET) + all_wildcards(FLEET):
        ke = zenoh.KeyExpr(key)
        assert str(ke) == key
        assert str(zenoh.KeyExpr.autocanonize(key)) == key


def test_wildcards_intersect_exactly_their_concrete_keys() -> None:
    pairs = {
        keys.vehicle_state_any(FLEET): {
            keys.vehicle_state(FLEET, 1),
            keys.vehicle_state(FLEET, 250),
        },
        keys.obstacle_mesh_any(FLEET): {keys.obstacle_mesh(FLEET, "rock")},
    }
    for wildcard, members in pairs.items():
        w = zenoh.KeyExpr(wildcard)
        for key in all_concrete(FLEET):
            assert w.intersects(zenoh.KeyExpr(key)) == (key in members), (wildcard, key)
            assert w.includes(zenoh.KeyExpr(key)) == (key in members), (wildcard, key)


def test_two_fleets_never_intersect() -> None:
    for a in all_concrete("red") + all_wildcards("red"):
        for b in all_concrete("blue") + all_wildcards("blue"):
            assert not zenoh.KeyExpr(a).intersects(zenoh.KeyExpr(b))


def test_one_vehicle_subtree_holds_all_it_publishes() -> None:
    subtree = zenoh.KeyExpr(f"swarm/{FLEET}/vehicle/5/**")
    assert subtree.includes(zenoh.KeyExpr(keys.vehicle_state(FLEET, 5)))
    assert not subtree.intersects(zenoh.KeyExpr(keys.vehicle_state(FLEET, 50)))


@pytest.mark.parametrize(
    "fleet",
    ["", "A", "Alpha", "a b", "a/b", "a*", "a$b", "é", "x" * 33, "a.b", None, 3],
)
def test_bad_fleet_names_are_refused(fleet: object) -> None:
    with pytest.raises(ValueError, match="fleet"):
        keys.leader_state(fleet)  # type: ignore[arg-type]


def test_fleet_name_limits() -> None:
    assert keys.clock_tick("x" * 32) == f"swarm/{'x' * 32}/clock/tick"
    assert keys.clock_tick("0") == "swarm/0/clock/tick"
    assert keys.clock_tick("a_b-c9") == "swarm/a_b-c9/clock/tick"


@pytest.mark.parametrize("vid", [0, -1, 251, 1000, True, 1.0, "3", None])
def test_bad_vehicle_ids_are_refused(vid: object) -> None:
    with pytest.raises(ValueError, match="vehicle id"):
        keys.vehicle_state(FLEET, vid)  # type: ignore[arg-type]


def test_obstacle_names() -> None:
    assert keys.obstacle_mesh(FLEET, "o" * 64).endswith("/" + "o" * 64)
    for bad in ["", "o" * 65, "Rock", "a/b", "*", "**", "a b"]:
        with pytest.raises(ValueError, match="obstacle"):
            keys.obstacle_mesh(FLEET, bad)


def test_parse_vehicle_id() -> None:
    for vid in (1, 9, 10, 99, 100, 250):
        assert keys.parse_vehicle_id(keys.vehicle_state(FLEET, vid)) == vid
        assert keys.parse_vehicle_id(keys.vehicle_state("other", vid)) == vid
        assert keys.parse_vehicle_id(zenoh.KeyExpr(keys.vehicle_state(FLEET, vid))) == vid
    for key in [
        keys.vehicle_state_any(FLEET),
        keys.clock_tick(FLEET),
        "swarm/alpha-1/vehicle/3/tick_done",
        keys.leader_state(FLEET),
        keys.obstacle_mesh(FLEET, "rock"),
        "swarm/alpha-1/vehicle/0/state",
        "swarm/alpha-1/vehicle/251/state",
        "swarm/alpha-1/vehicle/007/state",
        "swarm/alpha-1/vehicle/3/state/extra",
        "swarm/alpha-1/vehicle/3/pose",
        "swarm/Alpha/vehicle/3/state",
        "prefix/swarm/alpha-1/vehicle/3/state",
        "",
    ]:
        assert keys.parse_vehicle_id(key) is None, key



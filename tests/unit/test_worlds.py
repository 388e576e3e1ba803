"""Generated worlds, escape paths and concave traps (pure core). The whole
flights of generated worlds and of the U-cup are tests/process/test_safety_flights.py."""

from __future__ import annotations

import math

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from world_cases import load_world

from vehicle_sim.formation.topology import formation_decay_per_s
from world import shapes
from world.generate import Distribution, generate_world
from world.obstacles import Obstacle, ObstacleMotion
from world.paths import PathParams, in_sight, plan_path


@settings(
    max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.integers(0, 10_000), st.integers(0, 50))
def test_generated_worlds_load_start_safe_and_end_reachable(tmp_path, seed, index):
    world = generate_world(seed, index)
    assert generate_world(seed, index).toml_text == world.toml_text  # deterministic
    scn = load_world(world, tmp_path / f"{seed}-{index}")
    assert 3 <= scn.n_vehicles <= 12
    assert 1 <= len(scn.obstacles) <= 8
    dist = Distribution()
    assert scn.duration_s <= dist.obstacle_window_s + dist.settle_s
    for ob in scn.obstacles:
        assert math.hypot(*ob.motion.vel_enu_mps) <= 0.5 + 1e-9
        for p in scn.initial_enu_m:
            hit = ob.nearest_enu(0.0, *p, max_distance_m=2.0)
            assert hit is None or hit[1] >= 2.0, f"{ob.name} too near a start"
        t_end = scn.duration_s
        x0 = scn.leader.at(t_end).pos_enu_m
        for off in scn.schedule.offsets_at(t_end):
            slot = (x0[0] + off[0], x0[1] + off[1], x0[2] + off[2])
            hit = ob.nearest_enu(t_end, *slot, max_distance_m=1.5)
            assert hit is None or hit[1] >= 1.5, f"a final slot is not clear of {ob.name}"
    topo = scn.topology  # the law itself settles within the world's settling time
    decay = formation_decay_per_s(topo.leader_weights, topo.adjacency, scn.formation.beta)
    assert decay >= dist.min_decay_per_s




def _pen() -> list[Obstacle]:
    """A cup whose opening faces -x, bottom at x = 2, arms to x = -2."""
    v, f = shapes.u_cup(4.0, 4.0, 0.3, 4.0)
    return [Obstacle("cup", v, f, ObstacleMotion((0.0, 0.0, 0.0)))]


def test_path_out_of_a_cup_leads_around_it_and_keeps_its_clearance():
    obstacles = _pen()
    start, goal = (1.2, 0.0, 2.0), (6.0, 0.0, 2.0)
    assert not in_sight(obstacles, 0.0, start, goal, 0.35)
    res = plan_path(obstacles, 0.0, start, goal, 0.35)
    assert res.reached and res.reason == ""
    assert res.waypoints_enu_m[0] == start and res.waypoints_enu_m[-1] == goal
    for p in res.waypoints_enu_m[1:-1]:
        hit = obstacles[0].nearest_enu(0.0, *p)
        assert hit is not None and hit[1] >= 0.35
    xs = np.array([p[0] for p in res.waypoints_enu_m])
    assert xs.min() < -2.0 or max(p[2] for p in res.waypoints_enu_m) > 4.0  # out, then round


def test_a_vehicle_held_in_a_narrow_slot_is_not_boxed_in():
    """Between two walls 0.8 m apart the vehicle is 0.4 m from each (the filter
    keeps D = 0.35 m), nearer than a free cell's clearance (0.45 m) everywhere in
    the slot: it used to find no free cell next to it and stay. A cell at least as
    clear as the start counts as free, so the path leads out, never nearer a wall
    than the vehicle already is. (Half a cell nearer than that, tried too, let
    the escape run close along walls: in a 200-world sweep, 1 contact and 4 zone
    entries where this rule has none.)"""
    v, f = shapes.merge(
        shapes.prism(shapes.rectangle(0.0, 0.7, 4.0, 0.6), 0.0, 4.0),
        shapes.prism(shapes.rectangle(0.0, -0.7, 4.0, 0.6), 0.0, 4.0),
    )
    walls = [Obstacle("slot", v, f, ObstacleMotion((0.0, 0.0, 0.0)))]
    start, goal = (0.0, 0.0, 2.0), (5.0, 0.0, 2.0)
    assert walls[0].nearest_enu(0.0, *start)[1] == pytest.approx(0.4)
    res = plan_path(walls, 0.0, start, goal, 0.35)
    assert res.reached and "boxed in" not in res.reason
    for p in res.waypoints_enu_m:
        hit = walls[0].nearest_enu(0.0, *p)
        assert hit is None or hit[1] >= 0.4 - 1e-9


def test_path_search_says_why_when_it_stops_short():
    res = plan_path(
        _pen(),
        0.0,
        (1.2, 0.0, 2.0),
        (6.0, 0.0, 2.0),
        0.35,
        PathParams(max_expansions_flat=20, max_expansions=20),
    )
    assert not res.reached and "no path within" in res.reason
    # the path heads for the reachable cell nearest the goal, never farther than the start
    assert math.dist(res.waypoints_enu_m[-1], (6.0, 0.0, 2.0)) <= math.dist(
        (1.2, 0.0, 2.0), (6.0, 0.0, 2.0)
    )


def test_in_sight_in_open_space():
    assert in_sight(_pen(), 0.0, (-5.0, 5.0, 2.0), (5.0, 5.0, 2.0), 0.35)

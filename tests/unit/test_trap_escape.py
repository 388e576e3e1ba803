"""Getting out of concave traps (pure core): a trapped neighbour drags no one, the
escape flies at its speed along the whole path, and a vehicle squeezed between an
obstacle and its neighbours gives way on the pair constraints, not the obstacle's."""

from __future__ import annotations

import math

import hypothesis.strategies as st
from hypothesis import assume, given, settings

from vehicle_sim.core.barriers import SafetyParams, SurfacePoint, least_violating, safe_accel
from vehicle_sim.core.qp import project
from vehicle_sim.formation.law import AgentState, LeaderState, step_agent
from vehicle_sim.formation.trap import (
    ESCAPE_SPEED_MPS,
    LOOKAHEAD_M,
    NEIGHBOUR_DRAG_M,
    bound_neighbours,
    carrot,
    escape_accel,
)

A_MAX = 5.0
DT = 0.01
coord = st.floats(-20.0, 20.0)
vec = st.tuples(coord, coord, coord)
small = st.tuples(*[st.floats(-3.0, 3.0)] * 3)


@settings(max_examples=200, deadline=None)
@given(vec, small, st.lists(st.tuples(vec, small, small, st.booleans()), min_size=1, max_size=6))
def test_a_trapped_neighbour_counts_near_its_slot_and_the_others_as_they_are(
    leader_pos, leader_vel, rows
):
    leader = LeaderState(leader_pos, leader_vel, (0.0, 0.0, 0.0))
    neighbours = [(1.0, AgentState(p, v), off) for p, v, off, _ in rows]
    trapped = [t for *_, t in rows]
    out = bound_neighbours(neighbours, leader, trapped)
    assert len(out) == len(neighbours)
    for (w, before, off), (w2, after, off2), held in zip(neighbours, out, trapped, strict=True):
        assert (w2, off2) == (w, off)
        slot = tuple(a + b for a, b in zip(leader_pos, off, strict=True))
        dev = math.dist(before.pos_enu_m, slot)
        if not held or dev <= NEIGHBOUR_DRAG_M:
            assert after == before  # as the paper's law has it
            continue
        assert math.dist(after.pos_enu_m, slot) <= NEIGHBOUR_DRAG_M * (1 + 1e-9)
        # moved toward its slot along the line to it, by exactly what exceeds the bound
        moved = math.dist(after.pos_enu_m, before.pos_enu_m)
        assert math.isclose(moved, dev - NEIGHBOUR_DRAG_M, rel_tol=1e-6, abs_tol=1e-9)
        f = NEIGHBOUR_DRAG_M / dev
        for k in range(3):
            assert math.isclose(
                after.vel_enu_mps[k] - leader_vel[k],
                f * (before.vel_enu_mps[k] - leader_vel[k]),
                abs_tol=1e-9,
            )


def test_without_a_leader_or_a_flag_nothing_changes():
    n = [(1.0, AgentState((9.0, 0.0, 2.0), (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0))]
    leader = LeaderState((0.0, 0.0, 2.0), (0.5, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert bound_neighbours(n, None, [True]) == n
    assert list(bound_neighbours(n, leader, [False])) == n
    assert list(bound_neighbours(n, leader, [])) == n


@given(st.floats(6.0, 40.0), st.integers(1, 4))
def test_the_escape_flies_at_its_speed_along_the_path_and_stops_at_its_end(length, turns):
    """The carrot runs LOOKAHEAD_M ahead, yet the speed is set by what is left of
    the path (it used to be 1.5 x the carrot's distance: 1.2 m/s on every path)."""
    leg = length / turns
    path, here = [(0.0, 0.0, 2.0)], (0.0, 0.0, 2.0)
    for k in range(turns):  # a staircase of right angles
        here = (here[0] + leg, here[1], 2.0) if k % 2 == 0 else (here[0], here[1] + leg, 2.0)
        path.append(here)
    wps, agent, top = tuple(path), AgentState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0)), 0.0
    for _ in range(int((length / 1.0 + 10.0) / DT)):
        target, wps, left_m = carrot(wps, agent.pos_enu_m, LOOKAHEAD_M)
        u = escape_accel(
            agent.pos_enu_m, agent.vel_enu_mps, target, (0.0, 0.0, 0.0), A_MAX, left_m
        )
        agent = step_agent(agent, u, DT, 10.0)
        top = max(top, math.hypot(*agent.vel_enu_mps))
    if leg >= 12.0:  # room to speed up on a straight leg
        assert top > 0.9 * ESCAPE_SPEED_MPS, top
    assert top <= ESCAPE_SPEED_MPS * 1.05
    assert math.dist(agent.pos_enu_m, path[-1]) < 0.1  # there, and stopped
    assert math.hypot(*agent.vel_enu_mps) < 0.1


def test_the_carrot_leads_from_the_nearest_point_of_the_path_not_of_its_waypoints():
    path = ((0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (10.0, 4.0, 0.0))
    target, rest, left = carrot(path, (4.0, 0.5, 0.0), 0.8)
    assert target == (4.8, 0.0, 0.0) and rest == path  # on the first segment
    assert math.isclose(left, 0.5 + 6.0 + 4.0)
    target, rest, left = carrot(path, (9.8, 1.0, 0.0), 0.8)
    assert rest == path[1:] and math.isclose(target[1], 1.8) and math.isclose(left, 0.2 + 3.0)
    target, rest, left = carrot(path, (10.0, 6.0, 0.0), 0.8)  # past the end: used up
    assert rest == path[-1:] and target == path[-1] and math.isclose(left, 2.0)
    assert carrot((), (1.0, 2.0, 3.0), 0.8) == ((1.0, 2.0, 3.0), (), 0.0)


unit = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: math.hypot(*v) > 0.1)
row = st.tuples(unit, st.floats(-4.0, 4.0)).map(
    lambda r: (*(c / math.hypot(*r[0]) for c in r[0]), r[1])
)


@settings(max_examples=300, deadline=None)
@given(small, st.lists(row, min_size=1, max_size=3), st.lists(row, min_size=1, max_size=4))
def test_no_safe_command_gives_way_on_the_pairs_before_the_obstacles(u_law, hard, pairs):
    assume(project(u_law, hard + pairs, A_MAX) is None)  # infeasible together
    u = least_violating(u_law, hard, pairs, A_MAX)
    assert math.hypot(*u) <= A_MAX * (1 + 1e-6)
    if project(u_law, hard, A_MAX) is not None:  # the obstacles alone can be met: they are
        for a, b, c, d in hard:
            assert a * u[0] + b * u[1] + c * u[2] <= d + 1e-6


def test_squeezed_between_a_wall_and_a_neighbour_it_keeps_off_the_wall():
    """At 0.4 m from a wall (D = 0.35 m) with a neighbour closing from the other
    side faster than the pair barrier allows: no command meets both, and the one
    taken brakes against the neighbour's constraint, never into the wall."""
    p = SafetyParams()
    pos, vel = (0.0, 0.0, 2.0), (0.0, 0.0, 0.0)
    wall = [SurfacePoint((0.4, 0.0, 2.0), 0.4, (0.0, 0.0, 0.0))]
    neighbour = [((-0.7, 0.0, 2.0), (3.0, 0.0, 0.0))]
    out = safe_accel((0.0, 0.0, 0.0), pos, vel, wall, neighbour, 0.35, 0.67, A_MAX, p, DT)
    assert out.infeasible
    ux = out.accel_enu_mps2[0]
    # the wall's row alone: what it allows toward the wall from standstill at 0.05 m
    alone = safe_accel((A_MAX, 0.0, 0.0), pos, vel, wall, [], 0.35, 0.67, A_MAX, p, DT)
    assert ux <= alone.accel_enu_mps2[0] + 1e-6

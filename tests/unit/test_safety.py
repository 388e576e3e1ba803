"""The safety filter's QP and barriers (pure core): exact projection, and agents that
never cross D however hard the law pushes, against walls, concave corners and
each other."""

from __future__ import annotations

import math

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import assume, given, settings
from scipy.optimize import minimize

from vehicle_sim.core.barriers import (
    SafetyParams,
    SurfacePoint,
    hold_time_s,
    obstacle_reach_m,
    obstacle_row,
    pair_reach_m,
    pair_row,
    safe_accel,
)
from vehicle_sim.core.qp import project
from vehicle_sim.formation.law import AgentState, step_agent
from world import shapes
from world.contacts import sense, surface_points
from world.obstacles import Obstacle, ObstacleMotion

P = SafetyParams()
DT = 0.01
A_MAX = 5.0

unit = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: math.hypot(*v) > 0.1)
rows = st.lists(
    st.tuples(unit, st.floats(-3.0, 3.0)).map(
        lambda r: (*(c / math.hypot(*r[0]) for c in r[0]), r[1])
    ),
    min_size=1,
    max_size=6,
)
vec = st.tuples(*[st.floats(-4.0, 4.0)] * 3)


def _reference(u_hat, cons, u_max):
    """SLSQP on the same QP (None when it fails to converge)."""
    a = np.array([c[:3] for c in cons])
    b = np.array([c[3] for c in cons])
    uh = np.array(u_hat)
    res = minimize(
        lambda x: float(np.sum((x - uh) ** 2)),
        np.zeros(3),
        jac=lambda x: 2.0 * (x - uh),
        constraints=[
            {"type": "ineq", "fun": lambda x: b - a @ x, "jac": lambda x: -a},
            {"type": "ineq", "fun": lambda x: u_max**2 - x @ x, "jac": lambda x: -2.0 * x},
        ],
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 300},
    )
    ok = res.success and np.all(a @ res.x <= b + 1e-7) and res.x @ res.x <= u_max**2 + 1e-7
    return res.x if ok else None


@settings(max_examples=300, deadline=None)
@given(vec, rows)
def test_projection_is_feasible_and_matches_a_general_solver(u_hat, cons):
    u = project(u_hat, cons, A_MAX)
    ref = _reference(u_hat, cons, A_MAX)
    if u is None:
        assert ref is None, "a feasible problem was reported infeasible"
        return
    assert math.hypot(*u) <= A_MAX * (1 + 1e-9)
    for ax, ay, az, b in cons:
        assert ax * u[0] + ay * u[1] + az * u[2] <= b + 1e-7 * (1 + abs(b))
    if ref is not None:
        assert np.linalg.norm(np.array(u) - ref) < 1e-4
        # never farther from u_hat than the general solver's answer
        assert math.dist(u, u_hat) <= float(np.linalg.norm(ref - np.array(u_hat))) + 1e-6


def test_projection_keeps_a_feasible_command_and_reports_an_empty_set():
    assert project((1.0, 2.0, 0.5), [(1.0, 0.0, 0.0, 3.0)], A_MAX) == (1.0, 2.0, 0.5)
    # x >= 1 and x <= -1: nothing meets both
    assert project((0.0, 0.0, 0.0), [(-1.0, 0.0, 0.0, -1.0), (1.0, 0.0, 0.0, -1.0)], A_MAX) is None
    # x >= 6 is beyond the 5 m/s^2 ball
    assert project((0.0, 0.0, 0.0), [(-1.0, 0.0, 0.0, -6.0)], A_MAX) is None


def _fly(agent, surface_at, u_law, steps, others=()):
    """The agent under the filter; the smallest distance margin seen (d - D)."""
    worst = math.inf
    for _ in range(steps):
        pts = surface_at(agent.pos_enu_m)
        out = safe_accel(u_law, *agent, pts, others, 0.35, 0.67, A_MAX, P, DT)
        agent = step_agent(agent, out.accel_enu_mps2, DT, 4.0)
        worst = min(worst, *(s.distance_m - 0.35 for s in surface_at(agent.pos_enu_m)))
    return agent, worst


def _plane(x_wall: float):
    def at(p):
        return [SurfacePoint((x_wall, p[1], p[2]), x_wall - p[0], (0.0, 0.0, 0.0))]

    return at


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 4.0), st.floats(0.6, 6.0), st.floats(-1.0, 1.0))
def test_agent_driven_into_a_wall_at_full_thrust_never_crosses_d(speed, gap, side):
    """A wall at x = gap; the law pushes at 5 m/s^2 into it, the agent arrives at
    up to the 4 m/s limit: from any start that can still brake at a_b before D
    (the barrier's safe set, h >= 0), it stops before D."""
    assume(math.sqrt(2.0 * P.brake_mps2 * (gap - 0.35 - speed * DT)) >= speed)
    agent = AgentState((0.0, 0.0, 2.0), (speed, side, 0.0))
    _, worst = _fly(agent, _plane(gap), (A_MAX, 0.0, 0.0), 400)
    assert worst > -0.01


def test_two_agents_head_on_both_filtered_keep_their_separation():
    a = AgentState((0.0, 0.0, 2.0), (3.0, 0.0, 0.0))
    b = AgentState((4.0, 0.05, 2.0), (-3.0, 0.0, 0.0))
    closest = math.inf
    for _ in range(400):
        ua = safe_accel((A_MAX, 0.0, 0.0), *a, (), [tuple(b)], 0.35, 0.67, A_MAX, P, DT)
        ub = safe_accel((-A_MAX, 0.0, 0.0), *b, (), [tuple(a)], 0.35, 0.67, A_MAX, P, DT)
        a = step_agent(a, ua.accel_enu_mps2, DT, 4.0)
        b = step_agent(b, ub.accel_enu_mps2, DT, 4.0)
        closest = min(closest, math.dist(a.pos_enu_m, b.pos_enu_m))
    assert closest > 0.66


def _cup_obstacle() -> Obstacle:
    v, f = shapes.u_cup(3.0, 4.0, 0.3, 4.0)  # opening toward -x, bottom at x = 1.5
    return Obstacle("cup", v, f, ObstacleMotion((0.0, 0.0, 0.0)))


@pytest.mark.parametrize("push", [(A_MAX, 3.0, 0.0), (4.0, -3.0, 0.0), (0.0, A_MAX, 0.0)])
def test_agent_pushed_into_the_corner_of_a_cup_stays_out_of_both_walls(push):
    """The single nearest point flips between the bottom and the side wall of a
    concave cup; the probed faces keep both constraints."""
    cup = _cup_obstacle()
    assert not cup.convex
    agent = AgentState((-0.5, 0.0, 2.0), (0.0, 0.0, 0.0))
    n = math.hypot(*push)
    u_law = tuple(A_MAX * c / n for c in push)
    worst = math.inf
    for k in range(600):
        sensed = sense([cup], k * DT, agent.pos_enu_m, 3.0, [3.0])
        pts = surface_points(sensed, k * DT, *agent, u_law, P.probe_m)
        out = safe_accel(u_law, *agent, pts, (), 0.35, 0.67, A_MAX, P, DT)
        agent = step_agent(agent, out.accel_enu_mps2, DT, 4.0)
        hit = cup.nearest_enu(0.0, *agent.pos_enu_m)
        assert hit is not None
        worst = min(worst, hit[1])
    assert worst > 0.33, f"came within {worst:.3f} m of the cup (D = 0.35 m)"


def test_moving_obstacle_is_braked_for_relative_to_its_own_motion():
    """A wall approaching at 0.5 m/s: the agent backs away and keeps D."""
    worst = math.inf
    agent = AgentState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    for k in range(600):
        x_wall = 3.0 - 0.5 * k * DT
        pts = [SurfacePoint((x_wall, 0.0, 2.0), x_wall - agent.pos_enu_m[0], (-0.5, 0.0, 0.0))]
        out = safe_accel((0.0, 0.0, 0.0), *agent, pts, (), 0.35, 0.67, A_MAX, P, DT)
        agent = step_agent(agent, out.accel_enu_mps2, DT, 4.0)
        worst = min(worst, (3.0 - 0.5 * (k + 1) * DT) - agent.pos_enu_m[0])
    assert worst > 0.34


@given(st.floats(0.0, 8.0), st.sampled_from([DT, hold_time_s(A_MAX, DT, P)]) | st.floats(0.0, 0.6))
def test_beyond_its_reach_no_constraint_can_bind(closing, hold):
    """At the reach distance, b exceeds accel_max whichever way the agent closes
    (any hold time: a tick, the flight's hold_time_s, others)."""
    d = obstacle_reach_m(closing, 0.35, A_MAX, P, hold)
    pr = pair_reach_m(closing, 0.67, A_MAX, P, hold)
    for angle in np.linspace(0.0, math.pi, 13):
        v = (closing * math.cos(angle), closing * math.sin(angle), 0.0)
        row = obstacle_row(
            (0.0, 0.0, 0.0), v, SurfacePoint((d, 0.0, 0.0), d, (0, 0, 0)), 0.35, P, hold
        )
        assert row is not None and row[3] > A_MAX
        pair = pair_row((0.0, 0.0, 0.0), v, (pr, 0.0, 0.0), (0.0, 0.0, 0.0), 0.67, P, hold)
        assert pair is not None and pair[3] > A_MAX


def test_filter_leaves_a_safe_command_alone():
    out = safe_accel(
        (1.0, 0.0, 0.0),
        (0.0, 0.0, 2.0),
        (0.5, 0.0, 0.0),
        _plane(10.0)((0, 0, 2)),
        (),
        0.35,
        0.67,
        A_MAX,
        P,
        DT,
    )
    assert out.accel_enu_mps2 == (1.0, 0.0, 0.0) and not out.active and not out.infeasible


def test_no_safe_command_brakes_and_says_so():
    """Already inside D and closing fast: infeasible, braking against the motion."""
    pts = [SurfacePoint((0.3, 0.0, 2.0), 0.3, (0.0, 0.0, 0.0))]
    out = safe_accel(
        (A_MAX, 0.0, 0.0), (0.0, 0.0, 2.0), (4.0, 0.0, 0.0), pts, (), 0.35, 0.67, A_MAX, P, DT
    )
    assert out.infeasible and out.active
    assert out.accel_enu_mps2[0] < -0.99 * A_MAX  # braking at the limit, against the motion


def test_floor_keeps_an_agent_above_it_but_lets_it_take_off():
    agent = AgentState((0.0, 0.0, 1.5), (0.0, 0.0, -2.0))  # brakes within 0.8 m
    for _ in range(300):
        out = safe_accel((0.0, 0.0, -A_MAX), *agent, (), (), 0.35, 0.67, A_MAX, P, DT)
        agent = step_agent(agent, out.accel_enu_mps2, DT, 4.0)
        assert agent.pos_enu_m[2] > P.floor_m - 0.01
    ground = safe_accel(
        (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (), (), 0.35, 0.67, A_MAX, P, DT
    )
    assert ground.accel_enu_mps2 == (0.0, 0.0, 3.0)  # below the floor: take-off untouched

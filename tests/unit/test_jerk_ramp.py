"""The filter's correction turns at the jerk limit (barriers.ramped): bounded
steps, the law's command untouched when nothing is near, and agents that still
stop before D against a wall when every correction is ramped and the barriers
allow for the ramp (hold_time_s)."""

from __future__ import annotations

import math

import hypothesis.strategies as st
from hypothesis import assume, given, settings

from vehicle_sim.core.barriers import (
    SafetyParams,
    SurfacePoint,
    hold_time_s,
    limit_jerk,
    ramped,
    safe_accel,
)
from vehicle_sim.formation.law import AgentState, step_agent

P = SafetyParams()
DT = 0.02
A_MAX = 5.0
STEP = P.jerk_mps3 * DT

vec = st.tuples(*[st.floats(-5.0, 5.0)] * 3)


def _norm(v) -> float:
    return math.sqrt(sum(c * c for c in v))


def _ball(v):
    n = _norm(v)
    return v if n <= A_MAX else tuple(c * A_MAX / n for c in v)


@given(vec, vec, st.floats(0.0, 2.0))
def test_limit_jerk_steps_at_most_its_bound_along_the_segment(prev, u, step):
    out = limit_jerk(prev, u, step)
    moved = _norm([o - p for o, p in zip(out, prev, strict=True)])
    assert moved <= step + 1e-9 or out == u
    # on the segment from prev to u: the rest of the way is what was not taken
    left = _norm([a - o for a, o in zip(u, out, strict=True)])
    whole = _norm([a - p for a, p in zip(u, prev, strict=True)])
    assert abs(moved + left - whole) < 1e-9


@given(vec, vec, vec)
def test_ramped_stays_in_the_ball_and_moves_its_correction_by_at_most_a_step(law, filt, prev):
    law, filt = _ball(law), _ball(filt)
    prev = tuple(c * 0.5 for c in prev)
    u, corr = ramped(law, filt, prev, STEP, A_MAX)
    assert _norm(u) <= A_MAX * (1.0 + 1e-12)
    assert all(abs(u[k] - law[k] - corr[k]) < 1e-12 for k in range(3))
    target = [f - a for f, a in zip(filt, law, strict=True)]
    raw = limit_jerk(prev, tuple(target), STEP)
    if _norm([a + c for a, c in zip(law, raw, strict=True)]) <= A_MAX:
        assert _norm([c - p for c, p in zip(corr, prev, strict=True)]) <= STEP + 1e-9


@given(vec)
def test_nothing_near_the_law_goes_through_bit_for_bit(law):
    law = _ball(law)
    u, corr = ramped(law, law, (0.0, 0.0, 0.0), STEP, A_MAX)
    assert u is law or u == law
    assert corr == (0.0, 0.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 4.0), st.floats(0.6, 6.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_ramped_filter_still_stops_an_agent_driven_into_a_wall(speed, gap, side, lateral):
    """A wall at x = gap; the law pushes at 5 m/s^2 into it (and sideways), the
    filter's correction ramps at the jerk limit: from any start in the barrier's
    safe set with the ramp allowed for, the agent stops before D."""
    hold = hold_time_s(A_MAX, DT, P)
    assume(math.sqrt(2.0 * P.brake_mps2 * max(gap - 0.35 - speed * hold, 0.0)) >= speed)
    law = _ball((A_MAX, lateral * A_MAX, 0.0))
    agent = AgentState((0.0, 0.0, 2.0), (speed, side, 0.0))
    corr = (0.0, 0.0, 0.0)
    worst = math.inf
    for _ in range(300):
        x = agent.pos_enu_m[0]
        wall = [SurfacePoint((gap, agent.pos_enu_m[1], 2.0), gap - x, (0.0, 0.0, 0.0))]
        out = safe_accel(law, *agent, wall, (), 0.35, 0.67, A_MAX, P, hold)
        u, corr = ramped(law, out.accel_enu_mps2, corr, STEP, A_MAX)
        agent = step_agent(agent, u, DT, 4.0)
        worst = min(worst, gap - agent.pos_enu_m[0] - 0.35)
    assert worst > -0.01

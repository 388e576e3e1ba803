"""What the filter's jerk bound (`SafetyParams.jerk_mps3`) buys: the vehicle's
own tracker (pure core: position and attitude loops, rotors, rigid body)
follows a command that reverses across the acceleration ball at that jerk
within the obstacle margin, and does not follow one that reverses within a
tick (the body runs off its agent by 0.4 to 0.9 m). A single clean reversal
is followed at 60 m/s^3 too; what the sweep's worst worlds showed at 60 was
a correction that chattered first (README, Commands the tracker can
follow)."""

from __future__ import annotations

import math

import hypothesis.strategies as st
from hypothesis import given, settings

from vehicle_sim.core.barriers import SafetyParams, limit_jerk
from vehicle_sim.core.control import Reference
from vehicle_sim.core.dynamics import landed_state
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.core.vehicle import control_tick, initial_vehicle_state
from vehicle_sim.formation.law import AgentState, step_agent

P = VehicleParams()
DT = P.rates.control_dt_s
SAFETY = SafetyParams()
A_MAX = 5.0


def _worst_error(direction: tuple[float, float, float], accel: float, hold_s: float, jerk: float) -> float:
    """Hover, then accelerate along `direction`, then reverse, each for
    `hold_s`, the command turning at `jerk`: the body's worst distance from
    its agent after the hover."""
    n = math.sqrt(sum(c * c for c in direction))
    unit = tuple(c / n for c in direction)
    hover_radps = (P.airframe.hover_rotor_radps,) * 4
    body = landed_state((0.0, 0.0, 0.0))._replace(
        pos_enu_m=(0.0, 0.0, 5.0), landed=False, rotor_radps=hover_radps
    )
    vs = initial_vehicle_state(body, P)
    agent = AgentState((0.0, 0.0, 5.0), (0.0, 0.0, 0.0))
    u = (0.0, 0.0, 0.0)
    worst = 0.0
    hover = round(0.5 / DT)
    for k in range(hover + round(3.0 * hold_s / DT)):
        phase = (k - hover) * DT / hold_s
        sign = 0.0 if k < hover else (1.0 if phase < 1.0 else (-1.0 if phase < 2.0 else 0.0))
        target = (sign * accel * unit[0], sign * accel * unit[1], sign * accel * unit[2])
        u = limit_jerk(u, target, jerk * DT)
        vs = control_tick(vs, Reference(agent.pos_enu_m, agent.vel_enu_mps, u, 0.0), k * DT, P)
        agent = step_agent(agent, u, DT, 10.0)
        if k >= hover:
            worst = max(worst, math.dist(agent.pos_enu_m, vs.body.pos_enu_m))
    return worst


direction = st.tuples(
    st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-0.5, 0.5)
).filter(lambda v: math.sqrt(sum(c * c for c in v)) > 0.2)


@settings(max_examples=8, deadline=None)
@given(direction, st.floats(1.0, A_MAX), st.floats(0.6, 1.2))
def test_a_reversal_at_the_filters_jerk_bound_is_followed_within_the_margin(d, accel, hold_s):
    assert _worst_error(d, accel, hold_s, SAFETY.jerk_mps3) < SAFETY.obstacle_margin_m


def test_a_reversal_within_a_tick_is_not():
    """The same manoeuvre unramped at full thrust: the body runs off by more
    than the margin (what the bound is for)."""
    assert _worst_error((1.0, 0.0, 0.0), A_MAX, 1.0, 1e6) > SAFETY.obstacle_margin_m

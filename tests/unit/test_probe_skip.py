"""The filter probes a concave obstacle only where a probed face could bind
(vehicle_sim.onboard._safe): for any agent state and command near a cup, a gate
or a moving cup, the command it returns is the projection that probing every
tick returns."""

from __future__ import annotations

import math

import hypothesis.strategies as st
from hypothesis import given, settings

import vehicle_sim.onboard as onboard
from vehicle_sim.core.barriers import hold_time_s, safe_accel
from vehicle_sim.onboard import onboard_config
from world import shapes
from world.contacts import surface_points
from world.obstacles import Obstacle, ObstacleMotion
from world.scenario import load_scenario

CFG = onboard_config(load_scenario("paper-static"), "proposed")
V, F = shapes.u_cup(3.0, 4.0, 0.3, 4.0)  # opening toward -x, bottom at x = 1.5
OBSTACLES = (
    Obstacle("cup", V, F, ObstacleMotion((0.0, 0.0, 0.0))),
    Obstacle("moving cup", V, F, ObstacleMotion((0.0, 6.0, 0.0), vel_enu_mps=(0.0, -0.4, 0.0))),
)

coord = st.floats(-3.0, 3.0)
speed = st.floats(-3.0, 3.0)
accel = st.floats(-3.0, 3.0)


@settings(max_examples=300, deadline=None)
@given(
    st.tuples(coord, st.floats(-3.0, 8.0), st.floats(0.5, 3.5)),
    st.tuples(speed, speed, st.floats(-1.0, 1.0)),
    st.tuples(accel, accel, st.floats(-1.0, 1.0)),
    st.sampled_from([OBSTACLES[:1], OBSTACLES[1:], OBSTACLES]),
    st.floats(0.0, 5.0),
)
def test_skipping_probes_returns_the_projection_of_probing_always(pos, vel, command, obs, t_s):
    g, sp = CFG.formation, CFG.safety
    hold = hold_time_s(g.accel_max_mps2, CFG.vehicle.rates.control_dt_s, sp)
    reaches = onboard._filter_reaches(vel, obs, CFG)
    sensed = onboard._sense(obs, t_s, pos, CFG, reaches)
    near = [((pos[0] + 0.9, pos[1], pos[2]), (0.0, 0.0, 0.0))]
    got = onboard._safe(command, pos, vel, sensed, near, t_s, CFG, hold)
    every = surface_points(sensed, t_s, pos, vel, command, sp.probe_m, sp.brake_mps2)
    sep = g.vehicle_zone.prohibited_m + sp.vehicle_margin_m
    clearance = onboard._clearance(CFG)
    want = safe_accel(command, pos, vel, every, near, clearance, sep, g.accel_max_mps2, sp, hold)
    assert got.infeasible == want.infeasible
    gap = math.dist(got.accel_enu_mps2, want.accel_enu_mps2)
    assert gap < 1e-6 * (1.0 + math.hypot(*want.accel_enu_mps2)), (got, want)

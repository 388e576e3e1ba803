"""Formation law, repulsion profiles, APF baseline, topology and leader (pure core)."""

from __future__ import annotations

import math

import hypothesis.strategies as st
import pytest
from hypothesis import given, settings

from vehicle_sim.formation.law import (
    AgentState,
    FormationGains,
    LeaderState,
    ObstacleContact,
    Zone,
    apf_magnitude,
    formation_accel,
    repulsion_magnitude,
    repulsion_peak,
    step_agent,
)
from vehicle_sim.formation.topology import Topology, TopologyError, chain_topology
from world.leader import FormationPhase, FormationSchedule, LeaderTrajectory

ZONE = Zone(0.55, 0.95)
PROFILES = ("paper_bump", "potential_gradient")
G = FormationGains(vehicle_zone=ZONE, accel_max_mps2=1e9, speed_max_mps=1e9)
REST = AgentState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("profile", PROFILES)
def test_repulsion_zero_beyond_big_r_continuous_bounded_and_finite(profile):
    assert repulsion_magnitude(ZONE.avoidance_m, ZONE, profile) == 0.0
    assert repulsion_magnitude(ZONE.avoidance_m + 1e-3, ZONE, profile) == 0.0
    assert repulsion_magnitude(50.0, ZONE, profile) == 0.0
    just_inside = repulsion_magnitude(ZONE.avoidance_m - 1e-7, ZONE, profile)
    assert 0.0 < just_inside < 1e-5  # continuous at R
    peak = repulsion_peak(ZONE, profile)
    xs = [
        ZONE.prohibited_m + (ZONE.avoidance_m - ZONE.prohibited_m) * k / 1000
        for k in range(1, 1000)
    ]
    values = [repulsion_magnitude(x, ZONE, profile) for x in xs]
    assert max(values) <= peak + 1e-12 and max(values) > 0.95 * peak
    for x in (0.0, 1e-300, ZONE.prohibited_m, 0.5 * ZONE.prohibited_m, -1.0):
        v = repulsion_magnitude(x, ZONE, profile)
        assert math.isfinite(v) and v == peak  # at or inside r: the profile's largest push
    assert repulsion_magnitude(float("nan"), ZONE, profile) == 0.0


def test_potential_gradient_profile_is_the_derivative_of_u():
    r, big = ZONE.prohibited_m, ZONE.avoidance_m

    def u(x: float) -> float:
        return ((big * big - x * x) / (big * big - r * r)) ** 2

    for x in (0.6, 0.7, 0.8, 0.9):
        h = 1e-6
        dudx = (u(x + h) - u(x - h)) / (2 * h)
        assert math.isclose(repulsion_magnitude(x, ZONE, "potential_gradient"), -dudx, rel_tol=1e-6)


@settings(max_examples=300, deadline=None)
@given(
    dx=st.floats(-1.2, 1.2),
    dy=st.floats(-1.2, 1.2),
    dz=st.floats(-1.2, 1.2),
    profile=st.sampled_from(PROFILES),
)
def test_vehicle_repulsion_pushes_apart_equal_and_opposite(dx, dy, dz, profile):
    g = FormationGains(vehicle_zone=ZONE, profile=profile, accel_max_mps2=1e9)
    a = AgentState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    b = AgentState((dx, dy, 2.0 + dz), (0.0, 0.0, 0.0))
    ua = formation_accel(a, (0, 0, 0), None, 0.0, [], [b.pos_enu_m], [], g).accel_enu_mps2
    ub = formation_accel(b, (0, 0, 0), None, 0.0, [], [a.pos_enu_m], [], g).accel_enu_mps2
    assert all(math.isfinite(v) for v in (*ua, *ub))
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d > 1e-9:  # exactly coincident agents have no separating direction (next test)
        for p, q in zip(ua, ub, strict=True):
            assert math.isclose(p, -q, abs_tol=1e-12)  # equal and opposite
    push = -(ua[0] * dx + ua[1] * dy + ua[2] * dz)
    if 1e-9 < d < ZONE.avoidance_m:
        assert push >= 0.0  # a is pushed away from b
    if d >= ZONE.avoidance_m:
        assert ua == (0.0, 0.0, 0.0)
    assert (
        math.sqrt(sum(v * v for v in ua))
        <= g.vehicle_gain_mps2 * repulsion_peak(ZONE, profile) + 1e-9
    )


def test_coincident_vehicles_get_a_finite_push():
    p = (1.0, 1.0, 2.0)
    out = formation_accel(AgentState(p, (0, 0, 0)), (0, 0, 0), None, 0.0, [], [p], [], G)
    assert all(math.isfinite(v) for v in out.accel_enu_mps2)
    assert math.hypot(*out.accel_enu_mps2) > 0.0 and out.prohibited_vehicle


def test_consensus_fixed_point_is_the_formation():
    """All agents at x0 + l_i moving with the leader: u_i = 0 (the consistent form)."""
    leader = LeaderState((3.0, 1.0, 2.0), (0.6, 0.1, 0.0), (0.0, 0.0, 0.0))
    offsets = [(0.0, 2.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (0.0, -2.0, 0.0)]
    topo = chain_topology(4)
    agents = [
        AgentState(
            tuple(a + b for a, b in zip(leader.pos_enu_m, o, strict=True)), leader.vel_enu_mps
        )  # type: ignore[arg-type]
        for o in offsets
    ]
    for i in range(4):
        neigh = [(w, agents[j], offsets[j]) for j, w in topo.in_neighbours(i)]
        u = formation_accel(agents[i], offsets[i], leader, topo.leader_weights[i], neigh, [], [], G)
        assert max(abs(v) for v in u.accel_enu_mps2) < 1e-12
    # the paper's printed leader term (x0 - l_i) would not vanish here
    printed = [(leader.pos_enu_m[k] - offsets[1][k]) - agents[1].pos_enu_m[k] for k in range(3)]
    assert max(abs(v) for v in printed) > 1.0


def test_consensus_converges_to_offsets_and_leader_velocity():
    leader = LeaderTrajectory()
    offsets = ((0.0, 2.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (0.0, -2.0, 0.0))
    topo = Topology((0.0, 1.0, 1.0, 0.0), ((0, 1, 0, 0), (0, 0, 1, 0), (0, 1, 0, 0), (0, 0, 1, 0)))
    g = FormationGains(beta=3.0)
    agents = [AgentState((float(i), 0.0, 0.0), (0.0, 0.0, 0.0)) for i in range(4)]
    dt = 0.01
    for k in range(2000):
        t = k * dt
        ls = leader.at(t)
        nxt = []
        for i in range(4):
            neigh = [(w, agents[j], offsets[j]) for j, w in topo.in_neighbours(i)]
            u = formation_accel(agents[i], offsets[i], ls, topo.leader_weights[i], neigh, [], [], g)
            nxt.append(step_agent(agents[i], u.accel_enu_mps2, dt, g.speed_max_mps))
        agents = nxt
    ls = leader.at(2000 * dt)
    for i in range(4):
        slot = [ls.pos_enu_m[k] + offsets[i][k] for k in range(3)]
        assert math.dist(agents[i].pos_enu_m, slot) < 0.05  # sinusoidal leader: small lag


def test_obstacle_repulsion_points_outward_inside_and_outside():
    g = FormationGains(obstacle_zone=Zone(0.25, 1.2), accel_max_mps2=1e9)
    me = AgentState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    # nearest surface point 0.5 m in -x, outside: push toward +x
    out = formation_accel(
        me, (0, 0, 0), None, 0, [], [], [ObstacleContact((-0.5, 0, 2), 0.5, (-2, 0, 2), 2.0)], g
    )
    assert out.avoiding and out.accel_enu_mps2[0] > 0 and not out.prohibited_obstacle
    # inside the obstacle with the surface 0.3 m in +x: push toward +x (out through it)
    out = formation_accel(
        me, (0, 0, 0), None, 0, [], [], [ObstacleContact((0.3, 0, 2), -0.3, (-1, 0, 2), 1.5)], g
    )
    assert out.accel_enu_mps2[0] > 0 and out.prohibited_obstacle
    # beyond R_o: nothing
    out = formation_accel(
        me, (0, 0, 0), None, 0, [], [], [ObstacleContact((-1.3, 0, 2), 1.3, (-3, 0, 2), 1.0)], g
    )
    assert not out.avoiding and out.accel_enu_mps2 == (0.0, 0.0, 0.0)


def test_apf_is_khatib_on_the_bounding_sphere():
    eta, rho0 = 0.5, 1.2
    for rho in (0.1, 0.5, 1.0):
        assert math.isclose(
            apf_magnitude(rho, rho0, eta, 0.05), eta * (1 / rho - 1 / rho0) / rho**2
        )
    assert apf_magnitude(1.2, rho0, eta, 0.05) == 0.0
    assert math.isfinite(apf_magnitude(-3.0, rho0, eta, 0.05))
    # APF measures from centre minus bounding radius, not from the surface
    g = FormationGains(apf_gain=eta, apf_influence_m=rho0, accel_max_mps2=1e9)
    me = AgentState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    far_surface = ObstacleContact((-5.0, 0, 2), 5.0, (-2.5, 0.0, 2.0), 2.0)  # sphere 0.5 m away
    out = formation_accel(me, (0, 0, 0), None, 0, [], [], [far_surface], g, method="apf")
    assert out.avoiding and math.isclose(out.accel_enu_mps2[0], apf_magnitude(0.5, rho0, eta, 0.05))
    out = formation_accel(me, (0, 0, 0), None, 0, [], [], [far_surface], g, method="proposed")
    assert not out.avoiding


def test_accel_is_saturated_and_nan_free():
    g = FormationGains(accel_max_mps2=3.0)
    leader = LeaderState((100.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    out = formation_accel(REST, (0, 0, 0), leader, 1.0, [], [], [], g)
    assert math.isclose(math.hypot(*out.accel_enu_mps2), 3.0)
    nan_leader = LeaderState((float("nan"), 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    out = formation_accel(REST, (0, 0, 0), nan_leader, 1.0, [], [], [], g)
    assert out.accel_enu_mps2 == (0.0, 0.0, 0.0)


def test_step_agent_is_exact_for_constant_acceleration_and_limits_speed():
    a = step_agent(AgentState((0, 0, 0), (1, 0, 0)), (2.0, 0.0, 0.0), 0.5, 100.0)
    assert a.pos_enu_m[0] == pytest.approx(1 * 0.5 + 0.5 * 2 * 0.25) and a.vel_enu_mps[0] == 2.0
    b = step_agent(AgentState((0, 0, 0), (3, 4, 0)), (0.0, 0.0, 0.0), 0.1, 2.5)
    assert math.hypot(*b.vel_enu_mps) == pytest.approx(2.5)


def test_topology_rejects_a_leader_that_does_not_reach_everyone():
    with pytest.raises(TopologyError, match="vehicle\\(s\\) 4"):
        Topology((1.0, 0.0, 0.0, 0.0), ((0, 0, 0, 0), (1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 0, 0)))
    with pytest.raises(TopologyError, match="self-loops"):
        Topology((1.0, 0.0), ((1.0, 0.0), (1.0, 0.0)))
    with pytest.raises(TopologyError):
        Topology((1.0, 0.0), ((0.0, -1.0), (1.0, 0.0)))
    # directed: 4 reached only through 3 <- 2 <- leader
    t = Topology((0.0, 1.0, 0.0, 0.0), ((0, 1, 0, 0), (0, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0)))
    assert t.unreached_followers() == []
    lap = t.laplacian()
    assert (lap.sum(axis=1) == 0).all() and lap[3, 2] == -1.0


def test_leader_trajectory_is_the_papers_with_analytic_derivatives():
    lead = LeaderTrajectory()
    for t in (0.0, 12.3, 50.0):
        s = lead.at(t)
        assert s.pos_enu_m == pytest.approx((0.6 * t, math.sin(0.1 * t), 2.0))
        h = 1e-5
        num_v = [
            (a - b) / (2 * h)
            for a, b in zip(lead.at(t + h).pos_enu_m, lead.at(t - h).pos_enu_m, strict=True)
        ]
        num_a = [
            (a - b) / (2 * h)
            for a, b in zip(lead.at(t + h).vel_enu_mps, lead.at(t - h).vel_enu_mps, strict=True)
        ]
        assert s.vel_enu_mps == pytest.approx(num_v, abs=1e-6)
        assert s.acc_enu_mps2 == pytest.approx(num_a, abs=1e-6)


def test_formation_schedule_switches_at_its_start_times():
    a = ((0.0, 2.0, 0.0),)
    b = ((0.0, 1.5, 0.0),)
    sched = FormationSchedule((FormationPhase(0.0, a), FormationPhase(50.0, b)))
    assert sched.offsets_at(49.99) == a and sched.offsets_at(50.0) == b
    assert sched.switch_times_s() == [50.0]
    with pytest.raises(ValueError):
        FormationSchedule((FormationPhase(10.0, a), FormationPhase(5.0, b)))


def test_leader_acceleration_feedforward_is_optional_and_weighted():
    leader = LeaderState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, -0.1, 0.0))
    me = AgentState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    off = formation_accel(me, (0, 0, 0), leader, 2.0, [], [], [], FormationGains())
    on = formation_accel(
        me, (0, 0, 0), leader, 2.0, [], [], [], FormationGains(leader_feedforward=True)
    )
    assert off.accel_enu_mps2 == (0.0, 0.0, 0.0)
    assert on.accel_enu_mps2 == pytest.approx((0.0, -0.2, 0.0))  # a_i0 * a0

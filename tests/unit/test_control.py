"""Adaptive integral backstepping: step response, disturbance rejection, Lyapunov
decrease, limits and anti-windup (pure core)."""

from __future__ import annotations

import math

import hypothesis.strategies as st
from helpers import fly, without_adaptation
from hypothesis import given, settings

from vehicle_sim.core.control import (
    PositionState,
    Reference,
    lyapunov_position,
    position_control,
    thrust_vector_to_attitude,
)
from vehicle_sim.core.dynamics import hover_state, landed_state
from vehicle_sim.core.params import GRAVITY_MPS2, VehicleParams
from vehicle_sim.core.rotation import body_z_in_world, quat_from_euler_zyx
from vehicle_sim.core.vehicle import PAPER_DISTURBANCE

P = VehicleParams()
AIR = P.airframe


def test_takeoff_then_hover_at_2m_drifts_under_1cm_with_hover_rotor_speed():
    ref = Reference((0.5, -0.3, 2.0), yaw_rad=0.4)
    log = fly(landed_state((0.5, -0.3, 0.0)), ref, 20.0)
    hover = [(t, vs) for t, vs in log if t >= 10.0]  # the last 10 s
    drift = max(math.dist(vs.body.pos_enu_m, ref.pos_enu_m) for _, vs in hover)
    assert drift < 0.01
    for _, vs in hover:
        for w in vs.body.rotor_radps:
            assert abs(w - AIR.hover_rotor_radps) < 0.02 * AIR.hover_rotor_radps
    assert not hover[-1][1].body.landed


def _step_response(axis: int) -> tuple[float, float]:
    start = (0.0, 0.0, 2.0)
    target = list(start)
    target[axis] += 1.0
    log = fly(hover_state(start, AIR), Reference(tuple(target)), 8.0)  # type: ignore[arg-type]
    x = [vs.body.pos_enu_m[axis] - start[axis] for _, vs in log]
    overshoot = max(x) - 1.0
    settle = max(
        (t for (t, _), xi in zip(log, x, strict=True) if abs(xi - 1.0) > 0.05), default=0.0
    )
    return overshoot, settle


def test_1m_horizontal_step_settles_within_3s_with_under_20pct_overshoot():
    overshoot, settle = _step_response(0)
    assert overshoot < 0.2
    assert settle < 3.0  # last time outside the 5 % band


def test_1m_vertical_step_settles_within_3s_with_under_20pct_overshoot():
    overshoot, settle = _step_response(2)
    assert overshoot < 0.2
    assert settle < 3.0


def _disturbed_hover(params: VehicleParams) -> tuple[float, float, list[float]]:
    ref = Reference((0.0, 0.0, 2.0))
    log = fly(hover_state((0.0, 0.0, 2.0), AIR), ref, 60.0, params, PAPER_DISTURBANCE)
    err = 0.0
    est_err = [0.0, 0.0, 0.0]
    for t, vs in log:
        if t < 20.0:
            continue
        err = max(err, math.dist(vs.body.pos_enu_m, ref.pos_enu_m))
        true, _ = PAPER_DISTURBANCE.at(t)
        for i in range(3):
            est_err[i] = max(est_err[i], abs(vs.position.dist_hat_mps2[i] - true[i]))
    amp = max(abs(a) for a in PAPER_DISTURBANCE.acc_amplitude_mps2)
    return err, amp, est_err


def test_disturbance_estimate_follows_truth_and_beats_no_adaptation_5x():
    err_adaptive, _, est_err = _disturbed_hover(P)
    amps = PAPER_DISTURBANCE.acc_amplitude_mps2
    for i in range(3):
        assert est_err[i] < 0.2 * abs(amps[i]), f"axis {i}: estimate error {est_err[i]:.3f}"
    err_plain, _, _ = _disturbed_hover(without_adaptation(P))
    assert err_plain > 5.0 * err_adaptive, (err_plain, err_adaptive)


def test_attitude_disturbance_estimate_converges():
    log = fly(
        hover_state((0.0, 0.0, 2.0), AIR), Reference((0.0, 0.0, 2.0)), 40.0, P, PAPER_DISTURBANCE
    )
    t, vs = log[-1]
    _, true_ang = PAPER_DISTURBANCE.at(t)
    for i in range(3):
        assert abs(vs.attitude.dist_hat_radps2[i] - true_ang[i]) < 0.2 * abs(
            PAPER_DISTURBANCE.ang_amplitude_radps2[i]
        )


def test_position_lyapunov_function_does_not_increase_on_a_smooth_reference():
    """Z2 = |e1|^2/2 + g1|zeta1|^2/2 + |e2|^2/2 + |d_hat|^2/(2 l1) along the ideal
    translational dynamics m V' = F - m g t3, F applied exactly (no disturbance)."""
    g = P.position
    dt = 1e-3
    pos, vel = [0.1, 0.9, 2.1], [0.4, 0.1, 0.1]  # near the reference: no saturation
    st_ = PositionState()
    prev = None
    increases = []
    for k in range(10000):
        t = k * dt
        ref = Reference(
            (math.sin(0.5 * t), math.cos(0.3 * t), 2.0 + 0.5 * math.sin(0.2 * t)),
            (0.5 * math.cos(0.5 * t), -0.3 * math.sin(0.3 * t), 0.1 * math.cos(0.2 * t)),
            (-0.25 * math.sin(0.5 * t), -0.09 * math.cos(0.3 * t), -0.02 * math.sin(0.2 * t)),
        )
        out = position_control(tuple(pos), tuple(vel), ref, st_, dt, AIR, g)  # type: ignore[arg-type]
        assert not out.command.saturated
        z = lyapunov_position(out.e1_m, out.e2_mps, st_, g)
        if prev is not None:
            increases.append(z - prev)
        prev = z
        # exact constant-force step of the ideal translational model
        u = out.command.thrust_n
        fz = body_z_in_world(quat_from_euler_zyx(out.command.roll_rad, out.command.pitch_rad, 0.0))
        acc = [
            u * fz[0] / AIR.mass_kg,
            u * fz[1] / AIR.mass_kg,
            u * fz[2] / AIR.mass_kg - GRAVITY_MPS2,
        ]
        for i in range(3):
            pos[i] += vel[i] * dt + 0.5 * acc[i] * dt * dt
            vel[i] += acc[i] * dt
        st_ = out.state
    z0 = increases and prev
    assert max(increases) < 1e-6, max(increases)  # only integration error (O(dt^2))
    assert prev < 0.05 * (prev - sum(increases))  # and it really decreased overall
    assert z0


@settings(max_examples=300, deadline=None)
@given(
    fx=st.floats(-2.0, 2.0),
    fy=st.floats(-2.0, 2.0),
    fz=st.floats(-2.0, 2.0),
    yaw=st.floats(-3.14, 3.14),
)
def test_thrust_vector_to_attitude_respects_limits_and_reproduces_feasible_forces(fx, fy, fz, yaw):
    g = P.position
    cmd = thrust_vector_to_attitude((fx, fy, fz), yaw, AIR, g)
    assert all(math.isfinite(v) for v in (cmd.thrust_n, cmd.roll_rad, cmd.pitch_rad))
    assert (
        g.thrust_min_fraction * AIR.thrust_max_n - 1e-12 <= cmd.thrust_n <= AIR.thrust_max_n + 1e-12
    )
    z = body_z_in_world(quat_from_euler_zyx(cmd.roll_rad, cmd.pitch_rad, yaw))
    assert math.acos(max(-1.0, min(1.0, z[2]))) <= g.tilt_max_rad + 1e-9
    if not cmd.saturated:  # U R(Theta_d) t3 gives back the requested force
        for a, b in zip((fx, fy, fz), (cmd.thrust_n * c for c in z), strict=True):
            assert math.isclose(a, b, abs_tol=1e-9)


def test_thrust_vector_to_attitude_survives_zero_and_nan():
    for f in ((0.0, 0.0, 0.0), (float("nan"), 0.0, 1.0), (float("inf"), 0.0, 0.0)):
        cmd = thrust_vector_to_attitude(f, 0.0, AIR, P.position)
        assert cmd.saturated and all(math.isfinite(v) for v in cmd[:4])


def test_no_windup_under_saturation():
    """A 30 m step saturates tilt for seconds; integrals must not wind up meanwhile."""
    log = fly(hover_state((0.0, 0.0, 2.0), AIR), Reference((30.0, 0.0, 2.0)), 25.0)
    sat_ticks = [vs for _, vs in log if vs.command.saturated]
    assert len(sat_ticks) > 100
    lim_i, lim_d = P.position.integral_limit_m_s, P.position.dist_hat_limit_mps2
    for _, vs in log:
        assert all(abs(v) <= lim_i + 1e-12 for v in vs.position.integral_m_s)
        assert all(abs(v) <= lim_d + 1e-12 for v in vs.position.dist_hat_mps2)
    # arrives without a windup overshoot
    xs = [vs.body.pos_enu_m[0] for _, vs in log]
    assert max(xs) < 30.0 + 0.6
    assert abs(xs[-1] - 30.0) < 0.05

"""Rigid-body model, mixer, integrators and ground contact (pure core, no sockets)."""

from __future__ import annotations

import math
from dataclasses import replace

import hypothesis.strategies as st
from hypothesis import given, settings

from vehicle_sim.core import dynamics
from vehicle_sim.core.dynamics import hover_state, landed_state, mix, thrust_and_torque
from vehicle_sim.core.params import AirframeParams, Rates, VehicleParams
from vehicle_sim.core.rotation import (
    body_z_in_world,
    euler_zyx_from_quat,
    quat_from_euler_zyx,
    rotate_body_to_world,
)

AIR = AirframeParams()


def test_hover_rotor_speed_matches_table_1():
    # 4 k_b w^2 = m g with Table 1 values gives about 860 rad/s
    assert 850.0 < AIR.hover_rotor_radps < 870.0
    assert 2.0 <= AIR.thrust_max_n / AIR.weight_n <= 2.5


CORE_MODULES = (
    "rotation",
    "params",
    "dynamics",
    "control",
    "vehicle",
    "formation",
    "topology",
    "leader",
    "obstacles",
    "onboard",
    "swarm",
    "autopilot",
    "parameters",
)
FORBIDDEN = {"socket", "time", "zenoh", "viser", "pymavlink", "asyncio", "threading", "subprocess"}




@settings(max_examples=300, deadline=None)
@given(
    thrust=st.floats(0.05, 0.55),
    tx=st.floats(-3e-4, 3e-4),
    ty=st.floats(-3e-4, 3e-4),
    tz=st.floats(-2e-3, 2e-3),
)
def test_mixer_inverts_the_paper_rows_when_feasible(thrust, tx, ty, tz):
    cmd, saturated = mix(thrust, (tx, ty, tz), AIR)
    u, tau = thrust_and_torque(cmd, AIR)
    if not saturated:
        assert math.isclose(u, thrust, rel_tol=1e-9, abs_tol=1e-12)
        for a, b in zip(tau, (tx, ty, tz), strict=True):
            assert math.isclose(a, b, rel_tol=1e-7, abs_tol=1e-12)
    for w in cmd:
        assert 0.0 <= w <= AIR.rotor_max_radps + 1e-9


@settings(max_examples=200, deadline=None)
@given(
    thrust=st.floats(0.0, 0.7),
    tx=st.floats(-0.05, 0.05),
    ty=st.floats(-0.05, 0.05),
)
def test_mixer_saturation_keeps_roll_pitch_direction_and_makes_no_yaw(thrust, tx, ty):
    cmd, _ = mix(thrust, (tx, ty, 0.0), AIR)
    _, tau = thrust_and_torque(cmd, AIR)
    # clipping single rotors would create yaw torque of order k_d w^2 ~ 1e-2 N m here
    assert abs(tau[2]) < 1e-9
    if abs(tx) + abs(ty) > 1e-6 and abs(tau[0]) + abs(tau[1]) > 1e-9:
        cross = tau[0] * ty - tau[1] * tx
        assert abs(cross) <= 1e-9 * (abs(tx) + abs(ty))
        assert tau[0] * tx + tau[1] * ty >= 0.0


def test_mixer_never_returns_nan():
    cmd, saturated = mix(float("nan"), (0.0, float("nan"), 0.0), AIR)
    assert saturated and all(math.isfinite(w) for w in cmd)


def test_rotor_layout_signs():
    w = AIR.hover_rotor_radps
    # more thrust on rotor 2 (left, +y) rolls positive about +x
    _, tau = thrust_and_torque((w, w * 1.1, w, w), AIR)
    assert tau[0] > 0 and tau[2] > 0
    # more thrust on rotor 3 (back, -x) pitches positive about +y
    _, tau = thrust_and_torque((w, w, w * 1.1, w), AIR)
    assert tau[1] > 0 and tau[2] < 0


def test_motor_lag_is_first_order_with_the_configured_time_constant():
    st0 = hover_state((0.0, 0.0, 50.0), AIR)._replace(rotor_radps=(0.0, 0.0, 0.0, 0.0))
    cmd = (1000.0, 1000.0, 1000.0, 1000.0)
    dt = 1e-4
    s = st0
    for _ in range(round(AIR.motor_time_constant_s / dt)):
        s = dynamics.step(s, cmd, dt, AIR)
    # after one time constant a first-order lag reaches 1 - 1/e of the step
    assert abs(s.rotor_radps[0] / 1000.0 - (1.0 - math.exp(-1.0))) < 1e-3


def test_attitude_stays_valid_through_a_flip_and_gimbal_lock_pitch():
    s = hover_state((0.0, 0.0, 100.0), AIR)
    w = AIR.hover_rotor_radps
    cmd = (w * 0.6, w, w * 1.4, w)  # rotor 3 > rotor 1: pitch up hard through 90 deg
    pitches = []
    for _ in range(2000):
        s = dynamics.step_semi_implicit(s, cmd, 0.002, AIR)
        n = math.sqrt(sum(c * c for c in s.q_wxyz))
        assert abs(n - 1.0) < 1e-9
        assert all(math.isfinite(c) for c in (*s.pos_enu_m, *s.vel_enu_mps, *s.omega_body_radps))
        pitches.append(body_z_in_world(s.q_wxyz)[2])
    # body z went from up to down: the vehicle pitched through 90 deg (Euler singularity)
    assert max(pitches) > 0.99 and min(pitches) < -0.9


def test_semi_implicit_agrees_with_rk4_on_an_open_loop_manoeuvre():
    w = AIR.hover_rotor_radps
    ref = hover_state((0.0, 0.0, 10.0), AIR)
    a, b = ref, ref
    for k in range(1000):  # 2 s with a varying command
        c = (w * (1 + 0.02 * math.sin(k * 0.01)), w, w * (1 - 0.02 * math.sin(k * 0.01)), w * 1.001)
        a = dynamics.step(a, c, 0.002, AIR)
        b = dynamics.step_semi_implicit(b, c, 0.002, AIR)
    fine = ref
    for k in range(20000):
        kk = k // 20
        c = (
            w * (1 + 0.02 * math.sin(kk * 0.01)),
            w,
            w * (1 - 0.02 * math.sin(kk * 0.01)),
            w * 1.001,
        )
        fine = dynamics.step(fine, c, 0.0001, AIR)
    err_rk4 = math.dist(a.pos_enu_m, fine.pos_enu_m)
    err_semi = math.dist(b.pos_enu_m, fine.pos_enu_m)
    moved = math.dist(fine.pos_enu_m, ref.pos_enu_m)
    assert moved > 1.0  # a real manoeuvre, not a hover
    assert err_rk4 < 1e-3 * moved
    assert err_semi < 0.02 * moved  # first order in dt: about 1 % at 500 Hz


def test_ground_contact_no_sinking_and_landed_flag():
    s = landed_state((1.0, 2.0, 0.0))
    for _ in range(500):
        s = dynamics.step_semi_implicit(s, (300.0, 300.0, 300.0, 300.0), 0.002, AIR)
    assert s.landed and s.pos_enu_m == (1.0, 2.0, 0.0) and s.vel_enu_mps == (0.0, 0.0, 0.0)
    # full thrust lifts it off
    wmax = AIR.rotor_max_radps
    for _ in range(200):
        s = dynamics.step_semi_implicit(s, (wmax, wmax, wmax, wmax), 0.002, AIR)
    assert not s.landed and s.pos_enu_m[2] > 0.05
    # cut the motors: it falls and stops at z = 0 without going below
    zs = []
    for _ in range(3000):
        s = dynamics.step_semi_implicit(s, (0.0, 0.0, 0.0, 0.0), 0.002, AIR)
        zs.append(s.pos_enu_m[2])
    assert min(zs) >= 0.0 and s.landed


def test_gyroscopic_torque_couples_roll_rate_into_pitch():
    w = AIR.hover_rotor_radps
    # unbalanced rotor spin (Omega_r != 0) and a roll rate produce a pitch acceleration
    s = hover_state((0.0, 0.0, 10.0), AIR)._replace(
        omega_body_radps=(1.0, 0.0, 0.0), rotor_radps=(w * 1.05, w * 0.95, w * 1.05, w * 0.95)
    )
    cmd = s.rotor_radps
    nxt = dynamics.step(s, cmd, 1e-4, AIR)
    om_r = sum(x * sgn for x, sgn in zip(s.rotor_radps, (1, -1, 1, -1), strict=True))
    expected_qdot = AIR.rotor_inertia_kgm2 * om_r * 1.0 / AIR.inertia_y_kgm2
    # (the yaw torque of the unbalanced rotors adds a small (Jz - Jx) p r term)
    assert math.isclose(nxt.omega_body_radps[1] / 1e-4, expected_qdot, rel_tol=5e-3)


def test_rotation_helpers_are_consistent():
    q = quat_from_euler_zyx(0.3, -0.2, 1.1)
    roll, pitch, yaw = euler_zyx_from_quat(q)
    assert math.isclose(roll, 0.3) and math.isclose(pitch, -0.2) and math.isclose(yaw, 1.1)
    z = body_z_in_world(q)
    z2 = rotate_body_to_world(q, (0.0, 0.0, 1.0))
    assert all(math.isclose(a, b, abs_tol=1e-12) for a, b in zip(z, z2, strict=True))


def test_rates_reject_non_integer_substeps():
    import pytest

    with pytest.raises(ValueError):
        _ = Rates(physics_hz=450.0, control_hz=100.0).substeps
    assert VehicleParams().rates.substeps == 5
    assert replace(Rates(), physics_hz=1000.0).substeps == 10

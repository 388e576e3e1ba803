"""Newton-Euler quadrotor model with a "+" rotor mixer, motor lag and ground contact.

    p' = v
    m v' = U R(q) t3 - m g t3 + m d_V          (d_V: acceleration, m/s^2)
    q'   = q * (0, Omega) / 2
    J Omega' = -Omega x J Omega + G_a + U_T + J d_Omega   (d_Omega: rad/s^2)
    omega_j' = (omega_cmd_j - omega_j) / tau_m

with U = k_b sum omega_j^2, U_T from the paper's mixer rows and the rotor
gyroscopic torque G_a = -J_r Omega_r (Omega x t3), Omega_r = w1 - w2 + w3 - w4.
The paper's disturbances are read as accelerations (paper-notes item 6): as
forces they would exceed the vehicle's weight.

Integrator: classical RK4 at the physics rate (500 Hz by default) with the rotor
command held over the step, quaternion renormalised after each step. The
attitude is a quaternion, so no manoeuvre meets a gimbal lock. Ground: z >= 0;
a vehicle on the ground whose thrust cannot lift it stays put, level, at rest.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from vehicle_sim.core.params import GRAVITY_MPS2, AirframeParams
from vehicle_sim.core.rotation import (
    TUPLE_NEW,
    Quat,
    Vec3,
    quat_from_euler_zyx,
    quat_integrate,
    quat_normalize,
)

Vec4 = tuple[float, float, float, float]


class RigidBodyState(NamedTuple):
    """Physical state of one vehicle. Body frame FLU, world frame ENU."""

    pos_enu_m: Vec3
    vel_enu_mps: Vec3
    q_wxyz: Quat
    omega_body_radps: Vec3
    rotor_radps: Vec4
    landed: bool


def landed_state(pos_enu_m: Vec3, yaw_rad: float = 0.0) -> RigidBodyState:
    """A vehicle at rest on the ground (z forced to 0), rotors stopped."""
    x, y, _ = pos_enu_m
    return RigidBodyState(
        (x, y, 0.0),
        (0.0, 0.0, 0.0),
        quat_from_euler_zyx(0.0, 0.0, yaw_rad),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0, 0.0),
        True,
    )


def hover_state(pos_enu_m: Vec3, air: AirframeParams, yaw_rad: float = 0.0) -> RigidBodyState:
    """A vehicle in the air at rest with rotors at hover speed."""
    w = air.hover_rotor_radps
    return RigidBodyState(
        pos_enu_m,
        (0.0, 0.0, 0.0),
        quat_from_euler_zyx(0.0, 0.0, yaw_rad),
        (0.0, 0.0, 0.0),
        (w, w, w, w),
        False,
    )


def mix(thrust_n: float, torque_body_nm: Vec3, air: AirframeParams) -> tuple[Vec4, bool]:
    """Invert the "+" mixer: rotor speed commands from thrust and torques.

    Rotors 2/4 and 1/3 form two pairs; the pair means carry thrust and yaw, the
    pair differences carry roll and pitch. When a request does not fit in
    [0, omega_max^2], yaw is limited first so both pair means fit, then the
    roll/pitch differences are scaled down together (direction kept). Clipping
    single rotors instead would create large spurious yaw torques on this
    airframe, whose k_d / k_b is 0.33 m. Returns commands and a saturation flag.
    """
    kb, kd, arm = air.lift_coeff_ns2, air.drag_coeff_nms2, air.arm_length_m
    wmax2 = air.rotor_max_radps**2
    s = thrust_n / kb
    a = torque_body_nm[0] / (kb * arm)
    b = torque_body_nm[1] / (kb * arm)
    c = torque_body_nm[2] / kd
    saturated = False
    if not (s == s and a == a and b == b and c == c):  # NaN from a corrupt input
        s, a, b, c, saturated = 0.0, 0.0, 0.0, 0.0, True
    if s < 0.0 or s > 4.0 * wmax2:
        s, saturated = (0.0 if s < 0.0 else 4.0 * wmax2), True
    # pair means m24 = (s + c)/4 and m13 = (s - c)/4 must lie in [0, wmax2]
    c_lim = min(s, 4.0 * wmax2 - s)
    if abs(c) > c_lim:
        c, saturated = math.copysign(c_lim, c), True
    m24, m13 = 0.25 * (s + c), 0.25 * (s - c)
    room24 = min(m24, wmax2 - m24)
    room13 = min(m13, wmax2 - m13)
    k = 1.0
    if 0.5 * abs(a) > room24:
        k = min(k, 2.0 * room24 / abs(a))
    if 0.5 * abs(b) > room13:
        k = min(k, 2.0 * room13 / abs(b))
    if k < 1.0:
        a, b, saturated = a * k, b * k, True
    w1 = m13 - 0.5 * b
    w2 = m24 + 0.5 * a
    w3 = m13 + 0.5 * b
    w4 = m24 - 0.5 * a
    return (
        math.sqrt(max(w1, 0.0)),
        math.sqrt(max(w2, 0.0)),
        math.sqrt(max(w3, 0.0)),
        math.sqrt(max(w4, 0.0)),
    ), saturated


def thrust_and_torque(rotor_radps: Vec4, air: AirframeParams) -> tuple[float, Vec3]:
    """The paper's mixer rows: total thrust [N] and body torque [N m]."""
    w1, w2, w3, w4 = (w * w for w in rotor_radps)
    kb, kd, arm = air.lift_coeff_ns2, air.drag_coeff_nms2, air.arm_length_m
    return (
        kb * (w1 + w2 + w3 + w4),
        (kb * arm * (w2 - w4), kb * arm * (w3 - w1), kd * (w2 + w4 - w1 - w3)),
    )


class _Consts(NamedTuple):
    """Per-step constants of the derivative (airframe, command, disturbance)."""

    kb_m: float
    kbl_x: float
    kbl_y: float
    kd_z: float
    cyz: float
    czx: float
    cxy: float
    jr_x: float
    jr_y: float
    inv_tau: float
    c1: float
    c2: float
    c3: float
    c4: float
    dax: float
    day: float
    daz: float
    dwx: float
    dwy: float
    dwz: float


def _derivative(y: Sequence[float], k: _Consts) -> tuple[float, ...]:
    """Time derivative of y = (v, q, Omega, rotors); p' = v is applied by the caller."""
    _, _, _, qw, qx, qy, qz, p, q, r, w1, w2, w3, w4 = y
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    u_m = k.kb_m * (s1 + s2 + s3 + s4)
    om_r = w1 - w2 + w3 - w4
    return (
        u_m * 2.0 * (qx * qz + qw * qy) + k.dax,
        u_m * 2.0 * (qy * qz - qw * qx) + k.day,
        u_m * (1.0 - 2.0 * (qx * qx + qy * qy)) + k.daz,
        0.5 * (-qx * p - qy * q - qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q - qx * r + qz * p),
        0.5 * (qw * r + qx * q - qy * p),
        # J^-1 (-Omega x J Omega + G_a + U_T) + d_Omega
        k.cyz * q * r - k.jr_x * om_r * q + k.kbl_x * (s2 - s4) + k.dwx,
        k.czx * p * r + k.jr_y * om_r * p + k.kbl_y * (s3 - s1) + k.dwy,
        k.cxy * p * q + k.kd_z * (s2 + s4 - s1 - s3) + k.dwz,
        (k.c1 - w1) * k.inv_tau,
        (k.c2 - w2) * k.inv_tau,
        (k.c3 - w3) * k.inv_tau,
        (k.c4 - w4) * k.inv_tau,
    )


def step(
    st: RigidBodyState,
    rotor_cmd_radps: Vec4,
    dt_s: float,
    air: AirframeParams,
    dist_acc_enu_mps2: Vec3 = (0.0, 0.0, 0.0),
    dist_ang_body_radps2: Vec3 = (0.0, 0.0, 0.0),
) -> RigidBodyState:
    """Advance one physics step with RK4 (command held); returns the next state."""
    jx, jy, jz = air.inertia_x_kgm2, air.inertia_y_kgm2, air.inertia_z_kgm2
    kb, arm, jr = air.lift_coeff_ns2, air.arm_length_m, air.rotor_inertia_kgm2
    k = _Consts(
        kb / air.mass_kg,
        kb * arm / jx,
        kb * arm / jy,
        air.drag_coeff_nms2 / jz,
        (jy - jz) / jx,
        (jz - jx) / jy,
        (jx - jy) / jz,
        jr / jx,
        jr / jy,
        1.0 / air.motor_time_constant_s,
        *rotor_cmd_radps,
        dist_acc_enu_mps2[0],
        dist_acc_enu_mps2[1],
        dist_acc_enu_mps2[2] - GRAVITY_MPS2,
        *dist_ang_body_radps2,
    )
    x0, y0, z0 = st.pos_enu_m
    v0 = st.vel_enu_mps
    y = (*v0, *st.q_wxyz, *st.omega_body_radps, *st.rotor_radps)
    h2 = 0.5 * dt_s
    d1 = _derivative(y, k)
    y1 = [a + h2 * b for a, b in zip(y, d1, strict=True)]
    d2 = _derivative(y1, k)
    y2 = [a + h2 * b for a, b in zip(y, d2, strict=True)]
    d3 = _derivative(y2, k)
    y3 = [a + dt_s * b for a, b in zip(y, d3, strict=True)]
    d4 = _derivative(y3, k)
    h6 = dt_s / 6.0
    yn = [
        a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(y, d1, d2, d3, d4, strict=True)
    ]
    # position: p' = v, with v taken at the four RK4 stages
    pos = (
        x0 + h6 * (v0[0] + 2.0 * y1[0] + 2.0 * y2[0] + y3[0]),
        y0 + h6 * (v0[1] + 2.0 * y1[1] + 2.0 * y2[1] + y3[1]),
        z0 + h6 * (v0[2] + 2.0 * y1[2] + 2.0 * y2[2] + y3[2]),
    )
    q = quat_normalize((yn[3], yn[4], yn[5], yn[6]))
    rotors = (max(yn[10], 0.0), max(yn[11], 0.0), max(yn[12], 0.0), max(yn[13], 0.0))
    nxt = RigidBodyState(pos, (yn[0], yn[1], yn[2]), q, (yn[7], yn[8], yn[9]), rotors, False)
    if pos[2] > 0.0:
        return nxt
    return _ground_contact(nxt, air, dist_acc_enu_mps2)


def step_semi_implicit(
    st: RigidBodyState,
    rotor_cmd_radps: Vec4,
    dt_s: float,
    air: AirframeParams,
    dist_acc_enu_mps2: Vec3 = (0.0, 0.0, 0.0),
    dist_ang_body_radps2: Vec3 = (0.0, 0.0, 0.0),
) -> RigidBodyState:
    """Advance one physics step, semi-implicit (symplectic) Euler.

    Rotor lag is solved exactly for the held command; body rates are updated
    first, the attitude by the exact exponential map of the new rate, then the
    velocity with the new attitude and the position with the new velocity.
    About four times cheaper than `step` (RK4); tests bound the difference.
    """
    jx, jy, jz = air.inertia_x_kgm2, air.inertia_y_kgm2, air.inertia_z_kgm2
    kb, arm, jr = air.lift_coeff_ns2, air.arm_length_m, air.rotor_inertia_kgm2
    decay = math.exp(-dt_s / air.motor_time_constant_s)
    c1, c2, c3, c4 = rotor_cmd_radps
    o1, o2, o3, o4 = st.rotor_radps
    w1 = c1 + (o1 - c1) * decay
    w2 = c2 + (o2 - c2) * decay
    w3 = c3 + (o3 - c3) * decay
    w4 = c4 + (o4 - c4) * decay
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    om_r = w1 - w2 + w3 - w4
    p, q, r = st.omega_body_radps
    dwx, dwy, dwz = dist_ang_body_radps2
    p2 = p + dt_s * (((jy - jz) * q * r - jr * om_r * q + kb * arm * (s2 - s4)) / jx + dwx)
    q2 = q + dt_s * (((jz - jx) * p * r + jr * om_r * p + kb * arm * (s3 - s1)) / jy + dwy)
    r2 = r + dt_s * (((jx - jy) * p * q + air.drag_coeff_nms2 * (s2 + s4 - s1 - s3)) / jz + dwz)
    omega = (p2, q2, r2)
    qn = quat_integrate(st.q_wxyz, omega, dt_s)
    qw, qx, qy, qz = qn
    u_m = kb * (s1 + s2 + s3 + s4) / air.mass_kg
    vx, vy, vz = st.vel_enu_mps
    dax, day, daz = dist_acc_enu_mps2
    vx += dt_s * (u_m * 2.0 * (qx * qz + qw * qy) + dax)
    vy += dt_s * (u_m * 2.0 * (qy * qz - qw * qx) + day)
    vz += dt_s * (u_m * (1.0 - 2.0 * (qx * qx + qy * qy)) - GRAVITY_MPS2 + daz)
    x, y, z = st.pos_enu_m
    pos = (x + dt_s * vx, y + dt_s * vy, z + dt_s * vz)
    # tuple.__new__, not RigidBodyState(...): the NamedTuple's own __new__ is a
    # Python-level function, slow to call from compiled code five times a tick
    nxt: RigidBodyState = TUPLE_NEW(
        RigidBodyState, (pos, (vx, vy, vz), qn, omega, (w1, w2, w3, w4), False)
    )
    if pos[2] > 0.0:
        return nxt
    return _ground_contact(nxt, air, dist_acc_enu_mps2)


def _ground_contact(
    st: RigidBodyState, air: AirframeParams, dist_acc_enu_mps2: Vec3
) -> RigidBodyState:
    """The ground plane z = 0: no sinking; on it and unable to lift off, at rest."""
    x, y, z = st.pos_enu_m
    if z > 0.0:
        return st
    qw, qx, qy, qz = st.q_wxyz
    thrust_n = air.lift_coeff_ns2 * sum(w * w for w in st.rotor_radps)
    lift_mps2 = thrust_n / air.mass_kg * (1.0 - 2.0 * (qx * qx + qy * qy))
    vz = st.vel_enu_mps[2]
    if lift_mps2 + dist_acc_enu_mps2[2] > GRAVITY_MPS2 and vz >= 0.0:
        # lifting off: stay on the plane this step, keep the climb
        return st._replace(pos_enu_m=(x, y, 0.0))
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return RigidBodyState(
        (x, y, 0.0),
        (0.0, 0.0, 0.0),
        quat_from_euler_zyx(0.0, 0.0, yaw),
        (0.0, 0.0, 0.0),
        st.rotor_radps,
        True,
    )

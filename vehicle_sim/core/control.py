"""Adaptive integral backstepping: position loop and attitude loop (pure, plain floats).

Position loop (derived here, not copied: paper-notes items 3 and 4). With
e1 = P - Pd, zeta1 = int e1, Z1 = |e1|^2/2 + gamma1 |zeta1|^2/2:

    mu1 = Pd' - k1 e1 - gamma1 zeta1      (the paper prints +gamma1 zeta1)
    e2  = V - mu1
    mu1' = Pd'' - k1 (V - Pd') - gamma1 e1
    F/m = -e1 - k2 e2 + mu1' + g t3 - d_hat      (force, gravity included once)
    d_hat' = lambda1 e2

so that Z2 = Z1 + |e2|^2/2 + |d - d_hat|^2/(2 lambda1) has
Z2' = -k1 |e1|^2 - k2 |e2|^2 for a constant disturbance d. Thrust and desired
angles (ZYX Euler, z up): U = |F|, phi_d = asin((Fx s_psi - Fy c_psi)/U),
theta_d = atan2(Fx c_psi + Fy s_psi, Fz).

Attitude loop on Theta = (roll, pitch, yaw) with Theta' = Pi(Theta) Omega.
Theta_d passes the first-order command filter (Theta_f, Theta_f'). With
e3 = Theta - Theta_f, zeta2 = int e3, Z3 = |e3|^2/2 + gamma2 |zeta2|^2/2:

    mu2 = Theta_f' - k3 e3 - gamma2 zeta2        (desired Euler rates)
    Omega_d = Pi^-1 mu2,  e4 = Omega - Omega_d
    Omega' wanted = -Pi^T e3 - k4 e4 + Omega_d' - dOmega_hat
    U_T = J Omega'_wanted + Omega x J Omega - G_a
    dOmega_hat' = lambda2 e4

giving Z4 = Z3 + |e4|^2/2 + |d - d_hat|^2/(2 lambda2) with
Z4' = -k3 |e3|^2 - k4 |e4|^2. Omega_d' comes from a second first-order filter
(command-filtered backstepping), which avoids differentiating Pi^-1 mu2.

Anti-windup: integrals and estimates are box-bounded, and frozen on any step
where thrust, tilt or a rotor saturated (conditional integration). Far from
the reference, e1 is saturated to v_max / k1 (so mu1 asks for at most v_max
more than Pd'): a 30 m setpoint jump cruises and brakes instead of diving.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

from vehicle_sim.core.params import GRAVITY_MPS2, AirframeParams, AttitudeGains, PositionGains
from vehicle_sim.core.rotation import TUPLE_NEW as _TUPLE_NEW
from vehicle_sim.core.rotation import Quat, Vec3, euler_zyx_from_quat, wrap_pi

ZERO3: Vec3 = (0.0, 0.0, 0.0)


def _clip(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


class Reference(NamedTuple):
    """Position reference for the tracker, world ENU."""

    pos_enu_m: Vec3
    vel_enu_mps: Vec3 = ZERO3
    acc_enu_mps2: Vec3 = ZERO3
    yaw_rad: float = 0.0


class PositionState(NamedTuple):
    integral_m_s: Vec3 = ZERO3
    dist_hat_mps2: Vec3 = ZERO3


class AttitudeCommand(NamedTuple):
    thrust_n: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    saturated: bool


class PositionOutput(NamedTuple):
    command: AttitudeCommand
    state: PositionState
    e1_m: Vec3
    e2_mps: Vec3


def position_errors(
    pos_enu_m: Vec3, vel_enu_mps: Vec3, ref: Reference, st: PositionState, gains: PositionGains
) -> tuple[Vec3, Vec3, bool]:
    """e1 (saturated, see `PositionGains.approach_speed_max_mps`), e2, and whether
    e1 was saturated. Within |e1| <= v_max / k1 this is the plain derivation."""
    k1, g1 = gains.k1_per_s, gains.gamma1_per_s2
    ex = pos_enu_m[0] - ref.pos_enu_m[0]
    ey = pos_enu_m[1] - ref.pos_enu_m[1]
    ez = pos_enu_m[2] - ref.pos_enu_m[2]
    n = math.sqrt(ex * ex + ey * ey + ez * ez)
    e_max = gains.approach_speed_max_mps / k1
    clipped = n > e_max
    if clipped:
        ex, ey, ez = ex * e_max / n, ey * e_max / n, ez * e_max / n
    zi = st.integral_m_s
    e2 = (
        vel_enu_mps[0] - (ref.vel_enu_mps[0] - k1 * ex - g1 * zi[0]),
        vel_enu_mps[1] - (ref.vel_enu_mps[1] - k1 * ey - g1 * zi[1]),
        vel_enu_mps[2] - (ref.vel_enu_mps[2] - k1 * ez - g1 * zi[2]),
    )
    return (ex, ey, ez), e2, clipped


def lyapunov_position(
    e1_m: Vec3, e2_mps: Vec3, st: PositionState, gains: PositionGains, dist_true_mps2: Vec3 = ZERO3
) -> float:
    """Z2 of the position loop (test and diagnostics)."""
    z = 0.5 * sum(e * e for e in e1_m) + 0.5 * sum(e * e for e in e2_mps)
    z += 0.5 * gains.gamma1_per_s2 * sum(i * i for i in st.integral_m_s)
    if gains.adaptive and gains.lambda1_per_s > 0.0:
        z += sum((d - h) ** 2 for d, h in zip(dist_true_mps2, st.dist_hat_mps2, strict=True)) / (
            2.0 * gains.lambda1_per_s
        )
    return z


def thrust_vector_to_attitude(
    force_enu_n: Vec3, yaw_rad: float, air: AirframeParams, gains: PositionGains
) -> AttitudeCommand:
    """Limit the force vector (thrust and tilt) and convert it to thrust + angles."""
    fx, fy, fz = force_enu_n
    u_max = air.thrust_max_n
    u_min = gains.thrust_min_fraction * u_max
    saturated = False
    if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
        fx, fy, fz, saturated = 0.0, 0.0, air.weight_n, True
    if fz < u_min:
        fz, saturated = u_min, True
    elif fz > u_max:
        fz, saturated = u_max, True
    h = math.hypot(fx, fy)
    h_max = min(fz * math.tan(gains.tilt_max_rad), math.sqrt(max(u_max * u_max - fz * fz, 0.0)))
    if h > h_max:
        scale = h_max / h
        fx, fy, saturated = fx * scale, fy * scale, True
    u = math.sqrt(fx * fx + fy * fy + fz * fz)
    s, c = math.sin(yaw_rad), math.cos(yaw_rad)
    arg = (fx * s - fy * c) / u
    roll = math.asin(1.0 if arg > 1.0 else (-1.0 if arg < -1.0 else arg))
    pitch = math.atan2(fx * c + fy * s, fz)
    cmd: AttitudeCommand = _TUPLE_NEW(AttitudeCommand, (u, roll, pitch, yaw_rad, saturated))
    return cmd


def position_control(
    pos_enu_m: Vec3,
    vel_enu_mps: Vec3,
    ref: Reference,
    st: PositionState,
    dt_s: float,
    air: AirframeParams,
    gains: PositionGains,
    freeze_integrators: bool = False,
) -> PositionOutput:
    """One step of the position loop; returns the attitude command and next state.

    Integrals are frozen when the command saturates or `freeze_integrators`.
    """
    k1, k2, g1 = gains.k1_per_s, gains.k2_per_s, gains.gamma1_per_s2
    e1, e2, clipped = position_errors(pos_enu_m, vel_enu_mps, ref, st, gains)
    # mu1' = Pd'' - k1 e1' - gamma1 e1; a saturated e1 has (nearly) no rate of change
    k1_rate = 0.0 if clipped else k1
    m = air.mass_kg
    f = []
    for i in range(3):
        mu1_dot = ref.acc_enu_mps2[i] - k1_rate * (vel_enu_mps[i] - ref.vel_enu_mps[i]) - g1 * e1[i]
        a = -e1[i] - k2 * e2[i] + mu1_dot - st.dist_hat_mps2[i]
        f.append(m * a)
    f[2] += m * GRAVITY_MPS2
    cmd = thrust_vector_to_attitude((f[0], f[1], f[2]), ref.yaw_rad, air, gains)
    if cmd.saturated or clipped or freeze_integrators:
        nxt = st
    else:
        lim_i = gains.integral_limit_m_s
        lam = gains.lambda1_per_s if gains.adaptive else 0.0
        lim_d = gains.dist_hat_limit_mps2
        # integral separation: the integral only acts near the reference, so a
        # climb or a long transient does not charge it (the estimate d_hat does
        # the steady work and has no such slow mode)
        near = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2] <= gains.integral_zone_m**2
        di = dt_s if near else 0.0
        zi, dh = st.integral_m_s, st.dist_hat_mps2
        integral = (
            _clip(zi[0] + e1[0] * di, lim_i),
            _clip(zi[1] + e1[1] * di, lim_i),
            _clip(zi[2] + e1[2] * di, lim_i),
        )
        dist_hat = (
            _clip(dh[0] + lam * e2[0] * dt_s, lim_d),
            _clip(dh[1] + lam * e2[1] * dt_s, lim_d),
            _clip(dh[2] + lam * e2[2] * dt_s, lim_d),
        )
        nxt = _TUPLE_NEW(PositionState, (integral, dist_hat))
    out: PositionOutput = _TUPLE_NEW(PositionOutput, (cmd, nxt, e1, e2))
    return out


class AttitudeState(NamedTuple):
    theta_f_rad: Vec3 = ZERO3
    """Command-filtered desired (roll, pitch, yaw)."""
    omega_f_radps: Vec3 = ZERO3
    """Filtered desired body rate (its derivative feeds forward)."""
    integral_rad_s: Vec3 = ZERO3
    dist_hat_radps2: Vec3 = ZERO3


def attitude_state_from(q_wxyz: Quat) -> AttitudeState:
    """Start the filters at the current attitude (no initial transient)."""
    return AttitudeState(euler_zyx_from_quat(q_wxyz), ZERO3, ZERO3, ZERO3)


_COS_PITCH_MIN = 0.05  # keeps Pi(Theta) finite near |pitch| = 90 deg


@functools.lru_cache(maxsize=64)
def _filter_alpha(dt_s: float, tau_s: float) -> float:
    """Exact discrete gain of a first-order filter over one step."""
    return 1.0 - math.exp(-dt_s / tau_s)


def attitude_control(
    q_wxyz: Quat,
    omega_body_radps: Vec3,
    rotor_radps: tuple[float, float, float, float],
    cmd: AttitudeCommand,
    st: AttitudeState,
    dt_s: float,
    air: AirframeParams,
    gains: AttitudeGains,
    freeze_integrators: bool = False,
) -> tuple[Vec3, AttitudeState]:
    """One step of the attitude loop: body torque [N m] and next state.

    `freeze_integrators` is set by the caller when thrust, tilt or a rotor
    saturated, or the vehicle is on the ground (conditional integration).
    """
    roll, pitch, yaw = euler_zyx_from_quat(q_wxyz)
    p, q, r = omega_body_radps
    tau_f = gains.command_filter_time_constant_s
    tf = st.theta_f_rad
    # command filter: derivative from the filter equation, then exact update
    dyaw_cmd = wrap_pi(cmd.yaw_rad - tf[2])
    tf_dot = ((cmd.roll_rad - tf[0]) / tau_f, (cmd.pitch_rad - tf[1]) / tau_f, dyaw_cmd / tau_f)
    ymax = gains.yaw_rate_max_radps
    tf_dot = (tf_dot[0], tf_dot[1], _clip(tf_dot[2], ymax))
    e3 = (wrap_pi(roll - tf[0]), pitch - tf[1], wrap_pi(yaw - tf[2]))
    g2, k3, k4 = gains.gamma2_per_s2, gains.k3_per_s, gains.k4_per_s
    zi = st.integral_rad_s
    mu2x = tf_dot[0] - k3 * e3[0] - g2 * zi[0]
    mu2y = tf_dot[1] - k3 * e3[1] - g2 * zi[1]
    mu2z = tf_dot[2] - k3 * e3[2] - g2 * zi[2]
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    if abs(cp) < _COS_PITCH_MIN:
        cp = math.copysign(_COS_PITCH_MIN, cp)
    tp = sp / cp
    # Omega_d = Pi^-1 mu2
    odx = mu2x - sp * mu2z
    ody = cr * mu2y + sr * cp * mu2z
    odz = -sr * mu2y + cr * cp * mu2z
    tau_r = gains.rate_filter_time_constant_s
    ofx, ofy, ofz = st.omega_f_radps
    e4x, e4y, e4z = p - odx, q - ody, r - odz
    # Pi^T e3 with Pi = [[1, sr tp, cr tp], [0, cr, -sr], [0, sr/cp, cr/cp]]
    e30, e31, e32 = e3
    pte0 = e30
    pte1 = sr * tp * e30 + cr * e31 + sr / cp * e32
    pte2 = cr * tp * e30 - sr * e31 + cr / cp * e32
    dhx, dhy, dhz = st.dist_hat_radps2
    accx = -pte0 - k4 * e4x + (odx - ofx) / tau_r - dhx
    accy = -pte1 - k4 * e4y + (ody - ofy) / tau_r - dhy
    accz = -pte2 - k4 * e4z + (odz - ofz) / tau_r - dhz
    jx, jy, jz = air.inertia_x_kgm2, air.inertia_y_kgm2, air.inertia_z_kgm2
    om_r = rotor_radps[0] - rotor_radps[1] + rotor_radps[2] - rotor_radps[3]
    jr = air.rotor_inertia_kgm2
    # U_T = J acc + Omega x J Omega - G_a,  G_a = (-jr om_r q, jr om_r p, 0)
    torque = (
        jx * accx + (jz - jy) * q * r + jr * om_r * q,
        jy * accy + (jx - jz) * p * r - jr * om_r * p,
        jz * accz + (jy - jx) * p * q,
    )
    a_f = _filter_alpha(dt_s, tau_f)
    a_r = _filter_alpha(dt_s, tau_r)
    new_tf = (
        tf[0] + a_f * (cmd.roll_rad - tf[0]),
        tf[1] + a_f * (cmd.pitch_rad - tf[1]),
        wrap_pi(tf[2] + _clip(a_f * dyaw_cmd, ymax * dt_s)),
    )
    new_of = (ofx + a_r * (odx - ofx), ofy + a_r * (ody - ofy), ofz + a_r * (odz - ofz))
    if freeze_integrators:
        new_i, new_d = zi, st.dist_hat_radps2
    else:
        li = gains.integral_limit_rad_s
        lam = dt_s * (gains.lambda2_per_s if gains.adaptive else 0.0)
        ld = gains.dist_hat_limit_radps2
        new_i = (
            _clip(zi[0] + e30 * dt_s, li),
            _clip(zi[1] + e31 * dt_s, li),
            _clip(zi[2] + e32 * dt_s, li),
        )
        new_d = (
            _clip(dhx + lam * e4x, ld),
            _clip(dhy + lam * e4y, ld),
            _clip(dhz + lam * e4z, ld),
        )
    # tuple.__new__, not AttitudeState(...): see dynamics.step_semi_implicit
    att: AttitudeState = _TUPLE_NEW(AttitudeState, (new_tf, new_of, new_i, new_d))
    return torque, att

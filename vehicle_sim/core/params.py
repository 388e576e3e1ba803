"""Vehicle and controller parameters: frozen dataclasses, one unit per field.

The airframe values are Table 1 of the paper (a 28 g "+" quadrotor). Everything
the paper leaves open (rotor speed limit, motor lag, gains, filters, limits) is
named here with the reason for its value, so a scenario file can override it.

Frames used across the core: world ENU (x east, y north, z up), body FLU
(x forward, y left, z up). Rotor layout of the "+" frame, seen from above:
rotor 1 on +x (front), 2 on +y (left), 3 on -x (back), 4 on -y (right);
rotors 1 and 3 spin counter-clockwise (+z), 2 and 4 clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class AirframeParams:
    """Rigid body and rotor model (Table 1, plus our choices for what it omits)."""

    mass_kg: float = 2.80e-2
    arm_length_m: float = 2.30e-2
    inertia_x_kgm2: float = 3.67e-5
    inertia_y_kgm2: float = 3.67e-5
    inertia_z_kgm2: float = 8.34e-5
    rotor_inertia_kgm2: float = 1.0e-6
    lift_coeff_ns2: float = 9.23e-8
    """k_b: thrust of one rotor = k_b * omega^2 [N s^2]."""
    drag_coeff_nms2: float = 3.03e-8
    """k_d: reaction torque of one rotor = k_d * omega^2 [N m s^2]."""
    thrust_to_weight: float = 2.25
    """Sets the rotor speed limit; 2 to 2.5 is typical for a 28 g vehicle."""
    motor_time_constant_s: float = 0.015
    """First-order lag from commanded to actual rotor speed."""
    body_radius_m: float = 0.06
    """Radius of a sphere enclosing arms and propellers: contact distance."""

    @cached_property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY_MPS2

    @cached_property
    def rotor_max_radps(self) -> float:
        """Per-rotor speed limit giving `thrust_to_weight` with all four rotors."""
        return math.sqrt(self.thrust_to_weight * self.weight_n / (4.0 * self.lift_coeff_ns2))

    @cached_property
    def hover_rotor_radps(self) -> float:
        return math.sqrt(self.weight_n / (4.0 * self.lift_coeff_ns2))

    @cached_property
    def thrust_max_n(self) -> float:
        return 4.0 * self.lift_coeff_ns2 * self.rotor_max_radps**2


@dataclass(frozen=True)
class PositionGains:
    """Adaptive integral backstepping position loop (see control.py for the law).

    Chosen by simulation for a 1 m step settling in under 3 s with under 20 %
    overshoot while the estimator follows the paper's slow disturbance.
    """

    k1_per_s: float = 2.2
    k2_per_s: float = 3.5
    gamma1_per_s2: float = 0.1
    """Integral gain. Kept small: the adaptive estimate does the heavy lifting."""
    lambda1_per_s: float = 4.0
    """Adaptation rate of the translational disturbance estimate."""
    integral_zone_m: float = 0.2
    """The position-error integral only runs while |e1| is below this."""
    integral_limit_m_s: float = 2.0
    """Box bound on each component of the position-error integral (anti-windup)."""
    dist_hat_limit_mps2: float = 3.0
    """Box bound on each component of the disturbance estimate (projection)."""
    approach_speed_max_mps: float = 4.0
    """Bound on the virtual control's pull toward a far reference (|k1 e1|)."""
    tilt_max_rad: float = math.radians(35.0)
    thrust_min_fraction: float = 0.1
    """Lower thrust bound as a fraction of the maximum (keeps attitude authority)."""
    adaptive: bool = True
    """Switch for the disturbance estimator (off = plain integral backstepping)."""


@dataclass(frozen=True)
class AttitudeGains:
    """Adaptive integral backstepping attitude loop on ZYX Euler angles."""

    k3_per_s: float = 14.0
    k4_per_s: float = 22.0
    gamma2_per_s2: float = 2.0
    lambda2_per_s: float = 40.0
    """Adaptation rate of the rotational disturbance estimate."""
    integral_limit_rad_s: float = 0.2
    dist_hat_limit_radps2: float = 5.0
    command_filter_time_constant_s: float = 0.03
    """First-order filter on the desired attitude (the paper's command filter)."""
    rate_filter_time_constant_s: float = 0.01
    """First-order filter that differentiates the desired body rate."""
    yaw_rate_max_radps: float = 2.0
    adaptive: bool = True


@dataclass(frozen=True)
class Rates:
    """Loop rates. Physics and attitude share one step; position runs slower."""

    physics_hz: float = 500.0
    control_hz: float = 100.0
    """Formation law + position loop; also the lockstep tick."""
    integrator: str = "semi_implicit_euler"
    """"semi_implicit_euler" (default, ~4x cheaper) or "rk4" (the reference)."""

    @property
    def substeps(self) -> int:
        n = round(self.physics_hz / self.control_hz)
        if n < 1 or abs(n * self.control_hz - self.physics_hz) > 1e-9:
            raise ValueError("physics_hz must be an integer multiple of control_hz")
        return n

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / self.physics_hz

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_hz


@dataclass(frozen=True)
class VehicleParams:
    """Everything one simulated vehicle needs."""

    airframe: AirframeParams = AirframeParams()
    position: PositionGains = PositionGains()
    attitude: AttitudeGains = AttitudeGains()
    rates: Rates = Rates()

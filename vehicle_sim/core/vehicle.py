"""One vehicle's onboard loops: position control at the control rate, then
attitude control, mixer and physics at the physics rate (pure, state in, state out).

`control_tick` is the one function both the in-process swarm runner and the
vehicle process call, so the two produce the same trajectories.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from vehicle_sim.core import dynamics
from vehicle_sim.core.control import (
    ZERO3,
    AttitudeCommand,
    AttitudeState,
    PositionState,
    Reference,
    attitude_control,
    attitude_state_from,
    position_control,
)
from vehicle_sim.core.dynamics import RigidBodyState
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.core.rotation import TUPLE_NEW, Vec3


@dataclass(frozen=True)
class Disturbance:
    """The paper's disturbance, read as accelerations (paper-notes item 6).

    d_V(t) = acc_amplitude_mps2 * sin(omega t) on the translational dynamics
    (world ENU) and d_Omega(t) = ang_amplitude_radps2 * sin(omega t) on the
    rotational dynamics (body FLU).
    """

    acc_amplitude_mps2: Vec3 = (0.0, 0.0, 0.0)
    ang_amplitude_radps2: Vec3 = (0.0, 0.0, 0.0)
    omega_radps: float = 0.1

    def at(self, t_s: float) -> tuple[Vec3, Vec3]:
        s = math.sin(self.omega_radps * t_s)
        a, b = self.acc_amplitude_mps2, self.ang_amplitude_radps2
        return (a[0] * s, a[1] * s, a[2] * s), (b[0] * s, b[1] * s, b[2] * s)

    @property
    def active(self) -> bool:
        return any(self.acc_amplitude_mps2) or any(self.ang_amplitude_radps2)


PAPER_DISTURBANCE = Disturbance((-0.3, 0.2, 0.2), (-0.3, 0.2, 0.2), 0.1)
NO_DISTURBANCE = Disturbance()


_INTEGRATORS = {"rk4": dynamics.step, "semi_implicit_euler": dynamics.step_semi_implicit}


class VehicleState(NamedTuple):
    body: RigidBodyState
    position: PositionState
    attitude: AttitudeState
    command: AttitudeCommand
    rotor_saturated: bool
    e1_m: Vec3
    """Position error of the tracker at the last control tick."""


def initial_vehicle_state(body: RigidBodyState, params: VehicleParams) -> VehicleState:
    air = params.airframe
    hover = AttitudeCommand(air.weight_n if not body.landed else 0.0, 0.0, 0.0, 0.0, False)
    return VehicleState(
        body, PositionState(), attitude_state_from(body.q_wxyz), hover, False, (0.0, 0.0, 0.0)
    )


def control_tick(
    vs: VehicleState,
    ref: Reference,
    t_s: float,
    params: VehicleParams,
    disturbance: Disturbance = NO_DISTURBANCE,
    idle: bool = False,
) -> VehicleState:
    """Advance one control period starting at time t_s.

    `idle`: rotors stopped (disarmed, or armed on the ground), controllers reset.
    """
    air, rates = params.airframe, params.rates
    body = vs.body
    if idle:
        integrate = _INTEGRATORS[rates.integrator]
        for _ in range(rates.substeps):
            body = integrate(body, (0.0, 0.0, 0.0, 0.0), rates.physics_dt_s, air)
        return initial_vehicle_state(body, params)
    out = position_control(
        body.pos_enu_m,
        body.vel_enu_mps,
        ref,
        vs.position,
        rates.control_dt_s,
        air,
        params.position,
        freeze_integrators=body.landed or vs.rotor_saturated,
    )
    cmd = out.command
    att = vs.attitude
    dt = rates.physics_dt_s
    saturated = False
    integrate = _INTEGRATORS[rates.integrator]
    # the paper's disturbance varies over tens of seconds: held over one tick
    if disturbance.active and not body.landed:
        d_acc, d_ang = disturbance.at(t_s)
    else:
        d_acc, d_ang = ZERO3, ZERO3
    for _ in range(rates.substeps):
        torque, att = attitude_control(
            body.q_wxyz,
            body.omega_body_radps,
            body.rotor_radps,
            cmd,
            att,
            dt,
            air,
            params.attitude,
            freeze_integrators=cmd.saturated or saturated or body.landed,
        )
        rotor_cmd, saturated = dynamics.mix(cmd.thrust_n, torque, air)
        body = integrate(body, rotor_cmd, dt, air, d_acc, d_ang)
    nxt: VehicleState = TUPLE_NEW(VehicleState, (body, out.state, att, cmd, saturated, out.e1_m))
    return nxt

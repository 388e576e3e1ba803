"""Small helpers shared by the core tests (no sockets, no clock)."""

from __future__ import annotations

from dataclasses import replace

from vehicle_sim.core.control import Reference
from vehicle_sim.core.dynamics import RigidBodyState
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.core.vehicle import (
    NO_DISTURBANCE,
    Disturbance,
    VehicleState,
    control_tick,
    initial_vehicle_state,
)


def fly(
    body: RigidBodyState,
    ref: Reference,
    duration_s: float,
    params: VehicleParams = VehicleParams(),
    disturbance: Disturbance = NO_DISTURBANCE,
    t0_s: float = 0.0,
    state: VehicleState | None = None,
) -> list[tuple[float, VehicleState]]:
    """Track a fixed reference; returns (t, state) after every control tick."""
    vs = state if state is not None else initial_vehicle_state(body, params)
    dt = params.rates.control_dt_s
    out = []
    for k in range(round(duration_s / dt)):
        t = t0_s + k * dt
        vs = control_tick(vs, ref, t, params, disturbance)
        out.append((t + dt, vs))
    return out


def without_adaptation(params: VehicleParams) -> VehicleParams:
    return replace(
        params,
        position=replace(params.position, adaptive=False),
        attitude=replace(params.attitude, adaptive=False),
    )

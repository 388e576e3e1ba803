"""What runs on one vehicle each control tick: sense obstacles, formation law,
reference agent, tracker, physics. Pure: every input arrives as an argument.

The in-process swarm runner and the vehicle process both call `onboard_tick`
with the same kind of information (the leader state at the tick time, the
neighbours' agent states at the tick time, the obstacles), so a lockstep
multi-process run and an in-process run compute the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

from protocol.named_values import FormAvd
from vehicle_sim.autopilot import guards
from vehicle_sim.autopilot import modes as autopilot
from vehicle_sim.autopilot.modes import AutopilotParams, AutopilotState, Mode
from vehicle_sim.core.control import Reference
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.core.rotation import Vec3
from vehicle_sim.core.vehicle import NO_DISTURBANCE, Disturbance, VehicleState, control_tick
from vehicle_sim.formation.law import (
    AgentState,
    FormationGains,
    LeaderState,
    ObstacleContact,
    formation_accel,
    step_agent,
)
from world.obstacles import Obstacle

if TYPE_CHECKING:
    from world.scenario import Scenario

METHODS = ("proposed", "apf")
"""The obstacle-avoidance methods: the paper's (nearest surface point, bounded
repulsion) and the APF baseline."""


@dataclass(frozen=True)
class OnboardConfig:
    vehicle: VehicleParams
    formation: FormationGains
    method: str = "proposed"
    """"proposed" (nearest surface point, bounded repulsion) or "apf" (baseline)."""
    disturbance: Disturbance = NO_DISTURBANCE


def onboard_config(scn: Scenario, method: str) -> OnboardConfig:
    """The core's configuration of a scenario flown with `method`."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    return OnboardConfig(scn.vehicle, scn.formation, method, scn.disturbance)


class OnboardState(NamedTuple):
    vehicle: VehicleState
    agent: AgentState


class TickInfo(NamedTuple):
    """Diagnostics of one tick, for logs and metrics."""

    accel_cmd_enu_mps2: Vec3
    avoiding: bool
    prohibited_vehicle: bool
    prohibited_obstacle: bool


def form_avd(info: TickInfo) -> int:
    """The FORM_AVD bits (protocol.named_values) of one tick's flags."""
    return (
        (FormAvd.AVOIDING if info.avoiding else 0)
        | (FormAvd.NEAR_VEHICLE if info.prohibited_vehicle else 0)
        | (FormAvd.NEAR_OBSTACLE if info.prohibited_obstacle else 0)
    )


def sense_obstacles(
    obstacles: Sequence[Obstacle], t_s: float, pos_enu_m: Vec3, cfg: OnboardConfig
) -> list[ObstacleContact]:
    """Nearest points of the obstacles that can act on a vehicle at `pos_enu_m`."""
    g = cfg.formation
    reach = g.obstacle_zone.avoidance_m if cfg.method == "proposed" else g.apf_influence_m
    out: list[ObstacleContact] = []
    x, y, z = pos_enu_m
    for ob in obstacles:
        centre = ob.centroid_enu_at(t_s)
        if cfg.method == "apf":
            # the classic APF sees a sphere about the centroid holding the whole mesh
            dc = math.dist(centre, pos_enu_m) - ob.centroid_radius_m
            if not dc < reach:
                continue
            hit = ob.nearest_enu(t_s, x, y, z)
        else:
            hit = ob.nearest_enu(t_s, x, y, z, max_distance_m=reach)
        if hit is None:
            continue
        nearest, sd = hit
        out.append(ObstacleContact(nearest, sd, centre, ob.centroid_radius_m))
    return out


def onboard_tick(
    st: OnboardState,
    t_s: float,
    offset_enu_m: Vec3,
    leader: LeaderState | None,
    leader_weight: float,
    neighbours: Sequence[tuple[float, AgentState, Vec3]],
    others_pos_enu_m: Sequence[Vec3],
    obstacles: Sequence[Obstacle],
    cfg: OnboardConfig,
) -> tuple[OnboardState, TickInfo]:
    """One control period of one vehicle, from t_s to t_s + dt."""
    dt = cfg.vehicle.rates.control_dt_s
    contacts = sense_obstacles(obstacles, t_s, st.agent.pos_enu_m, cfg)
    out = formation_accel(
        st.agent,
        offset_enu_m,
        leader,
        leader_weight,
        neighbours,
        others_pos_enu_m,
        contacts,
        cfg.formation,
        cfg.method,
    )
    ref = Reference(st.agent.pos_enu_m, st.agent.vel_enu_mps, out.accel_enu_mps2, 0.0)
    vehicle = control_tick(st.vehicle, ref, t_s, cfg.vehicle, cfg.disturbance)
    agent = step_agent(st.agent, out.accel_enu_mps2, dt, cfg.formation.speed_max_mps)
    info = TickInfo(
        out.accel_enu_mps2, out.avoiding, out.prohibited_vehicle, out.prohibited_obstacle
    )
    return OnboardState(vehicle, agent), info


class FormationInputs(NamedTuple):
    """What a vehicle knows of the formation at one tick (from the links)."""

    offset_enu_m: Vec3
    leader: LeaderState | None
    leader_weight: float
    neighbours: Sequence[tuple[float, AgentState, Vec3]]
    others_pos_enu_m: Sequence[Vec3]


def vehicle_tick(
    st: OnboardState,
    ap: AutopilotState,
    t_s: float,
    inputs: FormationInputs | None,
    obstacles: Sequence[Obstacle],
    cfg: OnboardConfig,
    ap_params: AutopilotParams,
    world_t_s: float | None = None,
) -> tuple[OnboardState, AutopilotState, TickInfo]:
    """One control period of one vehicle with its autopilot: the single code path
    of the in-process runner and the vehicle process.

    In formation mode the formation law drives the reference agent; in every
    other mode the autopilot's carrot drives the tracker and the agent is kept
    on the vehicle, so formation flight starts from where the vehicle is. The
    geofence and the manual-control loss are checked in every mode
    (vehicle_sim.autopilot.guards) after the mode logic.

    `t_s` is the vehicle's own clock (mode timers); `world_t_s` the mission time
    at which obstacles and disturbances are evaluated. They are the same in the
    in-process and lockstep runs; in real time a vehicle estimates the mission
    time from the leader messages it receives.
    """
    world = t_s if world_t_s is None else world_t_s
    body = st.vehicle.body
    ap = autopilot.update(ap, body, t_s, cfg.vehicle.rates.control_dt_s, ap_params)
    ap = guards.step(ap, body, t_s, ap_params)  # geofence and manual-control loss, every mode
    if ap.mode == Mode.FORMATION and inputs is not None:
        nxt, info = onboard_tick(
            st,
            world,
            inputs.offset_enu_m,
            inputs.leader,
            inputs.leader_weight,
            inputs.neighbours,
            inputs.others_pos_enu_m,
            obstacles,
            cfg,
        )
        return nxt, ap, info
    ref = autopilot.reference(ap, body, ap_params)
    vehicle = control_tick(
        st.vehicle, ref, world, cfg.vehicle, cfg.disturbance, idle=autopilot.motors_idle(ap, body)
    )
    agent = AgentState(vehicle.body.pos_enu_m, vehicle.body.vel_enu_mps)
    return OnboardState(vehicle, agent), ap, TickInfo((0.0, 0.0, 0.0), False, False, False)

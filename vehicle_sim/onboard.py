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
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, NamedTuple

from protocol.run_modes import METHODS
from vehicle_sim.autopilot import guards
from vehicle_sim.autopilot import modes as autopilot
from vehicle_sim.autopilot.modes import AutopilotParams, AutopilotState, Mode
from vehicle_sim.core.barriers import (
    SafetyOutput,
    SafetyParams,
    hold_time_s,
    obstacle_reach_m,
    pair_reach_m,
    ramped,
    safe_accel,
)
from vehicle_sim.core.control import Reference
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.core.rotation import TUPLE_NEW, Vec3
from vehicle_sim.core.vehicle import NO_DISTURBANCE, Disturbance, VehicleState, control_tick
from vehicle_sim.formation.law import (
    AgentState,
    FormationGains,
    LeaderState,
    ObstacleContact,
    formation_accel,
    step_agent,
)
from vehicle_sim.formation.trap import (
    ESCAPE_SPEED_MPS,
    EXIT_ERROR_M,
    LOOKAHEAD_M,
    NOT_TRAPPED,
    PREDICT_S,
    REPLAN_MIN_S,
    REPLAN_S,
    TrapState,
    bound_neighbours,
    carrot,
    escape_accel,
    update_hold,
)
from vehicle_sim.tick_info import TickInfo
from world.contacts import Sensed, law_contacts, sense, surface_points
from world.obstacles import Obstacle
from world.paths import in_sight, plan_path

if TYPE_CHECKING:
    from world.scenario import Scenario


@dataclass(frozen=True)
class OnboardConfig:
    vehicle: VehicleParams
    formation: FormationGains
    method: str = "proposed"
    """"proposed" (nearest surface point, bounded repulsion) or "apf" (baseline)."""
    disturbance: Disturbance = NO_DISTURBANCE
    safety: SafetyParams = field(default_factory=SafetyParams)
    """The safety filter (on by default; `enabled=False` is the paper's law)."""


def onboard_config(scn: Scenario, method: str, safety: bool = True) -> OnboardConfig:
    """The core's configuration of a scenario flown with `method`, with or
    without the safety filter (its tuning from the scenario's [safety] table)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    return OnboardConfig(
        scn.vehicle, scn.formation, method, scn.disturbance, replace(scn.safety, enabled=safety)
    )


class OnboardState(NamedTuple):
    vehicle: VehicleState
    agent: AgentState
    trap: TrapState = NOT_TRAPPED
    """The concave-trap monitor and escape path (vehicle_sim.formation.trap)."""
    correction_enu_mps2: Vec3 = (0.0, 0.0, 0.0)
    """What the safety filter (or the trap's escape) added to the law's
    acceleration over the last tick; it turns at most at the jerk limit (zero
    when nothing is near: the law's command then goes through unchanged)."""


def sense_obstacles(
    obstacles: Sequence[Obstacle], t_s: float, pos_enu_m: Vec3, cfg: OnboardConfig
) -> list[ObstacleContact]:
    """Nearest points of the obstacles that can act on a vehicle at `pos_enu_m`
    through the formation law (the filter's reach left out)."""
    return law_contacts(_sense(obstacles, t_s, pos_enu_m, cfg, ()))


def _sense(
    obstacles: Sequence[Obstacle],
    t_s: float,
    pos_enu_m: Vec3,
    cfg: OnboardConfig,
    filter_reach_m: Sequence[float],
) -> list[Sensed]:
    """One nearest-point query per obstacle for the law and the filter."""
    g = cfg.formation
    if cfg.method == "apf":
        # the classic APF sees a sphere about the centroid holding the whole mesh
        return sense(obstacles, t_s, pos_enu_m, -1.0, filter_reach_m, g.apf_influence_m)
    return sense(obstacles, t_s, pos_enu_m, g.obstacle_zone.avoidance_m, filter_reach_m)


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
    others_vel_enu_mps: Sequence[Vec3] = (),
    neighbours_trapped: Sequence[bool] = (),
) -> tuple[OnboardState, TickInfo]:
    """One control period of one vehicle, from t_s to t_s + dt.

    `others_vel_enu_mps`: the velocities of `others_pos_enu_m`, for the safety
    filter's pair barriers (empty: taken as standing still).
    `neighbours_trapped`: per neighbour, in a concave trap (with the filter on,
    the consensus then takes it near its slot: trap.bound_neighbours)."""
    dt = cfg.vehicle.rates.control_dt_s
    g, sp = cfg.formation, cfg.safety
    pos, vel = st.agent
    reach = _filter_reaches(vel, obstacles, cfg) if sp.enabled else []
    if sp.enabled and any(neighbours_trapped):  # a trapped neighbour drags no one
        neighbours = bound_neighbours(neighbours, leader, neighbours_trapped)
    sensed = _sense(obstacles, t_s, pos, cfg, reach)
    out = formation_accel(
        st.agent,
        offset_enu_m,
        leader,
        leader_weight,
        neighbours,
        others_pos_enu_m,
        law_contacts(sensed),
        g,
        cfg.method,
    )
    accel = out.accel_enu_mps2
    trap = st.trap
    active = infeasible = False
    correction = st.correction_enu_mps2
    if sp.enabled:
        accel, trap, active, infeasible = _filtered(
            st,
            t_s,
            offset_enu_m,
            leader,
            accel,
            out.avoiding,
            sensed,
            others_pos_enu_m,
            others_vel_enu_mps,
            obstacles,
            cfg,
        )
        accel, correction = ramped(
            out.accel_enu_mps2,
            accel,
            st.correction_enu_mps2,
            sp.jerk_mps3 * dt,
            g.accel_max_mps2,
        )
    ref: Reference = TUPLE_NEW(Reference, (pos, vel, accel, 0.0))
    vehicle = control_tick(st.vehicle, ref, t_s, cfg.vehicle, cfg.disturbance)
    agent = step_agent(st.agent, accel, dt, g.speed_max_mps)
    info: TickInfo = TUPLE_NEW(
        TickInfo,
        (
            accel,
            out.avoiding,
            out.prohibited_vehicle,
            out.prohibited_obstacle,
            active,
            infeasible,
            trap.trapped,
            trap.reason,
        ),
    )
    nxt: OnboardState = TUPLE_NEW(OnboardState, (vehicle, agent, trap, correction))
    return nxt, info


def _filter_reaches(vel: Vec3, obstacles: Sequence[Obstacle], cfg: OnboardConfig) -> list[float]:
    """Per obstacle, how far the filter asks for its surface: the reach at the
    agent's speed plus that obstacle's fastest surface speed
    (barriers.obstacle_reach_m)."""
    g, sp = cfg.formation, cfg.safety
    speed = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
    hold = hold_time_s(g.accel_max_mps2, cfg.vehicle.rates.control_dt_s, sp)
    clearance = _clearance(cfg)
    out: list[float] = []
    for ob in obstacles:
        closing = speed + ob.max_surface_speed_mps
        out.append(obstacle_reach_m(closing, clearance, g.accel_max_mps2, sp, hold))
    return out


def _clearance(cfg: OnboardConfig) -> float:
    """D of the obstacle barriers: r_o plus the margin for the tracker's error."""
    return cfg.formation.obstacle_zone.prohibited_m + cfg.safety.obstacle_margin_m


def _dist(a: Vec3, b: Vec3) -> float:
    """|a - b| (a compiled call; math.dist is a generic one)."""
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def _filtered(
    st: OnboardState,
    t_s: float,
    offset_enu_m: Vec3,
    leader: LeaderState | None,
    accel_law: Vec3,
    avoiding: bool,
    sensed: Sequence[Sensed],
    others_pos_enu_m: Sequence[Vec3],
    others_vel_enu_mps: Sequence[Vec3],
    obstacles: Sequence[Obstacle],
    cfg: OnboardConfig,
) -> tuple[Vec3, TrapState, bool, bool]:
    """The safety filter over the law's (or, in a trap, the escape's) command, and
    the trap monitor: (acceleration, trap state, filter active, infeasible)."""
    g, sp = cfg.formation, cfg.safety
    dt = cfg.vehicle.rates.control_dt_s
    hold = hold_time_s(g.accel_max_mps2, dt, sp)
    pos, vel = st.agent
    trap = st.trap
    slot: Vec3 | None = None
    if leader is not None:
        (x0, y0, z0), (lx, ly, lz) = leader.pos_enu_m, offset_enu_m
        slot = (x0 + lx, y0 + ly, z0 + lz)
    command = accel_law
    if trap.trapped and slot is not None and leader is not None:
        trap = _escape_plan(trap, t_s, pos, slot, leader.vel_enu_mps, obstacles, cfg)
        if trap.trapped and not trap.path_enu_m:  # the slot in sight: straight to it
            command = escape_accel(pos, vel, slot, leader.vel_enu_mps, g.accel_max_mps2)
        elif trap.trapped:
            target, path, left_m = carrot(trap.path_enu_m, pos, LOOKAHEAD_M)
            trap = trap._replace(path_enu_m=path)
            command = escape_accel(pos, vel, target, (0.0, 0.0, 0.0), g.accel_max_mps2, left_m)
    speed = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
    sep = g.vehicle_zone.prohibited_m + sp.vehicle_margin_m
    near: list[tuple[Vec3, Vec3]] = []
    # one reach for every neighbour: closing at most this speed plus the fastest
    fastest2 = 0.0
    for w in others_vel_enu_mps:
        fastest2 = max(fastest2, w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    pair_reach = pair_reach_m(speed + math.sqrt(fastest2), sep, g.accel_max_mps2, sp, hold)
    (px, py, pz), reach2 = pos, pair_reach * pair_reach
    n_vel = len(others_vel_enu_mps)
    for k, q in enumerate(others_pos_enu_m):
        dx, dy, dz = q[0] - px, q[1] - py, q[2] - pz
        if dx * dx + dy * dy + dz * dz < reach2:
            near.append((q, others_vel_enu_mps[k] if k < n_vel else (0.0, 0.0, 0.0)))
    out = _safe(command, pos, vel, sensed, near, t_s, cfg, hold)
    if slot is not None and not trap.trapped:
        u = out.accel_enu_mps2
        removed = _dist(u, command)
        # held: the filter took from the command, or the law's own obstacle
        # repulsion balanced its pull (the paper's law has equilibria too)
        trap = update_hold(trap, removed, _dist(slot, pos), dt, avoiding)
        if trap.trapped and leader is not None:
            trap = _escape_plan(trap, t_s, pos, slot, leader.vel_enu_mps, obstacles, cfg)
    return out.accel_enu_mps2, trap, out.active, out.infeasible


def _safe(
    command: Vec3,
    pos: Vec3,
    vel: Vec3,
    sensed: Sequence[Sensed],
    near: Sequence[tuple[Vec3, Vec3]],
    t_s: float,
    cfg: OnboardConfig,
    hold_s: float,
) -> SafetyOutput:
    """The filter, probing concave obstacles only where a probed face could
    bind: first with every obstacle's nearest point alone; a probed face is at
    least as far as its obstacle's nearest point, so where that distance is
    beyond the reach at which a constraint can ask more than the solution's
    |u| (barriers.obstacle_reach_m), the solution meets every probed
    constraint and stays the projection (the same result as probing)."""
    g, sp = cfg.formation, cfg.safety
    clearance = _clearance(cfg)
    sep = g.vehicle_zone.prohibited_m + sp.vehicle_margin_m
    a_max = g.accel_max_mps2
    nearest = surface_points(sensed, t_s, pos, vel, command, 0.0, sp.brake_mps2)
    out = safe_accel(command, pos, vel, nearest, near, clearance, sep, a_max, sp, hold_s)
    if not out.infeasible:
        u = out.accel_enu_mps2
        asked = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        speed = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
        for s in sensed:
            ob = s.obstacle
            if s.signed_distance_m >= s.filter_reach_m or ob.convex:
                continue
            closing = speed + ob.max_surface_speed_mps
            if s.signed_distance_m < obstacle_reach_m(closing, clearance, asked, sp, hold_s):
                break
        else:
            return out  # no probed face can bind
    surface = surface_points(sensed, t_s, pos, vel, command, sp.probe_m, sp.brake_mps2)
    return safe_accel(command, pos, vel, surface, near, clearance, sep, a_max, sp, hold_s)


def _escape_plan(
    trap: TrapState,
    t_s: float,
    pos: Vec3,
    slot: Vec3,
    slot_vel: Vec3,
    obstacles: Sequence[Obstacle],
    cfg: OnboardConfig,
) -> TrapState:
    """Leave the trap when the slot is near; every REPLAN_S (or when the path is
    used up, but not within REPLAN_MIN_S of the last plan) fly straight at the slot if it is in sight (an empty path), else
    plan the path out to where the slot will be when the vehicle could be there
    (at ESCAPE_SPEED_MPS, at most PREDICT_S ahead). Out only near the slot:
    released earlier, the law's consensus pulls it back into the same cup."""
    if math.dist(pos, slot) < EXIT_ERROR_M:
        return NOT_TRAPPED
    # a path used up is planned again soon, unless the last search failed (its
    # path led to the reachable point nearest the slot: searching again at once
    # costs the most and finds the same)
    used_up = len(trap.path_enu_m) == 1 and not trap.reason
    since_s = t_s - trap.planned_t_s
    if since_s < REPLAN_MIN_S or (since_s < REPLAN_S and not used_up):
        return trap
    clearance = _clearance(cfg)
    if in_sight(obstacles, t_s, pos, slot, clearance + 0.2):
        return trap._replace(path_enu_m=(), planned_t_s=t_s, reason="")
    ahead = min(PREDICT_S, math.dist(pos, slot) / ESCAPE_SPEED_MPS)
    goal = (
        slot[0] + slot_vel[0] * ahead,
        slot[1] + slot_vel[1] * ahead,
        slot[2] + slot_vel[2] * ahead,
    )
    res = plan_path(obstacles, t_s, pos, goal, clearance)
    return trap._replace(path_enu_m=res.waypoints_enu_m, planned_t_s=t_s, reason=res.reason)


class FormationInputs(NamedTuple):
    """What a vehicle knows of the formation at one tick (from the links)."""

    offset_enu_m: Vec3
    leader: LeaderState | None
    leader_weight: float
    neighbours: Sequence[tuple[float, AgentState, Vec3]]
    others_pos_enu_m: Sequence[Vec3]
    others_vel_enu_mps: Sequence[Vec3] = ()
    """Velocities of `others_pos_enu_m` (the safety filter's pair barriers)."""
    neighbours_trapped: Sequence[bool] = ()
    """Per entry of `neighbours`: that neighbour is in a concave trap (empty: none)."""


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
            inputs.others_vel_enu_mps,
            inputs.neighbours_trapped,
        )
        return nxt, ap, info
    ref = autopilot.reference(ap, body, ap_params)
    vehicle = control_tick(
        st.vehicle, ref, world, cfg.vehicle, cfg.disturbance, idle=autopilot.motors_idle(ap, body)
    )
    agent = AgentState(vehicle.body.pos_enu_m, vehicle.body.vel_enu_mps)
    return OnboardState(vehicle, agent), ap, TickInfo((0.0, 0.0, 0.0), False, False, False)


def fleet_tick(
    states: Sequence[OnboardState],
    autopilots: Sequence[AutopilotState],
    t_s: float,
    leader: LeaderState,
    offsets: Sequence[Vec3],
    leader_weights: Sequence[float],
    in_neighbours: Sequence[Sequence[tuple[int, float]]],
    obstacles: Sequence[Obstacle],
    cfg: OnboardConfig,
    ap_params: AutopilotParams,
) -> tuple[list[OnboardState], list[AutopilotState], list[TickInfo]]:
    """Every vehicle of a swarm flown in one process, one control tick at t_s: each
    sees the leader and the others' agents as they were at t_s (one snapshot
    before anyone moves), which is what the lockstep multi-process run delivers
    over zenoh. `in_neighbours[i]`: (index, weight) of each vehicle i hears."""
    agents = [s.agent for s in states]
    positions = [a.pos_enu_m for a in agents]
    velocities = [a.vel_enu_mps for a in agents]
    trapped = [s.trap.trapped for s in states]
    anyone_trapped = any(trapped)  # else no per-neighbour flags at all
    new_states: list[OnboardState] = []
    new_aps: list[AutopilotState] = []
    infos: list[TickInfo] = []
    for i in range(len(states)):
        heard = in_neighbours[i]
        inputs: FormationInputs = TUPLE_NEW(
            FormationInputs,
            (
                offsets[i],
                leader,
                leader_weights[i],
                [(w, agents[j], offsets[j]) for j, w in heard],
                positions[:i] + positions[i + 1 :],
                velocities[:i] + velocities[i + 1 :],
                [trapped[j] for j, _ in heard] if anyone_trapped else [],
            ),
        )
        nxt, ap, info = vehicle_tick(
            states[i], autopilots[i], t_s, inputs, obstacles, cfg, ap_params
        )
        new_states.append(nxt)
        new_aps.append(ap)
        infos.append(info)
    return new_states, new_aps, infos

"""The metrics of a run, defined once (`Metrics`), computed from the recorded
trajectory alone (results.trajectory).

Inputs are a Trajectory (sampled at 50 Hz), so the in-process
runner and the ground station (which only has telemetry) compute the same
numbers. The paper does not define its table metrics; ours:

- avoidance_time_s: total time during which the obstacle repulsion of at least
  one vehicle is non-zero (`avoiding.any(axis=1)`), samples x sample period.
- max_avoidance_speed_mps: the largest speed of any vehicle during that time.
- max_tracking_error_m: the largest |p_i - (x0 + l_i)| over all vehicles, from
  the first instant the formation is assembled (every vehicle within
  ASSEMBLED_TOLERANCE_M of its slot), or from `tracking_start_s` if an obstacle
  keeps it from assembling until later, to the end, leaving out the settling
  window after each formation switch (until re-assembled, at most
  SWITCH_WINDOW_S).
- min_separation_m: smallest distance between two vehicle centres, whole run.
- min_obstacle_clearance_m: smallest signed distance from a vehicle centre to an
  obstacle surface (negative = inside), whole run.
- collisions: contact events, counted once per entry: a vehicle centre closer
  than `body_radius_m` to an obstacle surface, or two vehicles closer than
  2 x `body_radius_m`.
- safety_violations: entries into a prohibited zone (paper-notes item 2): two
  vehicles within r_u, or a vehicle within r_o of an obstacle surface, counted
  once per entry per pair (vehicle-vehicle or vehicle-obstacle).

The safety filter's (all 0 / False when it is off):
- filter_active_s: time during which the filter changed at least one
  vehicle's command; infeasible_s: time during which some vehicle found no
  command meeting every constraint and braked.
- stuck_s: time during which at least one vehicle was flagged trapped (held
  away from a slot it could not reach, vehicle_sim.formation.trap);
  stuck_at_end: some vehicle still trapped at the last sample.
- completed: the formation is assembled (every vehicle within
  ASSEMBLED_TOLERANCE_M of its slot at once) at some sample of the last
  COMPLETION_WINDOW_S of the run, and nobody is stuck at the end. (The sweep's
  worlds keep every slot clear of obstacles at the end, so this is reachable.)
- final_slot_error_m: the largest distance to its slot at the last sample.
- max_tracker_error_m: the largest distance between a rigid body and the
  reference agent it tracks, once above 0.5 m (in-process runs only: the agent
  is not in the telemetry, so a ground-station run's metrics.json leaves the
  key out). The filter keeps the agent out of the zones; its
  margins must cover this for the body to stay out as well.
- max_tracker_error_near_m: the same, only while the body is within
  NEAR_ZONE_M of a prohibited zone (an obstacle's r_o or a neighbour's r_u):
  what the margins must cover where they matter.
- max_clearance_lost_m: the most obstacle clearance a body lost to its tracker
  near a zone: the agent's signed distance to the obstacle minus the body's,
  over the samples where the body is within NEAR_ZONE_M of that obstacle's
  r_o (0 if never near, or the body was never the nearer). The agent is kept
  at r_o + obstacle margin, so the body stays out of r_o while this stays
  under the margin. Only the error toward the surface counts: a body lagging
  along its agent's path is where its agent was, and loses nothing.
- max_separation_lost_m: the same for vehicle pairs within NEAR_ZONE_M of r_u:
  the agents' distance minus the bodies' (both vehicles' errors), against
  the vehicle margin. A NaN sample among those makes either figure NaN (as it
  makes `max_tracker_error_m`), rather than being passed over. Like
  `max_tracker_error_m`, all four tracker figures are left out of a ground
  station's metrics.json (no agents in the telemetry).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from results.trajectory import Trajectory
from world.obstacles import MeshDistance
from world.scenario import SAFETY_DISTANCE_M

ASSEMBLED_TOLERANCE_M = 0.1
COMPLETION_WINDOW_S = 5.0
SWITCH_WINDOW_S = 10.0
NEAR_ZONE_M = 0.3
"""`max_tracker_error_near_m`, `max_clearance_lost_m` and `max_separation_lost_m`
count the samples this close to a prohibited zone [m]."""


@dataclass(frozen=True)
class MetricParams:
    body_radius_m: float = 0.06
    vehicle_prohibited_m: float = 0.55
    obstacle_prohibited_m: float = 0.25
    safety_distance_m: float = SAFETY_DISTANCE_M
    tracking_start_s: float = 15.0
    obstacle_avoidance_m: float = 1.2
    """R_o: an obstacle 'interacted' when a vehicle came this close to it."""


def pair_distances(pos_enu_m: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """[T, P] distances for the P = N(N-1)/2 vehicle pairs, and the pairs."""
    n = pos_enu_m.shape[1]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    if not pairs:
        return np.full((pos_enu_m.shape[0], 0), np.inf), pairs
    d = np.stack(
        [np.linalg.norm(pos_enu_m[:, i] - pos_enu_m[:, j], axis=1) for i, j in pairs], axis=1
    )
    return d, pairs


def obstacle_clearance(
    traj: Trajectory, pos_enu_m: np.ndarray | None = None, where: np.ndarray | None = None
) -> np.ndarray:
    """[T, N, M] signed distance from each vehicle centre (or each point of
    `pos_enu_m`, [T, N, 3], e.g. the agents) to each obstacle surface.

    Without `where`, a point farther than 3 m from an obstacle's bounding
    sphere or box keeps that lower bound (enough for the minima and the
    thresholds, all below 3 m). With `where` ([T, N, M] bool), only those
    samples are measured, each exactly (inf elsewhere)."""
    pos = traj.pos_enu_m if pos_enu_m is None else pos_enu_m
    t_n, n = pos.shape[:2]
    out = np.full((t_n, n, len(traj.obstacles)), np.inf)
    for k, ob in enumerate(traj.obstacles):
        query = MeshDistance(ob.vertices_m, ob.faces)
        radius = float(np.linalg.norm(ob.vertices_m, axis=1).max())
        opos = traj.obstacle_pos_enu_m[:, k]
        yaw = traj.obstacle_yaw_rad[:, k]
        rel = pos - opos[:, None, :]
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        # world -> body: rotate by -yaw about z
        bx = c * rel[..., 0] + s * rel[..., 1]
        by = -s * rel[..., 0] + c * rel[..., 1]
        bz = rel[..., 2]
        # a lower bound of the distance to the surface: the larger of the bounding
        # sphere's and the bounding box's
        lo, hi = query.box_lo_m, query.box_hi_m
        box = np.sqrt(
            sum(
                np.maximum(np.maximum(lo[a] - b, b - hi[a]), 0.0) ** 2
                for a, b in enumerate((bx, by, bz))
            )
        )
        far = np.maximum(np.sqrt(bx**2 + by**2 + bz**2) - radius, box)
        if where is None:  # beyond 3 m the bound is kept
            measured = np.ones((t_n, n), dtype=bool)
            exact = far <= 3.0
        else:
            measured = np.asarray(where, bool)[:, :, k]
            exact = measured & np.isfinite(far)  # a NaN point stays NaN, unqueried
        out[:, :, k] = np.where(measured, far, np.inf)
        for ti, i in np.argwhere(exact).tolist():
            _, sd = query.nearest(float(bx[ti, i]), float(by[ti, i]), float(bz[ti, i]))
            out[ti, i, k] = sd
    return out


def count_entries(flags: np.ndarray) -> int:
    """Rising edges along axis 0 of a [T, ...] boolean array, summed over the rest."""
    f = np.asarray(flags, dtype=bool)
    if f.size == 0:
        return 0
    starts = f[0].sum() + np.logical_and(f[1:], ~f[:-1]).sum()
    return int(starts)


def tracking_window(traj: Trajectory, tracking_start_s: float = 15.0) -> np.ndarray:
    """[T] mask of the samples that count for the tracking error."""
    t = traj.t
    err = np.linalg.norm(traj.pos_enu_m - traj.slot_enu_m, axis=2)
    assembled = (err <= ASSEMBLED_TOLERANCE_M).all(axis=1)
    t_first = float(t[np.argmax(assembled)]) if assembled.any() else math.inf
    mask = t >= min(t_first, tracking_start_s)
    for ts in traj.formation_switch_times_s:
        after = t >= ts
        back = np.logical_and(after, assembled)
        t_back = t[np.argmax(back)] if back.any() else math.inf
        mask[np.logical_and(after, t < min(t_back, ts + SWITCH_WINDOW_S))] = False
    return mask


@dataclass(frozen=True)
class Metrics:
    """The figures of one run (definitions: the module docstring)."""

    avoidance_time_s: float
    max_avoidance_speed_mps: float
    max_tracking_error_m: float
    mean_tracking_error_m: float
    min_separation_m: float
    min_obstacle_clearance_m: float
    collisions: int
    safety_violations: int
    separation_below_safety_s: float
    assembled_time_s: float
    first_avoidance_time_s: float
    max_speed_mps: float
    sim_time_s: float
    obstacles_interacted: tuple[str, ...]
    filter_active_s: float = 0.0
    infeasible_s: float = 0.0
    stuck_s: float = 0.0
    stuck_at_end: bool = False
    completed: bool = False
    final_slot_error_m: float = math.nan
    max_tracker_error_m: float | None = None
    max_tracker_error_near_m: float | None = None
    max_clearance_lost_m: float | None = None
    max_separation_lost_m: float | None = None

    def as_dict(self) -> dict[str, float | int | bool | list[str]]:
        """The figures by name, as metrics.json holds them; a figure this kind
        of run cannot measure (None) is left out rather than written as null."""
        out: dict[str, float | int | bool | list[str]] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


def compute_metrics(
    traj: Trajectory | Mapping[str, np.ndarray], params: MetricParams = MetricParams()
) -> Metrics:
    """Every metric of a run from its trajectory (see the module docstring); a
    mapping of trajectory.npz arrays is read as a Trajectory."""
    tr = traj if isinstance(traj, Trajectory) else Trajectory.from_mapping(traj)
    t, pos = tr.t, tr.pos_enu_m
    if len(t) == 0:
        raise ValueError("the trajectory has no samples")
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    speed = np.linalg.norm(tr.vel_enu_mps, axis=2)
    any_avoid = tr.avoiding.any(axis=1)
    err = np.linalg.norm(pos - tr.slot_enu_m, axis=2)
    window = tracking_window(tr, params.tracking_start_s)
    seps, pairs = pair_distances(pos)
    clear = obstacle_clearance(tr)
    names = tr.obstacle_names
    interacted = sorted(
        {
            names[k]
            for k in range(len(names))
            if (clear[:, :, k] < params.obstacle_avoidance_m).any()
        }
    )
    collisions = count_entries(clear < params.body_radius_m) + count_entries(
        seps < 2.0 * params.body_radius_m
    )
    violations = count_entries(clear <= params.obstacle_prohibited_m) + count_entries(
        seps <= params.vehicle_prohibited_m
    )
    assembled = (err <= ASSEMBLED_TOLERANCE_M).all(axis=1)
    near_ob = clear < params.obstacle_prohibited_m + NEAR_ZONE_M  # [T, N, M]
    near_pair = seps < params.vehicle_prohibited_m + NEAR_ZONE_M  # [T, P]
    return Metrics(
        avoidance_time_s=float(any_avoid.sum() * dt),
        max_avoidance_speed_mps=float(speed[any_avoid].max()) if any_avoid.any() else 0.0,
        max_tracking_error_m=float(err[window].max()) if window.any() else math.nan,
        mean_tracking_error_m=float(err[window].mean()) if window.any() else math.nan,
        min_separation_m=float(seps.min()) if seps.size else math.inf,
        min_obstacle_clearance_m=float(clear.min()) if clear.size else math.inf,
        collisions=collisions,
        safety_violations=violations,
        separation_below_safety_s=float((seps < params.safety_distance_m).any(axis=1).sum() * dt)
        if seps.size
        else 0.0,
        assembled_time_s=float(t[np.argmax(assembled)]) if assembled.any() else math.nan,
        first_avoidance_time_s=float(t[np.argmax(any_avoid)]) if any_avoid.any() else math.nan,
        max_speed_mps=float(speed.max()),
        sim_time_s=float(t[-1] - t[0]),
        obstacles_interacted=tuple(interacted),
        **safety_metrics(tr, err, dt, _near_zone(near_ob, near_pair, pairs))._asdict(),
        **_tracker_losses(tr, clear, seps, near_ob, near_pair)._asdict(),
    )


class TrackerLosses(NamedTuple):
    max_clearance_lost_m: float | None
    max_separation_lost_m: float | None


def _tracker_losses(
    tr: Trajectory,
    clear: np.ndarray,
    seps: np.ndarray,
    near_ob: np.ndarray,
    near_pair: np.ndarray,
) -> TrackerLosses:
    """Clearance and separation the bodies lost to their trackers near a zone
    (`near_ob` [T, N, M], `near_pair` [T, P], from compute_metrics), airborne
    (above 0.5 m, as the tracker error); None without the agents."""
    agent = tr.agent_pos_enu_m
    if agent is None:
        return TrackerLosses(None, None)
    airborne = tr.pos_enu_m[:, :, 2] > 0.5
    near = near_ob & airborne[:, :, None]
    lost_clear = np.zeros(0)
    if near.any():
        lost_clear = (obstacle_clearance(tr, agent, where=near) - clear)[near]
    agent_seps, pairs = pair_distances(agent)  # the same pairs, in the same order
    lost_sep = [np.zeros(0)]
    for k, (i, j) in enumerate(pairs):
        close = near_pair[:, k] & airborne[:, i] & airborne[:, j]
        lost_sep.append(agent_seps[close, k] - seps[close, k])
    return TrackerLosses(_worst_gain(lost_clear), _worst_gain(np.concatenate(lost_sep)))


def _worst_gain(lost_m: np.ndarray) -> float:
    """The largest loss, 0 if none is positive (or none was measured); NaN if a
    sample is NaN."""
    worst = float(np.max(lost_m)) if lost_m.size else 0.0
    return 0.0 if worst < 0.0 else worst


def _near_zone(
    near_ob: np.ndarray, near_pair: np.ndarray, pairs: list[tuple[int, int]]
) -> np.ndarray:
    """[T, N]: the vehicle is within NEAR_ZONE_M of an obstacle's or a
    neighbour's prohibited zone."""
    near = np.asarray(near_ob.any(axis=2))
    for k, (i, j) in enumerate(pairs):
        near[:, i] |= near_pair[:, k]
        near[:, j] |= near_pair[:, k]
    return near


class SafetyFigures(NamedTuple):
    filter_active_s: float
    infeasible_s: float
    stuck_s: float
    stuck_at_end: bool
    completed: bool
    final_slot_error_m: float
    max_tracker_error_m: float | None
    max_tracker_error_near_m: float | None


def safety_metrics(
    tr: Trajectory, err: np.ndarray, dt: float, near_zone: np.ndarray | None = None
) -> SafetyFigures:
    """The safety filter's and the trap monitor's metrics (module docstring)."""
    t = tr.t

    def flags(value: np.ndarray | None) -> np.ndarray:
        return np.zeros(err.shape, dtype=bool) if value is None else np.asarray(value, bool)

    trapped = flags(tr.trapped)
    tracker: float | None = None  # not measurable without the agent
    tracker_near: float | None = None
    if tr.agent_pos_enu_m is not None:
        gap = np.linalg.norm(tr.pos_enu_m - tr.agent_pos_enu_m, axis=2)
        airborne = tr.pos_enu_m[:, :, 2] > 0.5  # take-off's lag left out
        tracker = float(gap[airborne].max()) if airborne.any() else None
        if near_zone is not None:
            close = airborne & near_zone
            tracker_near = float(gap[close].max()) if close.any() else 0.0
    stuck_at_end = bool(trapped[-1].any())
    assembled = np.asarray((err <= ASSEMBLED_TOLERANCE_M).all(axis=1), dtype=bool)
    late = np.asarray(t >= (t[-1] - COMPLETION_WINDOW_S), dtype=bool)
    return SafetyFigures(
        filter_active_s=float(flags(tr.safety_active).any(axis=1).sum() * dt),
        infeasible_s=float(flags(tr.infeasible).any(axis=1).sum() * dt),
        stuck_s=float(trapped.any(axis=1).sum() * dt),
        stuck_at_end=stuck_at_end,
        completed=bool(assembled[late].any()) and not stuck_at_end,
        final_slot_error_m=float(err[-1].max()),
        max_tracker_error_m=tracker,
        max_tracker_error_near_m=tracker_near,
    )

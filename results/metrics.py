"""The metrics of a run, defined once, computed from the recorded trajectory alone.

Inputs are the arrays of `trajectory.npz` (sampled at 50 Hz), so the in-process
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
- stuck_s: time during which at least one vehicle was flagged trapped (held by
  the filter away from a slot it could not reach, vehicle_sim.formation.trap);
  stuck_at_end: some vehicle still trapped at the last sample.
- completed: the formation is assembled (every vehicle within
  ASSEMBLED_TOLERANCE_M of its slot at once) at some sample of the last
  COMPLETION_WINDOW_S of the run, and nobody is stuck at the end. (The sweep's
  worlds keep every slot clear of obstacles at the end, so this is reachable.)
- final_slot_error_m: the largest distance to its slot at the last sample.
- max_tracker_error_m: the largest distance between a rigid body and the
  reference agent it tracks, once above 0.5 m (in-process runs only: the agent
  is not in the telemetry). The filter keeps the agent out of the zones; its
  margins must cover this for the body to stay out as well.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from world.obstacles import MeshDistance

ASSEMBLED_TOLERANCE_M = 0.1
COMPLETION_WINDOW_S = 5.0
SWITCH_WINDOW_S = 10.0
SAFETY_DISTANCE_M = 0.7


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


def obstacle_clearance(traj: Mapping[str, np.ndarray]) -> np.ndarray:
    """[T, N, M] signed distance from each vehicle centre to each obstacle surface."""
    pos = np.asarray(traj["pos_enu_m"], dtype=float)
    t_n, n = pos.shape[:2]
    names = traj.get("obstacle_names", np.zeros(0))
    m = len(names)
    out = np.full((t_n, n, m), np.inf)
    for k in range(m):
        verts = np.asarray(traj[f"obstacle_{k}_vertices_m"], dtype=float)
        faces = np.asarray(traj[f"obstacle_{k}_faces"], dtype=np.int64)
        query = MeshDistance(verts, faces)
        radius = float(np.linalg.norm(verts, axis=1).max())
        opos = np.asarray(traj["obstacle_pos_enu_m"], dtype=float)[:, k]
        yaw = np.asarray(traj["obstacle_yaw_rad"], dtype=float)[:, k]
        rel = pos - opos[:, None, :]
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        # world -> body: rotate by -yaw about z
        bx = c * rel[..., 0] + s * rel[..., 1]
        by = -s * rel[..., 0] + c * rel[..., 1]
        bz = rel[..., 2]
        far = np.sqrt(bx**2 + by**2 + bz**2) - radius
        for ti in range(t_n):
            for i in range(n):
                if far[ti, i] > 3.0:  # only the sign of "far" matters for the minimum
                    out[ti, i, k] = far[ti, i]
                    continue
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


def tracking_window(traj: Mapping[str, np.ndarray], tracking_start_s: float = 15.0) -> np.ndarray:
    """[T] mask of the samples that count for the tracking error."""
    t = np.asarray(traj["t"], dtype=float)
    err = np.linalg.norm(np.asarray(traj["pos_enu_m"]) - np.asarray(traj["slot_enu_m"]), axis=2)
    assembled = (err <= ASSEMBLED_TOLERANCE_M).all(axis=1)
    t_first = float(t[np.argmax(assembled)]) if assembled.any() else math.inf
    mask = t >= min(t_first, tracking_start_s)
    for ts in np.asarray(traj.get("formation_switch_times_s", np.zeros(0)), dtype=float):
        after = t >= ts
        back = np.logical_and(after, assembled)
        t_back = t[np.argmax(back)] if back.any() else math.inf
        mask[np.logical_and(after, t < min(t_back, ts + SWITCH_WINDOW_S))] = False
    return mask


def compute_metrics(
    traj: Mapping[str, np.ndarray], params: MetricParams = MetricParams()
) -> dict[str, float | int | bool | list[str]]:
    """Every metric of a run from its trajectory arrays (see the module docstring)."""
    t = np.asarray(traj["t"], dtype=float)
    pos = np.asarray(traj["pos_enu_m"], dtype=float)
    vel = np.asarray(traj["vel_enu_mps"], dtype=float)
    slot = np.asarray(traj["slot_enu_m"], dtype=float)
    avoiding = np.asarray(traj["avoiding"], dtype=bool)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    speed = np.linalg.norm(vel, axis=2)
    any_avoid = avoiding.any(axis=1)
    err = np.linalg.norm(pos - slot, axis=2)
    window = tracking_window(traj, params.tracking_start_s)
    seps, _ = pair_distances(pos)
    clear = obstacle_clearance(traj)
    names = [str(s) for s in traj.get("obstacle_names", np.zeros(0))]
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
    first_avoid = float(t[np.argmax(any_avoid)]) if any_avoid.any() else math.nan
    return {
        "avoidance_time_s": float(any_avoid.sum() * dt),
        "max_avoidance_speed_mps": float(speed[any_avoid].max()) if any_avoid.any() else 0.0,
        "max_tracking_error_m": float(err[window].max()) if window.any() else math.nan,
        "mean_tracking_error_m": float(err[window].mean()) if window.any() else math.nan,
        "min_separation_m": float(seps.min()) if seps.size else math.inf,
        "min_obstacle_clearance_m": float(clear.min()) if clear.size else math.inf,
        "collisions": collisions,
        "safety_violations": violations,
        "separation_below_safety_s": float((seps < params.safety_distance_m).any(axis=1).sum() * dt)
        if seps.size
        else 0.0,
        "assembled_time_s": float(t[np.argmax(assembled)]) if assembled.any() else math.nan,
        "first_avoidance_time_s": first_avoid,
        "max_speed_mps": float(speed.max()),
        "sim_time_s": float(t[-1] - t[0]) if len(t) else 0.0,
        "obstacles_interacted": interacted,
        **safety_metrics(traj, t, err, dt),
    }


def safety_metrics(
    traj: Mapping[str, np.ndarray], t: np.ndarray, err: np.ndarray, dt: float
) -> dict[str, float | bool]:
    """The safety filter's and the trap monitor's metrics (module docstring)."""
    shape = err.shape

    def flags(key: str) -> np.ndarray:
        return np.asarray(traj[key], dtype=bool) if key in traj else np.zeros(shape, dtype=bool)

    trapped = flags("trapped")
    tracker = math.nan
    if "agent_pos_enu_m" in traj and len(t):
        gap = np.linalg.norm(
            np.asarray(traj["pos_enu_m"]) - np.asarray(traj["agent_pos_enu_m"]), axis=2
        )
        airborne = np.asarray(traj["pos_enu_m"])[:, :, 2] > 0.5  # take-off's lag left out
        tracker = float(gap[airborne].max()) if airborne.any() else math.nan
    stuck_at_end = bool(trapped[-1].any()) if len(t) else False
    assembled = np.asarray((err <= ASSEMBLED_TOLERANCE_M).all(axis=1), dtype=bool)
    late = np.asarray(t >= (t[-1] - COMPLETION_WINDOW_S), dtype=bool) if len(t) else assembled
    return {
        "filter_active_s": float(flags("safety_active").any(axis=1).sum() * dt),
        "infeasible_s": float(flags("infeasible").any(axis=1).sum() * dt),
        "stuck_s": float(trapped.any(axis=1).sum() * dt),
        "stuck_at_end": stuck_at_end,
        "completed": bool(assembled[late].any()) and not stuck_at_end,
        "final_slot_error_m": float(err[-1].max()) if len(t) else math.nan,
        "max_tracker_error_m": tracker,
    }

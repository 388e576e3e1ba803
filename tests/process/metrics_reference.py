"""An independent re-implementation of the run metrics, for the tests.

Written from the definitions in the README ("Metrics"), deliberately differently
from results/metrics.py: plain loops over samples, and the brute-force
nearest point (no fcl) for obstacle clearance. Used to check metrics.json.
"""

from __future__ import annotations

import math

import numpy as np

from world.obstacles import brute_force_nearest


def _dist(a, b) -> float:
    return math.sqrt(sum((float(x) - float(y)) ** 2 for x, y in zip(a, b, strict=True)))


def reference_metrics(
    npz, body_radius_m: float, r_u: float, r_o: float, tracking_start_s: float
) -> dict[str, float]:
    t = [float(x) for x in npz["t"]]
    pos = npz["pos_enu_m"]
    vel = npz["vel_enu_mps"]
    slot = npz["slot_enu_m"]
    avoiding = npz["avoiding"]
    n_t, n = pos.shape[:2]
    dt = t[1] - t[0]

    avoid_samples = [k for k in range(n_t) if any(bool(a) for a in avoiding[k])]
    speeds = [[_dist(vel[k, i], (0, 0, 0)) for i in range(n)] for k in range(n_t)]
    errors = [[_dist(pos[k, i], slot[k, i]) for i in range(n)] for k in range(n_t)]
    assembled = [all(e <= 0.1 for e in errors[k]) for k in range(n_t)]

    start = next((t[k] for k in range(n_t) if assembled[k]), math.inf)
    start = min(start, tracking_start_s)
    counted = [t[k] >= start for k in range(n_t)]
    for ts in [float(x) for x in npz["formation_switch_times_s"]]:
        back = next((t[k] for k in range(n_t) if t[k] >= ts and assembled[k]), math.inf)
        for k in range(n_t):
            if ts <= t[k] < min(back, ts + 10.0):
                counted[k] = False
    tracked = [errors[k][i] for k in range(n_t) if counted[k] for i in range(n)]

    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    sep = [[_dist(pos[k, i], pos[k, j]) for (i, j) in pairs] for k in range(n_t)]

    # obstacle clearance, brute force, on the samples where a vehicle is near
    m = len(npz["obstacle_names"])
    clearance = np.full((n_t, n, m), np.inf)
    for b in range(m):
        verts = npz[f"obstacle_{b}_vertices_m"]
        faces = npz[f"obstacle_{b}_faces"]
        radius = max(_dist(v, (0, 0, 0)) for v in verts)
        for k in range(n_t):
            ox, oy, oz = npz["obstacle_pos_enu_m"][k, b]
            yaw = float(npz["obstacle_yaw_rad"][k, b])
            c, s = math.cos(yaw), math.sin(yaw)
            for i in range(n):
                dx, dy, dz = (
                    float(pos[k, i, 0]) - ox,
                    float(pos[k, i, 1]) - oy,
                    float(pos[k, i, 2]) - oz,
                )
                if math.sqrt(dx * dx + dy * dy + dz * dz) - radius > 1.5:
                    continue
                body = np.array([c * dx + s * dy, -s * dx + c * dy, dz])
                _, sd = brute_force_nearest(verts, faces, body)
                clearance[k, i, b] = sd

    def entries(flags_per_sample) -> int:
        count, prev = 0, None
        for f in flags_per_sample:
            if prev is None:
                count += sum(1 for x in f if x)
            else:
                count += sum(1 for x, y in zip(f, prev, strict=True) if x and not y)
            prev = f
        return count

    flat_clear = [[clearance[k, i, b] for i in range(n) for b in range(m)] for k in range(n_t)]
    collisions = entries([[c < body_radius_m for c in row] for row in flat_clear]) + entries(
        [[d < 2 * body_radius_m for d in row] for row in sep]
    )
    violations = entries([[c <= r_o for c in row] for row in flat_clear]) + entries(
        [[d <= r_u for d in row] for row in sep]
    )
    return {
        "avoidance_time_s": len(avoid_samples) * dt,
        "max_avoidance_speed_mps": max((max(speeds[k]) for k in avoid_samples), default=0.0),
        "max_tracking_error_m": max(tracked) if tracked else math.nan,
        "min_separation_m": min(min(row) for row in sep) if pairs else math.inf,
        "min_obstacle_clearance_m": float(clearance.min()) if m else math.inf,
        "collisions": collisions,
        "safety_violations": violations,
        "sim_time_s": t[-1] - t[0],
    }

"""max_clearance_lost_m and max_separation_lost_m: the obstacle clearance and
the pair separation the bodies lost to their trackers near a zone (agent's
distance minus body's), recomputed here by plain loops with trimesh's exact
distance to a real box, on random trajectories; and bounded by the tracker's
error (a distance is 1-Lipschitz), for every trajectory."""

from __future__ import annotations

import math

import hypothesis.strategies as st
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from traj_cases import trajectory_arrays

from results.metrics import NEAR_ZONE_M, MetricParams, compute_metrics

BOX = trimesh.creation.box(extents=(1.0, 2.0, 3.0))


def _signed(points: np.ndarray) -> np.ndarray:
    """Signed distance to BOX (negative inside), trimesh's exact query."""
    return -trimesh.proximity.signed_distance(BOX, points)


def _trajectory(seed: int, n: int, lag_m: float, yaw_rad: float) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    samples = 40
    pos = np.empty((samples, n, 3))
    pos[:, :, 0] = rng.uniform(-1.4, 1.4, (samples, n))  # body frame of the box at the origin
    pos[:, :, 1] = np.arange(n) * 0.7 + rng.normal(0.0, 0.2, (samples, n)) - 1.5
    pos[:, :, 2] = rng.uniform(0.3, 2.0, (samples, n))
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    world = pos.copy()
    world[..., 0] = c * pos[..., 0] - s * pos[..., 1] + 3.0
    world[..., 1] = s * pos[..., 0] + c * pos[..., 1] - 1.0
    agent = world + rng.normal(0.0, lag_m, world.shape)
    return trajectory_arrays(
        world,
        agent,
        obstacle_names=np.asarray(["box"]),
        obstacle_pos_enu_m=np.tile([3.0, -1.0, 0.0], (samples, 1, 1)),
        obstacle_yaw_rad=np.full((samples, 1), yaw_rad),
        obstacle_0_vertices_m=np.asarray(BOX.vertices),
        obstacle_0_faces=np.asarray(BOX.faces),
    )


def _to_body(world: np.ndarray, yaw_rad: float) -> np.ndarray:
    rel = world - np.array([3.0, -1.0, 0.0])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    out = rel.copy()
    out[..., 0] = c * rel[..., 0] + s * rel[..., 1]
    out[..., 1] = -s * rel[..., 0] + c * rel[..., 1]
    return out


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 4),
    st.floats(0.0, 0.3),
    st.floats(-math.pi, math.pi),
)
def test_losses_are_the_agents_distance_minus_the_bodys_near_a_zone(seed, n, lag_m, yaw_rad):
    data = _trajectory(seed, n, lag_m, yaw_rad)
    m = compute_metrics(data)
    p = MetricParams()
    pos, agent = data["pos_enu_m"], data["agent_pos_enu_m"]
    samples = len(data["t"])
    body_sd = _signed(_to_body(pos, yaw_rad).reshape(-1, 3)).reshape(samples, n)
    agent_sd = _signed(_to_body(agent, yaw_rad).reshape(-1, 3)).reshape(samples, n)
    want_clear, want_sep, worst_error = 0.0, 0.0, 0.0
    for k in range(samples):
        for i in range(n):
            if pos[k, i, 2] <= 0.5:
                continue
            if body_sd[k, i] < p.obstacle_prohibited_m + NEAR_ZONE_M:
                want_clear = max(want_clear, agent_sd[k, i] - body_sd[k, i])
                worst_error = max(worst_error, math.dist(pos[k, i], agent[k, i]))
            for j in range(i + 1, n):
                sep = math.dist(pos[k, i], pos[k, j])
                if pos[k, j, 2] > 0.5 and sep < p.vehicle_prohibited_m + NEAR_ZONE_M:
                    want_sep = max(want_sep, math.dist(agent[k, i], agent[k, j]) - sep)
    assert m.max_clearance_lost_m == pytest.approx(want_clear, abs=1e-6)
    assert m.max_separation_lost_m == pytest.approx(want_sep, abs=1e-9)
    # only the error toward the surface counts, and never more than the error
    assert m.max_clearance_lost_m <= worst_error + 1e-9
    assert m.max_separation_lost_m <= 2.0 * (m.max_tracker_error_m or 0.0) + 1e-9


def test_a_body_lagging_along_a_wall_loses_no_clearance():
    """The body 0.3 m behind its agent, both 0.4 m from the box's face: the
    tracker's error is 0.3 m, the clearance lost is 0."""
    data = _trajectory(1, 1, 0.0, 0.0)
    samples = len(data["t"])
    body = np.zeros((samples, 1, 3))
    body[:, 0, 0] = 3.0 + 0.5 + 0.4  # 0.4 m off the +x face of the box at (3, -1)
    body[:, 0, 1] = np.linspace(-1.5, -0.5, samples)
    body[:, 0, 2] = 1.0
    agent = body.copy()
    agent[:, 0, 1] += 0.3
    data.update(pos_enu_m=body, slot_enu_m=body.copy(), agent_pos_enu_m=agent)
    m = compute_metrics(data)
    assert m.max_tracker_error_near_m == pytest.approx(0.3)
    assert m.max_clearance_lost_m == pytest.approx(0.0, abs=1e-12)
    # pushed toward the face instead, it loses what it was pushed
    agent[:, 0, 1] -= 0.3
    body[:, 0, 0] -= 0.1
    data.update(pos_enu_m=body, slot_enu_m=body.copy(), agent_pos_enu_m=agent)
    assert compute_metrics(data).max_clearance_lost_m == pytest.approx(0.1)


def test_a_nan_agent_sample_near_a_zone_shows_as_nan_not_as_no_loss():
    data = _trajectory(2, 2, 0.05, 0.3)
    m = compute_metrics(data)
    assert m.max_clearance_lost_m is not None and math.isfinite(m.max_clearance_lost_m)
    near = _signed(_to_body(data["pos_enu_m"], 0.3).reshape(-1, 3)).reshape(-1, 2) < 0.55
    near &= data["pos_enu_m"][:, :, 2] > 0.5
    k, i = np.argwhere(near)[0]
    data["agent_pos_enu_m"][k, i] = np.nan
    broken = compute_metrics(data)
    assert broken.max_clearance_lost_m is not None and math.isnan(broken.max_clearance_lost_m)


def test_an_agent_far_from_a_concave_obstacle_is_measured_exactly():
    """Agent above a ring's hole (more than 3 m from its bounding sphere's
    surface bound), body just above the ring: the loss is the exact
    difference, not the one a distance lower bound would give."""
    ring = trimesh.creation.annulus(3.0, 3.5, 1.0)
    data = _trajectory(3, 1, 0.0, 0.0)
    samples = len(data["t"])
    body = np.zeros((samples, 1, 3))
    body[:, 0] = (3.0, -1.0 + 3.25, 0.9)  # 0.4 m above the ring's top, the ring at (3, -1)
    agent = np.zeros((samples, 1, 3))
    agent[:, 0] = (3.0, -1.0, 4.2)  # above the hole
    data.update(
        pos_enu_m=body, slot_enu_m=body.copy(), agent_pos_enu_m=agent,
        obstacle_0_vertices_m=np.asarray(ring.vertices), obstacle_0_faces=np.asarray(ring.faces),
    )
    want = float(
        -trimesh.proximity.signed_distance(ring, [[0.0, 0.0, 4.2]])[0]
        + trimesh.proximity.signed_distance(ring, [[0.0, 3.25, 0.9]])[0]
    )
    assert want > 3.5
    assert compute_metrics(data).max_clearance_lost_m == pytest.approx(want, abs=1e-6)

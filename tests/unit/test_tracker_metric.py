"""max_tracker_error_near_m: the tracker's error (rigid body against its agent)
while the body is near a prohibited zone, which the filter's margins must
cover; recomputed here by plain loops on random trajectories."""

from __future__ import annotations

import math

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings
from traj_cases import trajectory_arrays

from results.metrics import NEAR_ZONE_M, MetricParams, compute_metrics


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 4), st.floats(0.5, 1.5))
def test_near_zone_tracker_error_is_the_largest_lag_near_a_neighbour(seed, n, spacing):
    rng = np.random.default_rng(seed)
    samples = 60
    pos = np.zeros((samples, n, 3))
    pos[:, :, 0] = np.arange(n) * spacing + rng.normal(0.0, 0.2, (samples, n))
    pos[:, :, 2] = 2.0
    agent = pos + rng.normal(0.0, 0.1, pos.shape)
    m = compute_metrics(trajectory_arrays(pos, agent))
    limit = MetricParams().vehicle_prohibited_m + NEAR_ZONE_M
    want = 0.0
    for k in range(samples):
        for i in range(n):
            if any(math.dist(pos[k, i], pos[k, j]) < limit for j in range(n) if j != i):
                want = max(want, math.dist(pos[k, i], agent[k, i]))
    assert m.max_tracker_error_near_m == pytest.approx(want, rel=1e-12, abs=1e-15)
    assert m.max_tracker_error_near_m <= (m.max_tracker_error_m or 0.0)

"""The formation law's slowest decay rate of a topology (the world generator
draws only topologies that settle in time), against the linear closed loop's
own state matrix, and on graphs whose answer is known."""

from __future__ import annotations

import random

import hypothesis.strategies as st
import numpy as np
from hypothesis import given, settings

from vehicle_sim.formation.topology import formation_decay_per_s
from world.generate import Distribution, random_topology, settling_topology


def _state_matrix_decay(leader: list[float], adj: list[list[float]], beta: float) -> float:
    """-max Re of the eigenvalues of x' = F x, x = (e, e'), with the law's
    e'' = -beta M (e + e'): a second derivation of the same figure."""
    a = np.asarray(adj)
    n = len(leader)
    m = beta * (np.diag(a.sum(axis=1) + np.asarray(leader)) - a)
    f = np.block([[np.zeros((n, n)), np.eye(n)], [-m, -m]])
    return float(-np.linalg.eigvals(f).real.max())


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 12), st.floats(0.0, 0.6), st.floats(0.5, 5.0))
def test_decay_equals_the_closed_loops_slowest_eigenvalue(seed, n, extra_p, beta):
    leader, adj = random_topology(random.Random(seed), n, extra_p)
    got = formation_decay_per_s(leader, adj, beta)
    assert got > 0.0  # the leader reaches everyone: every mode decays
    # a chain's M has repeated eigenvalues (a Jordan block of up to n): the
    # 2n x 2n eigenvalue problem then carries errors of order eps ** (1 / n)
    assert abs(got - _state_matrix_decay(leader, adj, beta)) <= 0.05 * got


def test_a_chain_heard_at_one_end_decays_slowly_and_a_star_fast():
    n, beta = 12, 3.0
    chain = [[1.0 if j == i - 1 else 0.0 for j in range(n)] for i in range(n)]
    # each vehicle hears the one before it: M is lower triangular with ones on its
    # diagonal, every eigenvalue beta: modes s^2 + 3 s + 3, decay 1.5 /s
    assert abs(formation_decay_per_s([1.0] + [0.0] * (n - 1), chain, beta) - 1.5) < 1e-6
    # an undirected path heard at one end: lam_min of beta M is tiny
    path = [[1.0 if abs(i - j) == 1 else 0.0 for j in range(n)] for i in range(n)]
    slow = formation_decay_per_s([1.0] + [0.0] * (n - 1), path, beta)
    assert 0.0 < slow < Distribution().min_decay_per_s
    star = [[0.0] * n for _ in range(n)]
    assert abs(formation_decay_per_s([1.0] * n, star, beta) - 1.5) < 1e-6


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(3, 12))
def test_the_generator_draws_topologies_that_settle_in_time(seed, n):
    d = Distribution()
    leader, adj = settling_topology(random.Random(seed), n, d)
    assert formation_decay_per_s(leader, adj, 3.0) >= d.min_decay_per_s
    assert sum(leader) >= 1.0

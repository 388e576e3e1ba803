"""Weighted directed communication graph of the followers and their leader links.

a_ij > 0 means follower i receives information from follower j; a_i0 > 0 means
i receives the virtual leader. Ids here are 0-based indices into the vehicle
list (vehicle id = index + 1 on the wire). The graph is valid only when the
leader reaches every follower along directed edges (a spanning tree rooted at
the leader), otherwise some follower can never learn where the formation is.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


class TopologyError(ValueError):
    """A communication graph that cannot drive the formation."""


@dataclass(frozen=True)
class Topology:
    leader_weights: tuple[float, ...]
    """a_i0 for each follower i."""
    adjacency: tuple[tuple[float, ...], ...]
    """a_ij, row i = what follower i receives."""

    def __post_init__(self) -> None:
        n = len(self.leader_weights)
        if n == 0:
            raise TopologyError("the topology has no followers")
        if len(self.adjacency) != n or any(len(row) != n for row in self.adjacency):
            raise TopologyError(f"adjacency must be {n}x{n} to match {n} leader weights")
        for i, row in enumerate(self.adjacency):
            if row[i] != 0.0:
                raise TopologyError(f"adjacency[{i}][{i}] must be 0 (no self-loops)")
            if any(not (w >= 0.0 and np.isfinite(w)) for w in row):
                raise TopologyError(f"adjacency row {i} has a negative or non-finite weight")
        if any(not (w >= 0.0 and np.isfinite(w)) for w in self.leader_weights):
            raise TopologyError("leader weights must be finite and >= 0")
        missing = self.unreached_followers()
        if missing:
            ids = ", ".join(str(i + 1) for i in missing)
            raise TopologyError(
                f"the leader does not reach vehicle(s) {ids}: every follower needs a directed "
                "path from the leader (a_i0 > 0, or a_ij > 0 from a vehicle that is reached)"
            )

    @property
    def size(self) -> int:
        return len(self.leader_weights)

    def unreached_followers(self) -> list[int]:
        n = self.size
        reached = [w > 0.0 for w in self.leader_weights]
        queue = deque(i for i in range(n) if reached[i])
        while queue:
            j = queue.popleft()
            for i in range(n):
                if not reached[i] and self.adjacency[i][j] > 0.0:
                    reached[i] = True
                    queue.append(i)
        return [i for i in range(n) if not reached[i]]

    def in_neighbours(self, i: int) -> list[tuple[int, float]]:
        """(j, a_ij) for every follower that i listens to."""
        return [(j, w) for j, w in enumerate(self.adjacency[i]) if w > 0.0]

    def laplacian(self) -> np.ndarray:
        a = np.asarray(self.adjacency, dtype=float)
        return np.diag(a.sum(axis=1)) - a


def chain_topology(n: int, leader_links: tuple[int, ...] | None = None) -> Topology:
    """A bidirectional chain 1-2-...-n with the leader linked to the middle vehicle(s)."""
    if leader_links is None:
        leader_links = (n // 2 - 1, n // 2) if n % 2 == 0 and n > 1 else (n // 2,)
    lw = tuple(1.0 if i in leader_links else 0.0 for i in range(n))
    adj = tuple(tuple(1.0 if abs(i - j) == 1 else 0.0 for j in range(n)) for i in range(n))
    return Topology(lw, adj)


def formation_decay_per_s(
    leader_weights: Sequence[float], adjacency: Sequence[Sequence[float]], beta: float
) -> float:
    """How fast the formation law's slowest mode decays, linearised (no
    saturation, no obstacle) [1/s]. The law's consensus and leader terms give the
    slot errors e'' = -beta M (e + e'), with M = diag(a_i0 + sum_j a_ij) - A; an
    eigenvalue lam of beta M gives the modes s^2 + lam s + lam = 0. Positive when
    the leader reaches everyone."""
    a = np.asarray(adjacency, dtype=float)
    m = np.diag(a.sum(axis=1) + np.asarray(leader_weights, dtype=float)) - a
    slowest = -math.inf
    for lam in np.linalg.eigvals(beta * m):
        disc = np.sqrt(complex(lam * lam - 4.0 * lam))
        slowest = max(slowest, float(((-lam + disc) / 2.0).real), float(((-lam - disc) / 2.0).real))
    return -slowest

"""Lossy, late links on purpose: drop and delay applied where a process takes
messages in, so a test or a user can fly the formation over a bad network
without `tc netem` (not available in every kernel or container).

`Impairment` decides per message: dropped with probability `loss`, otherwise
delivered `delay_s` (plus uniform jitter up to `jitter_s`) after it arrived.
`DelayLine` holds the messages until they are due, in arrival order among
equal times. Both are pure: time is passed in, the random stream is seeded, so
a run with the same seed drops the same messages.

    line = DelayLine(Impairment(loss=0.2, delay_s=0.02, seed=1))
    line.push(now_s, msg)          # on arrival
    for msg in line.due(now_s): ...  # when the loop takes messages in
"""

from __future__ import annotations

import heapq
import itertools
import math
import random
from dataclasses import dataclass, field
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass
class Impairment:
    loss: float = 0.0
    """Probability that a message is dropped, 0 <= loss < 1."""
    delay_s: float = 0.0
    """Fixed extra latency [s]."""
    jitter_s: float = 0.0
    """Uniform extra latency in [0, jitter_s] [s]."""
    seed: int = 0
    dropped: int = 0
    passed: int = 0
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("loss", "delay_s", "jitter_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"impairment {name} must be a finite number >= 0, got {v!r}")
        if self.loss >= 1.0:
            raise ValueError(f"impairment loss must be below 1 (a dead link), got {self.loss}")
        self._rng = random.Random(self.seed)

    @property
    def active(self) -> bool:
        return self.loss > 0.0 or self.delay_s > 0.0 or self.jitter_s > 0.0

    def deliver_at(self, arrived_s: float) -> float | None:
        """When a message that arrived at `arrived_s` is delivered; None: dropped."""
        if self.loss > 0.0 and self._rng.random() < self.loss:
            self.dropped += 1
            return None
        self.passed += 1
        jitter = self._rng.uniform(0.0, self.jitter_s) if self.jitter_s > 0.0 else 0.0
        return arrived_s + self.delay_s + jitter


class DelayLine(Generic[T]):
    """Messages held until their delivery time (an Impairment decides it)."""

    def __init__(self, impairment: Impairment) -> None:
        self.impairment = impairment
        self._heap: list[tuple[float, int, T]] = []
        self._order = itertools.count()

    def push(self, arrived_s: float, item: T) -> None:
        at = self.impairment.deliver_at(arrived_s)
        if at is not None:
            heapq.heappush(self._heap, (at, next(self._order), item))

    def due(self, now_s: float) -> list[T]:
        out = []
        while self._heap and self._heap[0][0] <= now_s:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def __len__(self) -> int:
        return len(self._heap)

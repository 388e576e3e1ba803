"""Input faults at a process's boundaries: what every process does with one
message it cannot use.

Each input boundary (a vehicle's MAVLink links and zenoh subscriptions, the
ground station's MAVLink hub and zenoh subscriptions, the browser view's
callbacks) takes one message at a time. A message that is refused (a field out
of range, an undecodable string, a spoofed sender) or whose handling raises is
*counted* by (message kind, reason), *logged* once per kind and reason per
`log_period_s` (with the sender and what was wrong), and dropped; the loop goes
on. This is a boundary, not a blanket `try` around the core: the pure core
still raises on contract violations (and its tests see them); the boundary is
what keeps one bad datagram from ending a flying vehicle.

Time is injected (`clock`), so the rate limit is tested on a fake clock.
Pure but for the `log` callable it is given.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")

LOG_PERIOD_S = 10.0
"""A (kind, reason) is logged at most once per this many seconds (its count
keeps growing in between and is shown in the next line)."""
LINES_PER_PERIOD = 10
"""At most this many drop lines per boundary and period: hostile input of many
kinds must not turn into a flood of log lines (a log nobody reads fast enough
blocks the process that writes it)."""
DETAIL_MAX = 120
"""Characters of an exception's text kept in a log line."""


def reason_of(exc: BaseException) -> str:
    """The reason under which a failure is counted: the exception's type."""
    return type(exc).__name__


@dataclass
class InputFaults:
    """Counts of refused and failed inputs at one boundary, by (kind, reason)."""

    where: str
    """Who counts, for the log line ("vehicle 3", "gcs")."""
    log: Callable[[str], None]
    clock: Callable[[], float]
    log_period_s: float = LOG_PERIOD_S
    lines_per_period: int = LINES_PER_PERIOD
    counts: Counter[tuple[str, str]] = field(default_factory=Counter)
    _logged_s: dict[tuple[str, str], float] = field(default_factory=dict)
    _period_start_s: float = -math.inf
    _lines: int = 0
    _unlogged: Counter[str] = field(default_factory=Counter)

    def refuse(self, kind: str, reason: str, sender: object = None, detail: str = "") -> bool:
        """Count one refused input; log it unless its (kind, reason) was logged
        within `log_period_s` or this period's `lines_per_period` are used up
        (a flood of many kinds then gets one summary line per period instead).
        Returns whether it was logged (a vehicle then also sends a STATUSTEXT)."""
        key = (kind, reason)
        self.counts[key] += 1
        now = self.clock()
        if now - self._period_start_s >= self.log_period_s:
            self._new_period(now)
        if now - self._logged_s.get(key, -math.inf) < self.log_period_s:
            return False
        if self._lines >= self.lines_per_period:
            self._unlogged[kind] += 1
            return False
        self._logged_s[key] = now
        self._lines += 1
        source = f" from {sender}" if sender is not None else ""
        what = f": {detail[:DETAIL_MAX]}" if detail else ""
        self.log(
            f"{self.where}: dropped {kind}{source} ({reason}{what}); "
            f"{self.counts[key]} so far of this kind"
        )
        return True

    def _new_period(self, now: float) -> None:
        if self._unlogged:
            kinds = ", ".join(k for k, _ in self._unlogged.most_common(5))
            more = len(self._unlogged) - 5
            self.log(
                f"{self.where}: {sum(self._unlogged.values())} more input drops not logged "
                f"in {self.log_period_s:g} s ({kinds}{f' and {more} kinds more' if more > 0 else ''})"
            )
            self._unlogged.clear()
        self._period_start_s, self._lines = now, 0

    def failed(self, kind: str, exc: BaseException, sender: object = None) -> bool:
        """Count one input whose handling raised `exc` (see `refuse`)."""
        return self.refuse(kind, reason_of(exc), sender, str(exc))

    def guarded(self, kind: str, fn: Callable[P, R]) -> Callable[P, R | None]:
        """`fn` inside this boundary: an exception it raises is counted under
        `kind` and logged, and the call returns None (for callbacks that a
        library calls on its own threads, such as the browser view's)."""

        def call(*args: P.args, **kwargs: P.kwargs) -> R | None:
            try:
                return fn(*args, **kwargs)
            except Exception as exc:
                self.failed(kind, exc)
                return None

        return call

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_dict(self) -> dict[str, int]:
        """{"KIND: reason": count}, sorted, for metrics.json and stop lines."""
        return {f"{k}: {r}": n for (k, r), n in sorted(self.counts.items())}

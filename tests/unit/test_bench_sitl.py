"""`swarm-sitl bench sitl`'s real-time rows on a real (small) launch, and its
sleep probe: the figures are measured, not that they meet a target (that is
the benchmark's business, on a quiet machine)."""

from __future__ import annotations

import math
import time

from swarm_sitl.bench.sitl import (
    SleepProbe,
    _tally,
    largest_holding,
    size_verdict,
)


def test_the_probe_reports_only_the_missions_window() -> None:
    probe = SleepProbe()
    assert math.isnan(probe.worst_late_ms(1.0))  # no mission seen: no figure
    now = time.monotonic()
    probe.samples = [(now - 1.0, 500.0), (now + 0.1, 3.0), (now + 0.2, 7.0), (now + 5.0, 900.0)]
    probe.window_start_s = now
    assert probe.worst_late_ms(1.0) == 7.0  # start-up before, landing after: left out


def test_a_size_holds_on_a_majority_of_its_runs_and_stops_once_decided() -> None:
    assert size_verdict([], 3) is None
    assert size_verdict([True], 3) is None
    assert size_verdict([True, True], 3) is True  # the third run cannot change it
    assert size_verdict([False, False], 3) is False
    assert size_verdict([True, False], 3) is None
    assert size_verdict([True, False, True], 3) is True
    assert size_verdict([False, True, False], 3) is False
    assert size_verdict([True], 1) is True and size_verdict([False], 1) is False
    # the host's stalls are launched again, not counted, up to twice the runs
    assert size_verdict([True], 3, launches=5) is None
    assert size_verdict([True], 3, launches=6) is False
    assert size_verdict([True, True], 3, launches=6) is True


def test_a_run_in_which_the_host_stalled_is_shown_but_not_counted() -> None:
    def row(lag_ms: float, holds: bool, stall: bool) -> dict[str, float]:
        return {"vehicles": 32, "lag_ms": lag_ms, "holds": holds, "host_stall": stall}

    rows = [row(23.0, True, False), row(244.0, False, True), row(30.0, True, False)]
    assert _tally(rows) == "held in 2 of 2 runs, 1 more launched when the host stalled"
    assert _tally(rows[:1]) == "held in 1 of 1 runs"
    for r in rows:
        r["size_holds"] = True
    stalled_but_fine = row(49.0, True, True)  # a holding figure from a stalled run is not used
    stalled_but_fine["size_holds"] = True
    best = largest_holding([*rows, stalled_but_fine])
    assert best is not None and best["lag_ms"] == 30.0


def test_the_largest_holding_size_is_reported_by_its_worst_holding_run() -> None:
    def row(n: int, lag_ms: float, holds: bool, size_holds: bool) -> dict[str, float]:
        return {"vehicles": n, "lag_ms": lag_ms, "holds": holds, "size_holds": size_holds}

    rows = [
        row(16, 20.0, True, True),
        row(32, 30.0, True, True),
        row(32, 90.0, False, True),  # the miss is not the figure of a holding size
        row(32, 41.0, True, True),
        row(40, 35.0, True, False),  # held once, missed twice: 40 does not hold
        row(40, 60.0, False, False),
        row(40, 70.0, False, False),
    ]
    best = largest_holding(rows)
    assert best is not None and best["vehicles"] == 32 and best["lag_ms"] == 41.0
    assert largest_holding([row(4, 80.0, False, False)]) is None



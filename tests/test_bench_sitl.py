"""`swarm-sitl bench sitl`'s real-time rows on a real (small) launch, and its
sleep probe: the figures are measured, not that they meet a target (that is
the benchmark's business, on a quiet machine)."""

from __future__ import annotations

import io
import math
import time

from rich.console import Console

from swarm_sitl.bench import SleepProbe, bench_realtime_scaling


def test_the_probe_reports_only_the_missions_window() -> None:
    probe = SleepProbe()
    assert math.isnan(probe.worst_late_ms(1.0))  # no mission seen: no figure
    now = time.monotonic()
    probe.samples = [(now - 1.0, 500.0), (now + 0.1, 3.0), (now + 0.2, 7.0), (now + 5.0, 900.0)]
    probe.window_start_s = now
    assert probe.worst_late_ms(1.0) == 7.0  # start-up before, landing after: left out


def test_a_real_time_row_is_measured_on_a_real_launch() -> None:
    out = io.StringIO()
    rows = bench_realtime_scaling(sizes=(2,), duration_s=4.0, console=Console(file=out, width=120))
    (row,) = rows
    assert "failed" not in row, out.getvalue()
    for key in ("rtf", "lag_ms", "p50_ms", "p99_ms", "cpu_per_vehicle_pct", "probe_late_ms"):
        assert math.isfinite(row[key]) and row[key] >= 0.0, (key, row[key])
    assert 0.5 < row["rtf"] < 1.5
    assert "sleep loop beside it woke up to" in " ".join(out.getvalue().split())

"""`swarm-sitl bench sitl`'s real-time rows on a real (small) launch, and its
sleep probe: the figures are measured, not that they meet a target (that is
the benchmark's business, on a quiet machine)."""

from __future__ import annotations

import io
import math

from rich.console import Console

from swarm_sitl.bench.sitl import (
    bench_realtime_scaling,
)


def test_a_real_time_row_is_measured_on_a_real_launch() -> None:
    out = io.StringIO()
    rows = bench_realtime_scaling(sizes=(2,), duration_s=4.0, console=Console(file=out, width=120))
    row = rows[0]
    assert len(rows) == 1 + int(row.get("host_stall", 0.0))  # a stalled run is launched again
    assert "failed" not in row, out.getvalue()
    for key in ("rtf", "lag_ms", "p50_ms", "p99_ms", "cpu_per_vehicle_pct", "probe_late_ms"):
        assert math.isfinite(row[key]) and row[key] >= 0.0, (key, row[key])
    assert 0.5 < row["rtf"] < 1.5
    assert "sleep loop beside it woke up to" in " ".join(out.getvalue().split())
    assert row["run"] == 1.0 and row["host_stall"] == float(row["probe_late_ms"] > 50.0)

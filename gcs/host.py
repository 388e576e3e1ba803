"""The host's CPU use over a window, from Linux's /proc/stat (None elsewhere).

A real-time fleet on one machine holds its clocks while the machine has CPU to
spare; how idle the host was over the mission says whether a larger fleet
could fit, and explains clock lags when it was not. The figure covers every
process on the host, not only this fleet's.
"""

from __future__ import annotations

from pathlib import Path

PROC_STAT = Path("/proc/stat")


def cpu_ticks(stat_path: Path = PROC_STAT) -> tuple[int, int] | None:
    """(all, idle) CPU ticks since boot, summed over the CPUs (idle includes
    iowait); None where /proc/stat is missing or unreadable."""
    try:
        with stat_path.open() as f:
            fields = f.readline().split()
        if not fields or fields[0] != "cpu":
            return None
        ticks = [int(x) for x in fields[1:]]
    except (OSError, ValueError):
        return None
    if len(ticks) < 5:
        return None
    # user nice system idle iowait irq softirq steal [guest guest_nice]: guest
    # time is already in user and nice
    counted = ticks[:8]
    return sum(counted), ticks[3] + ticks[4]


def idle_fraction(before: tuple[int, int] | None, after: tuple[int, int] | None) -> float | None:
    """Share of the host's CPU time that was idle between two cpu_ticks()
    readings; None without both readings or with no time between them."""
    if before is None or after is None:
        return None
    total, idle = after[0] - before[0], after[1] - before[1]
    if total <= 0:
        return None
    return min(1.0, max(0.0, idle / total))

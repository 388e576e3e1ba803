"""gcs.host: the host's idle CPU share from /proc/stat-shaped files."""

from __future__ import annotations

from pathlib import Path

from gcs import host


def _stat(tmp_path: Path, line: str) -> Path:
    path = tmp_path / "stat"
    path.write_text(line + "\ncpu0 1 2 3 4 5 6 7 8 0 0\n")
    return path


def test_idle_share_between_two_readings(tmp_path: Path) -> None:
    # user nice system idle iowait irq softirq steal guest guest_nice
    a = host.cpu_ticks(_stat(tmp_path, "cpu  100 0 50 800 50 0 0 0 10 0"))
    b = host.cpu_ticks(_stat(tmp_path, "cpu  160 0 70 900 70 0 0 0 40 0"))
    assert a == (1000, 850)  # guest time is inside user time: not counted twice
    assert b == (1200, 970)
    assert host.idle_fraction(a, b) == 120 / 200


def test_no_reading_no_figure(tmp_path: Path) -> None:
    assert host.cpu_ticks(tmp_path / "missing") is None
    assert host.cpu_ticks(_stat(tmp_path, "intr 1 2 3")) is None
    assert host.cpu_ticks(_stat(tmp_path, "cpu  1 2 x 4 5")) is None
    assert host.idle_fraction(None, (10, 5)) is None
    assert host.idle_fraction((10, 5), (10, 5)) is None  # no time passed


def test_this_host_reads_between_zero_and_one() -> None:
    import time

    a = host.cpu_ticks()
    if a is None:  # not Linux: the figure is absent, not invented
        assert host.idle_fraction(a, host.cpu_ticks()) is None
        return
    deadline = time.monotonic() + 5.0
    b = host.cpu_ticks()
    while b is not None and b[0] == a[0] and time.monotonic() < deadline:
        time.sleep(0.02)  # a few clock ticks (10 ms each) pass
        b = host.cpu_ticks()
    share = host.idle_fraction(a, b)
    assert share is not None and 0.0 <= share <= 1.0

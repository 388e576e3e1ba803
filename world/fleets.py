"""Generated fleet scenarios (TOML text that `load_scenario_text` and every
command accept): the load of a fleet without the geometry, for benchmarks and
process tests."""

from __future__ import annotations


def fleet_scenario_text(n: int, duration_s: float) -> str:
    """A line formation of n vehicles 1.2 m apart behind the paper's leader, no
    obstacles: the load of a fleet without the geometry (for the scaling bench)."""
    half = (n - 1) / 2.0
    lines = [
        f'name = "fleet-{n}"',
        f"duration_s = {duration_s}",
        "[leader]",
        "start_enu_m = [0.0, 0.0, 2.0]",
        "velocity_enu_mps = [0.6, 0.0, 0.0]",
        "sine_amplitude_enu_m = [0.0, 1.0, 0.0]",
        "sine_omega_radps = [0.0, 0.1, 0.0]",
    ]
    for i in range(n):
        lines += ["[[vehicles]]", f"initial_enu_m = [{-(i % 2) * 1.0}, {(half - i) * 1.2}, 0.0]"]
    offsets = ", ".join(f"[0.0, {(half - i) * 1.2}, 0.0]" for i in range(n))
    lines += ["[[formation]]", "start_s = 0.0", f"offsets_enu_m = [{offsets}]"]
    mid = n // 2
    leader = [1.0 if i in (mid - 1, mid) or n == 1 else 0.0 for i in range(n)]
    rows = []
    for i in range(n):
        row = [0.0] * n
        if i < mid - 1:
            row[i + 1] = 1.0  # outer vehicles hear their inner neighbour
        elif i > mid:
            row[i - 1] = 1.0
        elif n > 1 and i == mid - 1:
            row[mid] = 1.0
        elif n > 1 and i == mid:
            row[mid - 1] = 1.0
        rows.append("[" + ", ".join(str(x) for x in row) + "]")
    lines += ["[topology]", f"leader_weights = {leader}", "adjacency = [" + ", ".join(rows) + "]"]
    lines += ["[gains]", "beta = 3.0"]
    return "\n".join(lines) + "\n"

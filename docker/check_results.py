"""The checks docker/fly.sh makes of one flight's results.

The station's run folder arrives on standard input as a tar stream, so that the
checks run inside the image (its Python and numpy) with no volume mounted:

    tar -C RUN -c . | ENGINE run --rm -i --entrypoint python IMAGE \\
        -c "$(cat docker/check_results.py)" --label nominal --vehicles 4 --duration 40

Checked: metrics.json holds only finite numbers; the formation assembled, with
no collision, separation above 0.7 m and tracking error below 1.5 m (the bounds
of tests/process/test_faults.py); exactly the vehicles of `--lost` were lost; the
trajectory holds the others up to the scenario's end; one non-empty tlog per
vehicle. Prints one `fly-figures:` JSON line with the mission's figures and
exits 1, naming every failed check, if any failed.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
import tarfile
from typing import Any, BinaryIO

import numpy as np

MIN_SEPARATION_M = 0.7
MAX_TRACKING_ERROR_M = 1.5
FIGURES = (
    "max_tracking_error_m",
    "mean_tracking_error_m",
    "min_separation_m",
    "min_obstacle_clearance_m",
    "assembled_time_s",
    "real_time_factor",
    "leader_latency_p50_ms",
    "leader_latency_p99_ms",
    "max_clock_lag_ms",
    "vehicle_cpu_mean_pct",
    "wall_time_s",
    "collisions",
)


def _numbers(value: Any, path: str = "") -> list[tuple[str, float]]:
    """Every number in a JSON value, with its key path."""
    if isinstance(value, bool):
        return []
    if isinstance(value, int | float):
        return [(path, float(value))]
    if isinstance(value, dict):
        return [n for k, v in value.items() for n in _numbers(v, f"{path}.{k}" if path else k)]
    if isinstance(value, list):
        return [n for i, v in enumerate(value) for n in _numbers(v, f"{path}[{i}]")]
    return []


def check(
    files: dict[str, bytes], vehicles: int, lost: set[int], duration_s: float
) -> tuple[list[str], dict[str, Any]]:
    """The failed checks (empty: all passed) and the figures to report."""
    failed: list[str] = []
    if "metrics.json" not in files:
        return ["no metrics.json"], {}
    m = json.loads(files["metrics.json"])
    bad = [k for k, v in _numbers(m) if not math.isfinite(v)]
    if bad:
        failed.append(f"metrics.json: not finite: {', '.join(bad)}")
    for key in FIGURES:
        if not isinstance(m.get(key), int | float):
            failed.append(f"metrics.json: no number {key}")
    if failed:
        return failed, {}
    if not math.isfinite(m["assembled_time_s"]):
        failed.append("the formation never assembled")
    if m["collisions"] != 0:
        failed.append(f"{m['collisions']} collisions")
    if not m["min_separation_m"] > MIN_SEPARATION_M:
        failed.append(f"min separation {m['min_separation_m']:.3f} m <= {MIN_SEPARATION_M} m")
    if not m["max_tracking_error_m"] < MAX_TRACKING_ERROR_M:
        failed.append(
            f"max tracking error {m['max_tracking_error_m']:.3f} m >= {MAX_TRACKING_ERROR_M} m"
        )
    got_lost = {int(v) for v in m.get("lost_vehicles", {})}
    if got_lost != lost:
        failed.append(f"lost vehicles {sorted(got_lost)}, expected {sorted(lost)}")
    if "trajectory.npz" not in files:
        failed.append("no trajectory.npz")
    else:
        traj = np.load(io.BytesIO(files["trajectory.npz"]))
        ids = [int(v) for v in traj["vehicle_ids"]]
        flying = [v for v in range(1, vehicles + 1) if v not in lost]
        if ids != flying:
            failed.append(f"trajectory of vehicles {ids}, expected {flying}")
        end = float(traj["t"][-1])
        if abs(end - duration_s) > 0.05:
            failed.append(f"trajectory ends at {end:.2f} s, the scenario at {duration_s:.2f} s")
    for v in range(1, vehicles + 1):
        if not files.get(f"tlogs/vehicle-{v}.tlog"):
            failed.append(f"no tlog of vehicle {v} (tlogs/vehicle-{v}.tlog)")
    tlogs = sorted(k for k in files if k.startswith("tlogs/"))
    if len(tlogs) != vehicles:
        failed.append(f"{len(tlogs)} tlogs, expected one per vehicle: {tlogs}")
    figures = {k: m[k] for k in FIGURES}
    figures["lost_vehicles"] = m.get("lost_vehicles", {})
    return failed, figures


def _read_tar(stream: BinaryIO) -> dict[str, bytes]:
    files: dict[str, bytes] = {}
    with tarfile.open(fileobj=stream, mode="r|*") as tar:
        for member in tar:
            if member.isfile():
                f = tar.extractfile(member)
                if f is not None:
                    files[member.name.removeprefix("./")] = f.read()
    return files


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--label", default="flight", help="the flight's name in the output")
    p.add_argument("--vehicles", type=int, required=True)
    p.add_argument("--duration", type=float, required=True, help="the scenario's duration [s]")
    p.add_argument("--lost", type=int, action="append", default=[], help="a vehicle killed")
    args = p.parse_args(argv)
    failed, figures = check(
        _read_tar(sys.stdin.buffer), args.vehicles, set(args.lost), args.duration
    )
    if figures:
        print(f"fly-figures: {json.dumps({'flight': args.label, **figures})}")
    for line in failed:
        print(f"fly: {args.label}: FAILED: {line}")
    if not failed:
        print(f"fly: {args.label}: all checks passed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

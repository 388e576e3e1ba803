"""Lossy, late links on real processes (issue 6, point 3): `--link-loss`,
`--link-delay-ms` and `--link-seed` impair what a vehicle receives (its zenoh
mailbox and both MAVLink links, protocol.impair).

- A lone vehicle at 50 % loss and 100 ms delay: a pymavlink client's requests
  are answered about half the time, never sooner than the delay, and the
  vehicle's stop line counts exactly the requests that went unanswered.
- A real-time launch of paper-dynamic (shortened to 40 s) at 20 % loss and
  20 ms delay on every vehicle: the formation assembles, every obstacle is
  met and avoided without a collision, and the separation stays above 0.7 m.
  The ground station's commands get through by the command protocol's
  retries (gcs/commands.py).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from sitl import CLI, ROOT, run_launch, short_paper_dynamic

from protocol.ports import PortPlan, free_port_offset
from results.trajectory import Trajectory
from world.scenario import load_scenario

STARTUP_S = 90.0


def test_a_lone_vehicle_drops_and_delays_what_it_receives(tmp_path: Path) -> None:
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{plan.vehicle_api_remote(1)[1]}", source_system=200, source_component=190
    )
    args = [*CLI, "vehicle", "--id", "1", "--port-offset", str(offset)]
    args += ["--link-loss", "0.5", "--link-delay-ms", "100", "--link-seed", "7"]
    proc = subprocess.Popen(
        args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    n = 200
    try:
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=STARTUP_S) is not None
        # one request, timed: the answer comes no sooner than the delay
        rtts = []
        while len(rtts) < 3:
            t0 = time.monotonic()
            conn.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
            if conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2.0) is not None:
                rtts.append(time.monotonic() - t0)
        assert min(rtts) >= 0.1, rtts
        time.sleep(1.0)
        while conn.recv_match(blocking=False) is not None:
            pass  # nothing still on its way
        # many requests, each for one parameter index: about half are answered
        # (read while sending: the vehicle's telemetry would overflow the socket)
        answered = 0
        for i in range(n):
            conn.mav.param_request_read_send(1, 1, b"", i % 20)
            end = time.monotonic() + 0.005
            while time.monotonic() < end:
                if conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.002) is not None:
                    answered += 1
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            if conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5) is not None:
                answered += 1
    finally:
        proc.terminate()
        output, _ = proc.communicate(timeout=30)
        conn.close()
    assert proc.returncode == 0, output[-2000:]
    assert "loss 50%, delay 100 ms, seed 7" in output
    found = re.search(r"impairment dropped zenoh \S+ api (\d+)/(\d+), gcs (\d+)/(\d+)", output)
    assert found is None  # alone: no zenoh input
    found = re.search(r"impairment dropped api (\d+)/(\d+), gcs (\d+)/(\d+)", output)
    assert found, output[-1000:]
    dropped, received = int(found[1]), int(found[2])
    print(f"answered {answered} of {n}; vehicle: dropped {dropped} of {received}; rtt {rtts}")
    assert 0.35 * n < answered < 0.65 * n
    assert received - dropped == answered + len(rtts)  # every request that passed was answered


@pytest.mark.slow
def test_the_formation_flies_paper_dynamic_at_20_percent_loss(tmp_path: Path) -> None:
    scn_path = short_paper_dynamic(tmp_path, 40.0)
    n_obstacles = len(load_scenario(str(scn_path)).obstacles)
    out = tmp_path / "lossy"
    offset = free_port_offset(4)
    args = ["--clock", "realtime", "--port-offset", str(offset), "--no-web"]
    args += ["--link-loss", "0.2", "--link-delay-ms", "20", "--link-seed", "1"]
    run_launch(scn_path, out, *args)
    m = json.loads((out / "metrics.json").read_text())
    drops = []
    for vid in range(1, 5):
        log = (out / "logs" / f"vehicle-{vid}.log").read_text()
        assert f"loss 20%, delay 20 ms, seed {1 + vid}" in log  # seed + vehicle id
        found = re.search(
            r"impairment dropped zenoh (\d+)/(\d+), api \d+/\d+, gcs (\d+)/(\d+)", log
        )
        assert found, log[-1000:]
        zenoh_dropped, zenoh_received = int(found[1]), int(found[2])
        assert 0.15 < zenoh_dropped / zenoh_received < 0.25  # the loss was applied
        drops.append(f"v{vid} zenoh {found[1]}/{found[2]} gcs link {found[3]}/{found[4]}")
    def fig(key: str) -> str:  # null in metrics.json: not finite (never assembled, ...)
        return "n/a" if m[key] is None else f"{m[key]:.3f}"

    print(
        f"20 % loss, 20 ms delay: assembled at {fig('assembled_time_s')} s, "
        f"min separation {fig('min_separation_m')} m, min obstacle clearance "
        f"{fig('min_obstacle_clearance_m')} m, max tracking error "
        f"{fig('max_tracking_error_m')} m, collisions {m['collisions']}, obstacles met "
        f"{m['obstacles_interacted']}; dropped {drops}"
    )
    # The formation assembles: every vehicle near its slot at once. Within
    # 0.25 m, not the metric's 0.1 m (ASSEMBLED_TOLERANCE_M, printed above):
    # 0.1 m is 170 ms of the leader's travel at 0.6 m/s, and on a loaded
    # two-core CI machine the spread of the four real-time processes' lags
    # took the closest approach from 0.02 m (idle) to 0.07 m (six busy
    # loops beside it) and once past 0.1 m (a clean-clone CI run).
    tr = Trajectory.from_mapping(np.load(out / "trajectory.npz"))
    worst_err_m = np.linalg.norm(tr.pos_enu_m - tr.slot_enu_m, axis=2).max(axis=1)
    print(f"closest approach of the whole formation to its slots: {worst_err_m.min():.3f} m")
    assert worst_err_m.min() <= 0.25
    assert m["collisions"] == 0 and m["min_obstacle_clearance_m"] > 0.0
    assert len(m["obstacles_interacted"]) == n_obstacles  # every obstacle met, and avoided
    assert m["min_separation_m"] > 0.7
    assert m["lost_vehicles"] == {}

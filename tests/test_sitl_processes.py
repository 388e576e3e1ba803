"""Multi-process SITL on real processes: a vehicle alone answering a plain
pymavlink client, and a lockstep launch reproducing the in-process run."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from protocol.ports import PortPlan, free_port_offset
from vehicle_sim.scenario import load_scenario
from vehicle_sim.swarm import simulate

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "swarm_sitl.cli"]


def _wait_msg(conn, kind: str, timeout_s: float, cond=lambda m: True):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if msg is not None and cond(msg):
            return msg
    raise AssertionError(f"no {kind} within {timeout_s} s")


def _command(conn, sysid: int, command: int, *params: float, timeout_s: float = 5.0) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(sysid, 1, command, 0, *p)
    ack = _wait_msg(conn, "COMMAND_ACK", timeout_s, lambda m: m.command == command)
    assert ack.target_system == conn.source_system  # addressed to us
    return ack.result


def test_vehicle_alone_is_seen_armed_and_taken_off_by_plain_pymavlink():
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    api = plan.vehicle_api_remote(1)[1]
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{api}", source_system=200, source_component=190
    )
    proc = subprocess.Popen(
        [*CLI, "vehicle", "--id", "1", "--port-offset", str(offset), "--start", "2,3,0"], cwd=ROOT
    )
    try:
        hb = _wait_msg(conn, "HEARTBEAT", 20.0)
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
        assert (
            hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
            and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        )
        assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        m = mavutil.mavlink
        assert _command(conn, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
        nan = math.nan
        assert (
            _command(conn, 1, m.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan)
            == m.MAV_RESULT_ACCEPTED
        )
        pos = _wait_msg(conn, "LOCAL_POSITION_NED", 30.0, lambda p: p.z < -2.4)
        assert abs(pos.x - 3.0) < 0.1 and abs(pos.y - 2.0) < 0.1  # NED: north = y ENU, east = x ENU
        hb = _wait_msg(conn, "HEARTBEAT", 5.0, lambda h: h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
        assert _command(conn, 1, 31337) == m.MAV_RESULT_UNSUPPORTED
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        conn.close()
    assert proc.returncode == 0


@pytest.mark.slow
def test_lockstep_launch_reproduces_the_in_process_run(tmp_path):
    duration = 20.0
    src = (ROOT / "vehicle_sim" / "scenarios" / "paper-dynamic.toml").read_text()
    src = src.replace("duration_s = 100.0", f"duration_s = {duration}")
    src = src.replace('mesh = "', f'mesh = "{ROOT}/vehicle_sim/meshes/')
    scn_path = tmp_path / "short-dynamic.toml"
    scn_path.write_text(src)
    offset = free_port_offset(4)
    out = tmp_path / "launch"
    proc = subprocess.run(
        [
            *CLI,
            "launch",
            str(scn_path),
            "--clock",
            "lockstep",
            "--out",
            str(out),
            "--port-offset",
            str(offset),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    multi = np.load(out / "trajectory.npz")
    scn = load_scenario(str(scn_path))
    ref = simulate(scn, "proposed").as_arrays(scn)
    assert np.array_equal(np.round(multi["t"] * 1000), np.round(ref["t"] * 1000))  # same samples
    assert np.abs(multi["pos_enu_m"] - ref["pos_enu_m"]).max() < 1e-4
    assert np.array_equal(multi["avoiding"], ref["avoiding"])
    metrics = json.loads((out / "metrics.json").read_text())
    from swarm_sitl.metrics import compute_metrics
    from swarm_sitl.runner import metric_params

    ref["safety_distance_m"] = np.asarray(0.7)
    expected = compute_metrics(ref, metric_params(scn))
    for key in (
        "avoidance_time_s",
        "max_avoidance_speed_mps",
        "max_tracking_error_m",
        "min_separation_m",
        "collisions",
    ):
        assert round(metrics[key], 3) == round(expected[key], 3), key
    for i in range(1, 5):
        log = mavutil.mavlink_connection(str(out / "tlogs" / f"vehicle-{i}.tlog"))
        kinds = set()
        while (msg := log.recv_match()) is not None:
            assert msg.get_srcSystem() == i
            kinds.add(msg.get_type())
        assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"} <= kinds

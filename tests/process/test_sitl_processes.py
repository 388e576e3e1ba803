"""Multi-process SITL on real processes: a vehicle alone answering a plain
pymavlink client, and a lockstep launch reproducing the in-process run."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from sitl import CLI, ROOT, run_launch, short_paper_dynamic, start_launch

from protocol.ports import PortPlan, free_port_offset
from swarm_sitl.swarm import simulate
from world.scenario import load_scenario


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


def _launch(scn_path: Path, out: Path, clock: str = "lockstep") -> subprocess.CompletedProcess[str]:
    offset = free_port_offset(4)
    return run_launch(scn_path, out, "--clock", clock, "--port-offset", str(offset), timeout_s=300)


@pytest.mark.slow
def test_lockstep_launch_reproduces_the_in_process_run_and_itself(tmp_path):
    scn_path = short_paper_dynamic(tmp_path, 20.0)
    out = tmp_path / "launch"
    _launch(scn_path, out)
    multi = np.load(out / "trajectory.npz")
    scn = load_scenario(str(scn_path))
    ref = simulate(scn, "proposed").trajectory(scn).arrays()
    assert np.array_equal(np.round(multi["t"] * 1000), np.round(ref["t"] * 1000))  # same samples
    assert np.abs(multi["pos_enu_m"] - ref["pos_enu_m"]).max() < 1e-4
    assert np.array_equal(multi["avoiding"], ref["avoiding"])
    metrics = json.loads((out / "metrics.json").read_text())
    from results.metrics import compute_metrics
    from results.writer import metric_params

    ref["safety_distance_m"] = np.asarray(0.7)
    expected = compute_metrics(ref, metric_params(scn)).as_dict()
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

    # a second launch gives identical files (apart from the wall-clock figures)
    again = tmp_path / "again"
    _launch(scn_path, again)
    second = np.load(again / "trajectory.npz")
    assert sorted(second.files) == sorted(multi.files)
    for key in multi.files:
        assert np.array_equal(multi[key], second[key], equal_nan=multi[key].dtype.kind == "f"), key
    m2 = json.loads((again / "metrics.json").read_text())
    wall = {"wall_time_s", "real_time_factor", "phase_wall_s", "mission_real_time_factor"}
    assert {k: v for k, v in metrics.items() if k not in wall} == {
        k: v for k, v in m2.items() if k not in wall
    }


def _processes_with(marker: str) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker in cmd and state != "Z":
            pids.append(int(entry.name))
    return pids


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_killing_the_launcher_leaves_no_child_process(tmp_path, signum):
    scn_path = short_paper_dynamic(tmp_path, 100.0)
    offset = free_port_offset(4)
    marker = f"--port-offset {offset} "
    proc = start_launch(scn_path, tmp_path / "run", "--port-offset", str(offset), new_session=True)
    deadline = time.monotonic() + 60
    while len(_processes_with(marker)) < 5 and time.monotonic() < deadline:  # gcs + 4 vehicles
        time.sleep(0.2)
    assert len(_processes_with(marker)) >= 5
    time.sleep(3.0)  # well into the run
    t0 = time.monotonic()
    os.kill(proc.pid, signum)
    proc.wait(timeout=15)
    stopped_s = time.monotonic() - t0
    # stopped before the mission completed: 128 + the signal (130 Ctrl-C, 143 SIGTERM)
    assert proc.returncode == 128 + signum
    assert stopped_s < 6.0
    leftover = _processes_with(marker)
    assert leftover == [], f"left behind: {leftover}"
    # and the ports are free again
    plan = PortPlan(offset)
    import socket

    for i in range(1, 5):
        for host, port in (plan.vehicle_api_local(i), plan.vehicle_gcs_local(i)):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s_:
                s_.bind((host, port))


def test_vehicle_ignores_garbage_and_commands_for_other_systems():
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    api = plan.vehicle_api_remote(1)[1]
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{api}", source_system=200, source_component=190
    )
    proc = subprocess.Popen([*CLI, "vehicle", "--id", "1", "--port-offset", str(offset)], cwd=ROOT)
    try:
        _wait_msg(conn, "HEARTBEAT", 20.0)
        import random
        import socket

        rng = random.Random(7)
        target = plan.vehicle_api_local(1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(2000):
                s.sendto(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))), target)
            # a valid frame with a corrupted checksum
            frame = bytearray(
                conn.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(conn.mav)
            )
            frame[-1] ^= 0xFF
            s.sendto(bytes(frame), target)
        m = mavutil.mavlink
        conn.mav.command_long_send(
            2, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
        )  # for system 2
        time.sleep(1.0)
        hb = _wait_msg(conn, "HEARTBEAT", 5.0)
        assert (
            not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
        )  # not armed by garbage or by others' commands
        assert proc.poll() is None  # still running
        assert (
            _command(conn, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
        )  # still answers
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        conn.close()
    assert proc.returncode == 0


@pytest.mark.slow
def test_realtime_launch_holds_the_formation_and_reports_its_timing(tmp_path):
    scn_path = short_paper_dynamic(tmp_path, 20.0)
    out = tmp_path / "rt"
    proc = _launch(scn_path, out, clock="realtime")
    assert "leader-to-vehicle zenoh latency" in proc.stdout  # the figures are printed
    m = json.loads((out / "metrics.json").read_text())
    for key in (
        "real_time_factor",
        "leader_latency_p50_ms",
        "leader_latency_p99_ms",
        "max_clock_lag_ms",
        "vehicle_cpu_mean_pct",
        "vehicle_cpu_max_pct",
    ):
        assert isinstance(m[key], float) and math.isfinite(m[key]) and m[key] >= 0.0, key
    assert m["leader_latency_p50_ms"] <= m["leader_latency_p99_ms"]
    # a vehicle process that flies spends CPU, and cannot spend more than the machine has
    assert 0.0 < m["vehicle_cpu_mean_pct"] <= m["vehicle_cpu_max_pct"] <= 100.0 * os.cpu_count()
    assert "CPU per vehicle process over the mission" in proc.stdout
    assert 0.0 <= m["host_cpu_idle_fraction"] <= 1.0  # Linux: read from /proc/stat
    # the formation holds: assembled, no contact, separation kept, bounded tracking error
    assert m["collisions"] == 0 and m["min_separation_m"] > 0.7
    assert math.isfinite(m["assembled_time_s"]) and m["max_tracking_error_m"] < 1.5
    traj = np.load(out / "trajectory.npz")
    assert np.allclose(np.diff(traj["t"]), 0.02) and traj["t"][-1] == pytest.approx(20.0)


def test_parameter_protocol_list_read_set_reject_and_effect_in_flight():
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    api = plan.vehicle_api_remote(1)[1]
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{api}", source_system=200, source_component=190
    )
    proc = subprocess.Popen([*CLI, "vehicle", "--id", "1", "--port-offset", str(offset)], cwd=ROOT)
    m = mavutil.mavlink
    real32 = m.MAV_PARAM_TYPE_REAL32
    try:
        _wait_msg(conn, "HEARTBEAT", 20.0)
        conn.mav.param_request_list_send(1, 1)
        got = {}
        count = None
        deadline = time.monotonic() + 5
        while (count is None or len(got) < count) and time.monotonic() < deadline:
            pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if pv is not None:
                count = pv.param_count
                got[pv.param_index] = (pv.param_id, pv.param_value, pv.param_type)
        assert count is not None and count >= 20 and sorted(got) == list(range(count))
        assert all(len(pid) <= 16 and ptype == real32 for pid, _, ptype in got.values())
        names = {pid: v for pid, v, _ in got.values()}
        assert names["MIS_TAKEOFF_ALT"] == pytest.approx(2.5)
        # read by name and by index
        conn.mav.param_request_read_send(1, 1, b"FORM_BETA", -1)
        pv = _wait_msg(conn, "PARAM_VALUE", 5.0, lambda p: p.param_id == "FORM_BETA")
        idx = pv.param_index
        conn.mav.param_request_read_send(1, 1, b"", idx)
        assert (
            _wait_msg(conn, "PARAM_VALUE", 5.0, lambda p: p.param_index == idx).param_id
            == "FORM_BETA"
        )
        # a set is echoed; a refused set echoes the value in force
        conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 4.0, real32)
        pv = _wait_msg(conn, "PARAM_VALUE", 5.0, lambda p: p.param_id == "MIS_TAKEOFF_ALT")
        assert pv.param_value == pytest.approx(4.0)
        conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 1000.0, real32)
        pv = _wait_msg(conn, "PARAM_VALUE", 5.0, lambda p: p.param_id == "MIS_TAKEOFF_ALT")
        assert pv.param_value == pytest.approx(4.0)
        # the change takes effect: takeoff climbs to the new MIS_TAKEOFF_ALT
        assert _command(conn, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
        nan = math.nan
        assert (
            _command(conn, 1, m.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan)
            == m.MAV_RESULT_ACCEPTED
        )
        pos = _wait_msg(conn, "LOCAL_POSITION_NED", 30.0, lambda p: p.z < -3.9)
        assert pos.z > -4.3
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        conn.close()
    assert proc.returncode == 0

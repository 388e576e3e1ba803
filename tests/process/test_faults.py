"""Faults on real processes in real time: a vehicle killed mid-formation, and
the ground station killed and restarted (vehicle_sim/autopilot/failsafe.py says what the
vehicles do; gcs/station.py how the station marks a vehicle lost)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from sitl import CLI, ROOT, pid_of, short_paper_dynamic, start_launch

from protocol.mavlink import px4_custom_mode
from protocol.ports import PortPlan, free_port_offset
from world.scenario import load_scenario

HOLD, LAND, MISSION = px4_custom_mode(4, 3), px4_custom_mode(4, 6), px4_custom_mode(4, 11)


class Lines:
    """A child's output lines with the wall time each arrived."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[tuple[float, str]] = []
        assert proc.stdout is not None
        self._t = threading.Thread(target=self._read, args=(proc.stdout,), daemon=True)
        self._t.start()

    def _read(self, stream: object) -> None:
        for line in stream:  # type: ignore[attr-defined]
            self.lines.append((time.monotonic(), line.rstrip()))

    def wait_for(self, text: str, timeout_s: float) -> float:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for t, line in list(self.lines):
                if text in line:
                    return t
            time.sleep(0.05)
        raise AssertionError(f"no {text!r} within {timeout_s} s:\n" + self.text())

    def text(self) -> str:
        return "\n".join(line for _, line in self.lines)


@pytest.mark.slow
def test_a_killed_vehicle_is_marked_lost_and_the_others_fly_on(tmp_path: Path) -> None:
    scn_path = short_paper_dynamic(tmp_path, 40.0)
    offset = free_port_offset(4)
    out = tmp_path / "out"
    launch = start_launch(
        scn_path, out, "--clock", "realtime", "--port-offset", str(offset), "--no-web"
    )
    lines = Lines(launch)
    try:
        lines.wait_for("armed in formation mode", 120)
        time.sleep(12.0)  # formation assembled
        # vehicle 2 hears the leader; vehicle 1 hears only vehicle 2 (its only path)
        os.kill(pid_of("vehicle", "--id", "2", "--port-offset", str(offset)), signal.SIGKILL)
        killed_at = time.monotonic()
        noticed_at = lines.wait_for("vehicle 2 lost", 30)
        launch.wait(timeout=180)
    finally:
        if launch.poll() is None:
            launch.send_signal(signal.SIGTERM)
            launch.wait(timeout=30)
    print(lines.text())
    # the launcher names the death and its mission time; the station completed
    # and wrote its results, so the launch exits 0 (swarm_sitl/launch.py)
    assert re.search(
        r"launch: vehicle 2 killed by SIGKILL at mission t = [0-9.]+ s; the ground station "
        r"carries on with 3 vehicles",
        lines.text(),
    ), lines.text()
    assert launch.returncode == 0, lines.text()
    # the heartbeat timeout is 3 s; the rest is one loop period of slack
    assert noticed_at - killed_at < 4.0
    m = json.loads((out / "metrics.json").read_text())
    assert list(m["lost_vehicles"]) == ["2"]
    # the three others kept formation (vehicle 1 on the leader fallback),
    # avoided every obstacle and kept their distance
    assert m["collisions"] == 0 and m["min_separation_m"] > 0.7
    assert m["max_tracking_error_m"] < 1.5
    import numpy as np

    traj = np.load(out / "trajectory.npz")
    assert list(traj["vehicle_ids"]) == [1, 3, 4]
    assert traj["t"][-1] == pytest.approx(40.0, abs=0.05)


def _listen(plan: PortPlan, vid: int) -> mavutil.mavfile:
    return mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{plan.vehicle_api_remote(vid)[1]}", source_system=202
    )


@pytest.mark.slow
def test_vehicles_hold_then_land_without_the_station_and_a_new_station_resumes(
    tmp_path: Path,
) -> None:
    scn_path = short_paper_dynamic(tmp_path, 20.0)
    scn = load_scenario(str(scn_path))
    offset = free_port_offset(4)
    plan = PortPlan(offset)
    fleet = f"faults{offset}"
    common = ["--port-offset", str(offset), "--fleet", fleet, "--clock", "realtime"]
    listeners = {v: _listen(plan, v) for v in range(1, 5)}
    vehicles = [
        subprocess.Popen(
            [*CLI, "vehicle", "--id", str(v), "--start=" + ",".join(map(repr, pos)), *common],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for v, pos in enumerate(scn.initial_enu_m, start=1)
    ]

    def station(out: Path) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [*CLI, "gcs", str(scn_path), "--out", str(out), "--no-web", *common],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )

    def modes_until(cond, timeout_s: float) -> dict[int, int]:
        """Latest custom_mode (and armed flag in bit 0 of a second dict) per vehicle."""
        deadline = time.monotonic() + timeout_s
        latest: dict[int, tuple[int, bool]] = {}
        while time.monotonic() < deadline:
            for v, conn in listeners.items():
                hb = conn.recv_match(type="HEARTBEAT", blocking=False)
                while hb is not None:
                    if hb.get_srcSystem() == v:
                        latest[v] = (hb.custom_mode, bool(hb.base_mode & 128))
                    hb = conn.recv_match(type="HEARTBEAT", blocking=False)
            if len(latest) == 4 and cond(latest):
                return latest  # type: ignore[return-value]
            time.sleep(0.05)
        raise AssertionError(f"timed out; last heartbeats {latest}")

    first = station(tmp_path / "first")
    lines = Lines(first)
    second = None
    try:
        lines.wait_for("armed in formation mode", 120)
        time.sleep(8.0)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
        # COM_LDR_LOSS_T (2 s): Hold; COM_LDR_LAND_T (10 s) later: Land, then disarm
        modes_until(lambda s: all(m == HOLD and armed for m, armed in s.values()), 20)
        modes_until(lambda s: all(m == LAND for m, _ in s.values()), 30)
        modes_until(lambda s: not any(armed for _, armed in s.values()), 60)
        # a new ground station finds the vehicles, arms them and flies the mission
        second = station(tmp_path / "second")
        lines2 = Lines(second)
        lines2.wait_for("armed in formation mode", 120)
        modes_until(lambda s: all(m == MISSION and armed for m, armed in s.values()), 30)
        second.wait(timeout=180)
        assert second.returncode == 0, lines2.text()
    finally:
        for p in [first, *([second] if second else []), *vehicles]:
            if p.poll() is None:
                p.terminate()
        for p in [first, *([second] if second else []), *vehicles]:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
        for conn in listeners.values():
            conn.close()
    m = json.loads((tmp_path / "second" / "metrics.json").read_text())
    assert m["collisions"] == 0 and m["min_separation_m"] > 0.7 and not m["lost_vehicles"]

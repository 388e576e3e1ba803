"""What a launch says of its children, on real processes (swarm_sitl/launch.py).

Finding 3 of issue 14: a real-time launch whose ground station is SIGKILLed
mid-mission said nothing, stopped every vehicle in mid-air at once, and exited
247. Now it names the death and the mission time, leaves the vehicles to their
own failsafes (Hold, Land, disarm: vehicle_sim/autopilot/failsafe.py) while it
listens on the station's port and goes on writing their tlogs, stops them once
they are down, and exits 128 + 9. In lockstep the vehicles' clock died with the
station: they are stopped at once, and the exit status is non-zero too.
"""

from __future__ import annotations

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
from sitl import pid_of, start_launch, stop_process

from protocol.mavlink import FORMATION_MODE, decode_px4_custom_mode, mavlink2
from protocol.ports import free_port_offset
from world.fleets import fleet_scenario_text

m = mavlink2
HOLD, LAND = (4, 3), (4, 6)


class Lines:
    """A launch's output (stdout and stderr) line by line, read by a thread."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        assert proc.stdout is not None
        out = proc.stdout
        self._t = threading.Thread(target=lambda: self.lines.extend(iter(out.readline, "")))
        self._t.daemon = True
        self._t.start()

    def wait_for(self, text: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if text in line:
                    return line
            time.sleep(0.1)
        raise AssertionError(f"no {text!r} in {timeout_s} s:\n" + self.text())

    def text(self) -> str:
        return "".join(self.lines)


def _tlog_states(path: Path) -> tuple[list[tuple[bool, tuple[int, int]]], int | None]:
    """The (armed, mode) changes of a tlog's heartbeats, and its last landed state."""
    log = mavutil.mavlink_connection(str(path))
    states: list[tuple[bool, tuple[int, int]]] = []
    landed = None
    while (msg := log.recv_match()) is not None:
        kind = msg.get_type()
        assert kind != "BAD_DATA", path
        if kind == "HEARTBEAT":
            state = (
                bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED),
                decode_px4_custom_mode(msg.custom_mode),
            )
            if not states or states[-1] != state:
                states.append(state)
        elif kind == "EXTENDED_SYS_STATE":
            landed = msg.landed_state
    return states, landed


def _leftovers(offset: int) -> list[int]:
    """Live processes of this launch (its port offset on their command line)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if b"--port-offset" in cmd and str(offset).encode() in cmd and state != "Z":
            found.append(int(entry.name))
    return found


@pytest.mark.slow
def test_a_killed_ground_station_is_named_and_the_vehicles_land_on_their_failsafes(
    tmp_path: Path,
) -> None:
    scn = tmp_path / "fleet-2.toml"
    scn.write_text(fleet_scenario_text(2, 30.0))
    offset = free_port_offset(2)
    out = tmp_path / "run"
    proc = start_launch(scn, out, "--clock", "realtime", "--port-offset", str(offset), "--no-web")
    lines = Lines(proc)
    try:
        lines.wait_for("armed in formation mode", 180)
        lines.wait_for("gcs: t =  10.0", 60)
        os.kill(pid_of("gcs", "--port-offset", str(offset)), signal.SIGKILL)
        killed = lines.wait_for("launch: gcs killed by SIGKILL", 10)
        proc.wait(timeout=180)
    finally:
        stop_process(proc)
    text = lines.text()
    # which process, which signal, at what mission time, and what happens next
    found = re.search(
        r"launch: gcs killed by SIGKILL at mission t = ([0-9.]+) s; vehicles continue", killed
    )
    assert found, text
    assert 9.5 <= float(found[1]) <= 13.0, text
    for vid in (1, 2):
        down = re.search(
            rf"launch: vehicle {vid} landed and disarmed at mission t = ([0-9.]+) s", text
        )
        assert down, text
        # Hold after 2 s, Land 10 s later, down from 2 m at 0.6 m/s, disarmed 1 s after
        assert float(found[1]) + 12.0 < float(down[1]) < float(found[1]) + 40.0, text
    assert proc.returncode == 128 + signal.SIGKILL, text
    assert not (out / "metrics.json").exists()  # no results: the station died before them
    for vid in (1, 2):
        # the tlog goes on past the station's death: formation, Hold, Land, disarmed on the ground
        states, landed = _tlog_states(out / "tlogs" / f"vehicle-{vid}.tlog")
        modes = [mode for _, mode in states]
        flying = modes.index(FORMATION_MODE)
        assert flying < modes.index(HOLD, flying) < modes.index(LAND, flying), states
        assert states[-1][0] is False and landed == m.MAV_LANDED_STATE_ON_GROUND, states
        log = (out / "logs" / f"vehicle-{vid}.log").read_text()
        assert f"vehicle {vid}: stopped at t = " in log  # stopped by the launcher, log kept
    assert _leftovers(offset) == []


@pytest.mark.slow
def test_a_lockstep_launch_whose_station_dies_stops_its_frozen_vehicles_and_fails(
    tmp_path: Path,
) -> None:
    scn = tmp_path / "fleet-2.toml"
    scn.write_text(fleet_scenario_text(2, 600.0))
    offset = free_port_offset(2)
    proc = start_launch(
        scn, tmp_path / "run", "--clock", "lockstep", "--port-offset", str(offset), "--no-web"
    )
    lines = Lines(proc)
    try:
        lines.wait_for("gcs: t =  10.0", 240)
        os.kill(pid_of("gcs", "--port-offset", str(offset)), signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        stop_process(proc)
    text = lines.text()
    found = re.search(
        r"launch: gcs killed by SIGKILL at mission t = ([0-9.]+) s \(its last report\); in lockstep",
        text,
    )
    assert found and float(found[1]) >= 10.0, text
    assert proc.returncode == 128 + signal.SIGKILL, text
    assert _leftovers(offset) == []

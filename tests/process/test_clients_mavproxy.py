"""MAVProxy (the `mavproxy` package), driven non-interactively through its stdin,
flies a real vehicle process, and downloads the parameters of one vehicle of a
running multi-vehicle launch while our ground station flies it.

MAVProxy connects as the port plan says (`PortPlan.mavproxy_master(i)`: it sends
to the vehicle's ground-station link, which answers the address it heard from).
Each command is written to MAVProxy's stdin once the previous step is seen done,
and every step is checked twice: in MAVProxy's output, and in what the vehicle
itself reports to a second, plain MAVLink endpoint (`Listener`, pymavlink's parser
on a raw socket) bound on the vehicle's API link. MAVProxy runs in `tmp_path`, where
it writes its state files (mav.tlog, mav.parm).

PX4 conventions (the vehicle presents itself as PX4): `long NAV_TAKEOFF` with NaN
altitude takes MIS_TAKEOFF_ALT (MAVProxy's `takeoff ALT` sends an ArduPilot-style
relative altitude in param7, which PX4 reads as AMSL), `long NAV_LAND` lands
(`land` sends ArduPilot's DO_LAND_START), `long DO_SET_MODE 129 main sub` sets a
PX4 mode (MAVProxy 1.8.75's `mode NAME` fails for every PX4 mode with "required
argument is not a float"; see shared/notes/mavlink-clients.md, section 3).

The mavproxy package is a test dependency (pyproject `test` extra): without it
this module fails at import, it is never skipped.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import MAVProxy  # noqa: F401  (the client under test must be installed: fail, not skip)
import pytest
from mavproxy_client import MavProxy, mavproxy
from sitl import CLI, Listener, child_process

from protocol.mavlink import FORMATION_MODE, mavlink2, px4_custom_mode
from protocol.ports import PortPlan, free_port_offset
from world.fleets import fleet_scenario_text

m = mavlink2

STARTUP_S = 90.0  # a vehicle process imports numpy/scipy/trimesh: slow on a loaded VM
STEP_S = 60.0  # any one flight phase (the slowest, landing from 3.5 m, takes ~8 s)
ARMED = m.MAV_MODE_FLAG_SAFETY_ARMED


def _saved_params(path: Path) -> dict[str, float]:
    """mav.parm as MAVProxy saves it: `NAME value` per line."""
    out = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, value = line.split()[:2]
            out[name] = float(value)
    return out


def _check_param_download(mp: MavProxy, listener: Listener, vid: int, since: int) -> None:
    """MAVProxy detected the vehicle and holds its whole parameter set, as the
    vehicle reports it to another client."""
    mp.expect(rf"Detected vehicle {vid}:1 on link 0", since, STARTUP_S)
    count = int(mp.expect(r"Received (\d+) parameters", since, STEP_S).group(1))
    vehicle = listener.all_params()
    assert count == len(vehicle) == listener.params["MIS_TAKEOFF_ALT"].param_count
    saved_path = Path(mp.expect(rf"Saved {count} parameters to (\S+)", since, 10.0)[1])
    assert saved_path.is_relative_to(mp.state_dir)  # its state files stay in tmp_path
    saved = _saved_params(saved_path)
    assert saved.keys() == vehicle.keys()
    for name, value in vehicle.items():
        assert saved[name] == pytest.approx(value, abs=1e-5), name


def test_mavproxy_detects_downloads_arms_takes_off_changes_mode_and_lands(
    tmp_path: Path,
) -> None:
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    listener = Listener(plan.vehicle_api_remote(1)[1], 1)  # where MAVSDK would listen
    args = [*CLI, "vehicle", "--id", "1", "--port-offset", str(offset), "--start=1,-2,0"]
    try:
        with (
            child_process(args, tmp_path / "vehicle.log") as vehicle,
            mavproxy(plan.mavproxy_master(1), tmp_path) as mp,
        ):
            listener.wait("HEARTBEAT", lambda h: True, STARTUP_S)
            _check_param_download(mp, listener, 1, 0)

            # a parameter set through MAVProxy is what the vehicle then holds
            takeoff_alt_m = 3.5
            mp.send(f"param set MIS_TAKEOFF_ALT {takeoff_alt_m}")  # sent from its idle loop
            deadline = time.monotonic() + 20.0
            while listener.read_param("MIS_TAKEOFF_ALT") != pytest.approx(takeoff_alt_m):
                assert time.monotonic() < deadline, "MAVProxy's param set never arrived"
                time.sleep(0.2)
            at = mp.send("param fetch MIS_TAKEOFF_ALT")  # and MAVProxy reads it back
            mp.expect(rf"MIS_TAKEOFF_ALT = {takeoff_alt_m:.7f}", at, 10.0)

            at = mp.send("arm throttle")
            mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", at, 10.0)
            mp.expect(r"\bARMED$", at, 10.0)
            listener.wait("HEARTBEAT", lambda h: h.base_mode & ARMED, 10.0)

            # PX4 takeoff: NaN altitude, the vehicle climbs to MIS_TAKEOFF_ALT, then holds
            at = mp.send("long NAV_TAKEOFF 0 0 0 nan nan nan nan")
            mp.expect(r"NAV_TAKEOFF: ACCEPTED", at, 10.0)
            mp.expect(r"Mode TAKEOFF", at, 10.0)
            mp.expect(r"Mode LOITER", mp.after, STEP_S)  # then PX4 AUTO.LOITER: Hold
            listener.wait(  # settled at the height (MAVProxy's view may lag a little)
                "LOCAL_POSITION_NED",
                lambda p: abs(p.z + takeoff_alt_m) < 0.05 and abs(p.vz) < 0.05,
                STEP_S,
            )
            assert (True, px4_custom_mode(4, 2)) in listener.modes
            at = mp.send("status GLOBAL_POSITION_INT")
            rel_mm = int(mp.expect(r"GLOBAL_POSITION_INT \{.*relative_alt : (-?\d+)", at, 10.0)[1])
            assert abs(rel_mm / 1000.0 - takeoff_alt_m) < 0.1

            # change mode: PX4 Position (main 3), custom mode + armed flags (129)
            at = mp.send("long DO_SET_MODE 129 3 0")
            mp.expect(r"DO_SET_MODE: ACCEPTED", at, 10.0)
            mp.expect(r"Mode POSCTL", at, 10.0)
            listener.wait("HEARTBEAT", lambda h: h.custom_mode == px4_custom_mode(3, 0), 10.0)

            # land: the vehicle touches down and disarms by itself
            at = mp.send("long NAV_LAND")
            mp.expect(r"NAV_LAND: ACCEPTED", at, 10.0)
            mp.expect(r"Mode LAND", at, 10.0)
            mp.expect(r"\bDISARMED$", mp.after, STEP_S)
            listener.wait(
                "EXTENDED_SYS_STATE", lambda s: s.landed_state == m.MAV_LANDED_STATE_ON_GROUND, 10.0
            )
            hb = listener.wait("HEARTBEAT", lambda h: not h.base_mode & ARMED, 10.0)
            assert hb.custom_mode == px4_custom_mode(4, 3)  # Hold, on the ground
            pos = listener.latest["LOCAL_POSITION_NED"]
            assert abs(pos.x - -2.0) < 0.2 and abs(pos.y - 1.0) < 0.2 and abs(pos.z) < 0.1
            at = mp.send("status EXTENDED_SYS_STATE")
            mp.expect(rf"landed_state : {m.MAV_LANDED_STATE_ON_GROUND}\b", at, 10.0)
            assert vehicle.poll() is None, "the vehicle process died"
        assert mp.ended_on_eof  # non-interactive use ends with its input
        assert vehicle.returncode == 0, (tmp_path / "vehicle.log").read_text()[-2000:]
        assert (tmp_path / "mav.tlog").stat().st_size > 0  # its state went to tmp_path
    finally:
        listener.close()


@pytest.mark.slow
def test_mavproxy_downloads_the_parameters_of_one_vehicle_of_a_launch_beside_our_gcs(
    tmp_path: Path,
) -> None:
    offset = free_port_offset(2)
    plan = PortPlan(offset)
    scn = tmp_path / "fleet-2.toml"
    scn.write_text(fleet_scenario_text(2, 60.0))
    out = tmp_path / "launch"
    args = [*CLI, "launch", str(scn), "--clock", "realtime", "--out", str(out)]
    args += ["--port-offset", str(offset), "--no-web"]
    log = tmp_path / "launch.log"
    # vehicle 2's API link is free in a launch (MAVSDK's place): the listener sits there
    listener = Listener(plan.vehicle_api_remote(2)[1], 2)
    state_dir = tmp_path / "mavproxy"
    state_dir.mkdir()
    try:
        with child_process(args, log) as launch:
            # the ground station arms the fleet and starts formation flight (Mission)
            listener.wait(
                "HEARTBEAT",
                lambda h: h.base_mode & ARMED and h.custom_mode == px4_custom_mode(*FORMATION_MODE),
                STARTUP_S,
            )
            with mavproxy(plan.mavproxy_master(2), state_dir) as mp:
                # Formation is a PX4 external mode (AUTO, sub 11): pymavlink names it UNKNOWN
                mp.expect(r"Mode UNKNOWN", 0, STARTUP_S)
                _check_param_download(mp, listener, 2, 0)
                at = mp.send("status EXTENDED_SYS_STATE")
                mp.expect(rf"landed_state : {m.MAV_LANDED_STATE_IN_AIR}\b", at, 10.0)
            # the ground station's mission goes on to its end: landing, results
            try:
                launch.wait(timeout=300)
            except subprocess.TimeoutExpired:
                raise AssertionError("the launch did not finish") from None
        assert launch.returncode == 0, log.read_text()[-3000:]
        assert (out / "metrics.json").is_file()
        assert (out / "tlogs" / "vehicle-2.tlog").stat().st_size > 0
    finally:
        listener.close()

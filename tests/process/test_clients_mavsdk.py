"""MAVSDK-Python 4 (the `mavsdk` package, its bundled native library) flies a real
vehicle process, and reads one vehicle of a running multi-vehicle launch while our
ground station flies it.

What the vehicle really did is read independently of MAVSDK: a second, plain
MAVLink endpoint (`Listener`, pymavlink's parser on a raw socket) listens where
the ground station would, on the vehicle's ground-station link, and the start
position given on the command line is the truth while the vehicle is on the
ground. In flight MAVSDK's geodetic position (GLOBAL_POSITION_INT on the API link,
converted to local NED about the fleet origin) is compared with the listener's
LOCAL_POSITION_NED (ground-station link) while the vehicle is nearly still, so the
two samples, taken a few milliseconds apart, show the same point.

The mavsdk package is a test dependency (pyproject `test` extra): without it this
module fails at import, it is never skipped.
"""

from __future__ import annotations

import asyncio
import math
import subprocess
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, TypeVar

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, System
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mavsdk.exceptions import MavsdkError
from sitl import CLI, Listener, child_process

from protocol import frames
from protocol.mavlink import mavlink2, px4_custom_mode
from protocol.ports import PortPlan, free_port_offset
from world.fleets import fleet_scenario_text

m = mavlink2
T = TypeVar("T")

START_ENU_M = (2.0, 3.0, 0.0)  # the standalone vehicle's --start: north 3 m, east 2 m
POSITION_TOL_M = 0.1  # the bound between MAVSDK's position and the simulator's
STARTUP_S = 90.0  # a vehicle process imports numpy/scipy/trimesh: slow on a loaded VM
STEP_S = 60.0  # any one flight phase (the slowest, landing from 3 m, takes ~8 s)


HOME = frames.Home()  # the vehicles' default geodetic origin (`--home` not given)


def _ned_from_position(pos: Any) -> tuple[float, float, float]:
    """MAVSDK's geodetic Position -> NED metres about the fleet origin HOME."""
    enu = frames.geodetic_to_enu(HOME, pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m)
    return frames.enu_to_ned(enu)


def _dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.dist(a, b)


async def _until(
    get: Callable[[], Awaitable[T]], cond: Callable[[T], bool], timeout_s: float, what: str
) -> T:
    """Poll a MAVSDK getter until `cond` holds (a getter may raise before its first value)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    last: object = None
    while loop.time() < deadline:
        try:
            value = await get()
        except MavsdkError as exc:
            last = exc
        else:
            last = value
            if cond(value):
                return value
        await asyncio.sleep(0.1)
    raise AssertionError(f"MAVSDK: {what} not seen in {timeout_s} s (last: {last!r})")


def _config() -> Configuration:
    return Configuration.create_with_component_type(ComponentType.GROUND_STATION)


async def _discover(sdk: Mavsdk, plan: PortPlan, vid: int) -> System:
    await sdk.add_any_connection(plan.mavsdk_url(vid))
    system = await sdk.first_autopilot(timeout_s=STARTUP_S)
    assert system is not None, f"MAVSDK discovered no autopilot on {plan.mavsdk_url(vid)}"
    assert await system.get_system_id() == vid
    assert await system.has_autopilot()
    assert (await system.autopilot_type()).name == "PX4"
    return system


def _still(p: Any) -> bool:
    """LOCAL_POSITION_NED of a vehicle moving slower than 0.1 m/s: MAVSDK's latest
    position and the listener's, a few milliseconds apart, differ by well under
    POSITION_TOL_M."""
    return math.sqrt(p.vx**2 + p.vy**2 + p.vz**2) < 0.1


def _position_matches(tel_pos: Any, listener: Listener, what: str) -> None:
    mavsdk_ned = _ned_from_position(tel_pos)
    sim_ned = listener.local_ned_m()
    assert _dist(mavsdk_ned, sim_ned) < POSITION_TOL_M, (what, mavsdk_ned, sim_ned)


async def _fly(plan: PortPlan, listener: Listener) -> None:
    async with Mavsdk(_config()) as sdk:
        system = await _discover(sdk, plan, 1)
        tel, action = TelemetryAsync(system), ActionAsync(system)
        param, offboard = ParamAsync(system), OffboardAsync(system)

        assert await _until(tel.health_all_ok, bool, 30.0, "health_all_ok")
        health = await tel.health()
        assert health.is_armable and health.is_home_position_ok and health.is_global_position_ok

        # on the ground: MAVSDK's position is the simulator's start, and what the
        # ground-station link reports
        await _until(tel.landed_state, lambda s: s.name == "ON_GROUND", 10.0, "on ground")
        pos = await tel.position()
        start_ned = frames.enu_to_ned(START_ENU_M)
        assert _dist(_ned_from_position(pos), start_ned) < POSITION_TOL_M, pos
        listener.wait("LOCAL_POSITION_NED", lambda _: True, 10.0)
        _position_matches(pos, listener, "landed")
        pv = await tel.position_velocity_ned()
        local = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        assert _dist(local, start_ned) < POSITION_TOL_M, local
        home = await tel.home()
        assert _dist((home.local_north_m, home.local_east_m, home.local_down_m), start_ned) < 0.01
        assert not await tel.armed() and not await tel.in_air()

        # parameters: read, write, read back; the vehicle itself (asked by the
        # listener, another client) holds the new value; a refused value raises
        cruise = await param.get_param_float("MPC_XY_CRUISE")
        assert cruise == pytest.approx(listener.read_param("MPC_XY_CRUISE"))
        await param.set_param_float("MPC_XY_CRUISE", cruise + 0.5)
        assert await param.get_param_float("MPC_XY_CRUISE") == pytest.approx(cruise + 0.5)
        assert listener.read_param("MPC_XY_CRUISE") == pytest.approx(cruise + 0.5)
        takeoff_alt_m = 3.0
        await param.set_param_float("MIS_TAKEOFF_ALT", takeoff_alt_m)
        assert await action.get_takeoff_altitude() == pytest.approx(takeoff_alt_m)
        with pytest.raises(ParamError):
            await param.set_param_float("MIS_TAKEOFF_ALT", 1000.0)  # above its 100 m range
        assert listener.read_param("MIS_TAKEOFF_ALT") == pytest.approx(takeoff_alt_m)
        everything = await param.get_all_params()
        n_params = len(everything.float_params) + len(everything.int_params)
        assert n_params == listener.params["MIS_TAKEOFF_ALT"].param_count

        # arm, take off to MIS_TAKEOFF_ALT (PX4: NaN altitude), hover
        await action.arm()
        assert await _until(tel.armed, bool, 10.0, "armed")
        listener.wait("HEARTBEAT", lambda h: h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 10.0)
        await action.takeoff()
        await _until(tel.flight_mode, lambda f: f == FlightMode.TAKEOFF, 10.0, "Takeoff")
        await _until(tel.in_air, bool, STEP_S, "in air")
        await _until(tel.flight_mode, lambda f: f == FlightMode.HOLD, STEP_S, "Hold after takeoff")
        pos = await _until(
            tel.position,
            lambda p: abs(p.relative_altitude_m - takeoff_alt_m) < POSITION_TOL_M,
            STEP_S,
            f"hover at {takeoff_alt_m} m",
        )
        assert (True, px4_custom_mode(4, 2)) in listener.modes  # it went through Takeoff
        listener.wait(
            "LOCAL_POSITION_NED",
            lambda p: abs(-p.z - takeoff_alt_m) < POSITION_TOL_M and _still(p),
            STEP_S,
        )
        _position_matches(await tel.position(), listener, "hovering")

        # offboard: a position setpoint (NED) 2 m north, 2 m east of the start
        target = PositionNedYaw(north_m=5.0, east_m=4.0, down_m=-takeoff_alt_m, yaw_deg=0.0)
        target_ned = (5.0, 4.0, -takeoff_alt_m)
        await offboard.set_position_ned(target)
        await offboard.start()
        await _until(tel.flight_mode, lambda f: f == FlightMode.OFFBOARD, 10.0, "Offboard")

        async def local_ned_m() -> tuple[float, float, float]:
            pv = await tel.position_velocity_ned()
            return (pv.position.north_m, pv.position.east_m, pv.position.down_m)

        await _until(
            local_ned_m, lambda p: _dist(p, target_ned) < POSITION_TOL_M, STEP_S, "setpoint"
        )
        listener.wait(
            "LOCAL_POSITION_NED",
            lambda p: _dist((p.x, p.y, p.z), target_ned) < POSITION_TOL_M and _still(p),
            STEP_S,
        )
        _position_matches(await tel.position(), listener, "offboard")
        assert listener.latest["HEARTBEAT"].custom_mode == px4_custom_mode(6, 0)
        await offboard.stop()
        await _until(tel.flight_mode, lambda f: f == FlightMode.HOLD, 10.0, "Hold after offboard")

        # land; the vehicle disarms by itself (COM_DISARM_LAND), nobody sends disarm
        await action.land()
        await _until(tel.flight_mode, lambda f: f == FlightMode.LAND, 10.0, "Land")
        await _until(tel.in_air, lambda a: not a, STEP_S, "on the ground")
        await _until(tel.armed, lambda a: not a, STEP_S, "disarmed by itself")
        hb = listener.wait(
            "HEARTBEAT", lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 10.0
        )
        assert hb.custom_mode == px4_custom_mode(4, 3)  # back in Hold, disarmed
        landed = _ned_from_position(await tel.position())
        assert _dist(landed[:2], target_ned[:2]) < 0.2 and abs(landed[2]) < POSITION_TOL_M
        _position_matches(await tel.position(), listener, "landed again")


def test_mavsdk_discovers_checks_health_and_flies_a_vehicle(tmp_path: Path) -> None:
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    listener = Listener(plan.gcs_port, 1)  # where the ground station (or QGC) listens
    try:
        args = [*CLI, "vehicle", "--id", "1", "--port-offset", str(offset)]
        args.append("--start=" + ",".join(str(c) for c in START_ENU_M))
        with child_process(args, tmp_path / "vehicle.log") as proc:
            asyncio.run(asyncio.wait_for(_fly(plan, listener), timeout=600.0))
            assert proc.poll() is None, "the vehicle process died"
        assert proc.returncode == 0, (tmp_path / "vehicle.log").read_text()[-2000:]
    finally:
        listener.close()


# --------------------------------------------------------------- beside our GCS


def _launch_args(tmp_path: Path, offset: int, duration_s: float) -> list[str]:
    scn = tmp_path / "fleet-2.toml"
    scn.write_text(fleet_scenario_text(2, duration_s))
    out = tmp_path / "launch"
    args = [*CLI, "launch", str(scn), "--clock", "realtime", "--out", str(out)]
    return [*args, "--port-offset", str(offset), "--no-web"]


async def _watch_vehicle_2(plan: PortPlan) -> None:
    async with Mavsdk(_config()) as sdk:
        system = await _discover(sdk, plan, 2)
        tel, param = TelemetryAsync(system), ParamAsync(system)
        # our ground station arms the fleet and starts formation flight (Formation, a PX4
        # external mode: MAVSDK's FlightMode has no member for those, UNKNOWN)
        await _until(tel.flight_mode, lambda f: f == FlightMode.UNKNOWN, STARTUP_S, "Formation")
        assert await _until(tel.in_air, bool, STEP_S, "in air")
        assert await tel.armed()
        assert await _until(tel.health_all_ok, bool, 30.0, "health_all_ok")

        # the geodetic position agrees with the local one (both from the vehicle,
        # moving at ~0.6 m/s: the two messages are at most a tick apart)
        async def both() -> tuple[Any, Any]:
            return await tel.position(), await tel.position_velocity_ned()

        def consistent(pp: tuple[Any, Any]) -> bool:
            g = _ned_from_position(pp[0])
            p = pp[1].position
            return _dist(g, (p.north_m, p.east_m, p.down_m)) < POSITION_TOL_M

        # the fleet climbs to the leader's height, 2 m above the origin
        await _until(tel.position, lambda p: p.relative_altitude_m > 1.5, STEP_S, "climb to 2 m")
        pos, pv = await _until(both, consistent, 30.0, "geodetic = local position")
        assert abs(pos.relative_altitude_m - 2.0) < 0.5, pos.relative_altitude_m
        assert abs(pv.position.down_m + 2.0) < 0.5, pv.position.down_m

        # a parameter the mission does not use, read and written in flight
        rtl = await param.get_param_float("RTL_RETURN_ALT")
        await param.set_param_float("RTL_RETURN_ALT", rtl + 1.0)
        assert await param.get_param_float("RTL_RETURN_ALT") == pytest.approx(rtl + 1.0)
        assert await tel.flight_mode() == FlightMode.UNKNOWN  # still the ground station's


@pytest.mark.slow
def test_mavsdk_reads_one_vehicle_of_a_launch_while_our_ground_station_flies_it(
    tmp_path: Path,
) -> None:
    offset = free_port_offset(2)
    plan = PortPlan(offset)
    log = tmp_path / "launch.log"
    with child_process(_launch_args(tmp_path, offset, 60.0), log) as launch:
        asyncio.run(asyncio.wait_for(_watch_vehicle_2(plan), timeout=400.0))
        # the ground station finishes its mission undisturbed: lands, writes results
        try:
            launch.wait(timeout=300)
        except subprocess.TimeoutExpired:
            raise AssertionError("the launch did not finish") from None
    assert launch.returncode == 0, log.read_text()[-3000:]
    assert (tmp_path / "launch" / "metrics.json").is_file()
    assert (tmp_path / "launch" / "tlogs" / "vehicle-2.tlog").stat().st_size > 0

"""A signed fleet driven by MAVSDK, which cannot sign (issue 14, item 6):
`--api-unsigned-loopback`, on real processes with MAVSDK-Python 4.

- A vehicle with `--signing-key` and the flag: MAVSDK (unsigned) discovers it,
  arms it and takes off over the API link; the ground-station link still
  refuses an unsigned arm, and the API link a wrongly signed one; everything
  the vehicle sends is still signed (a listener with the key reads it).
- The same vehicle without the flag: MAVSDK's arm goes unanswered and the
  vehicle stays disarmed.
- A signed real-time launch with the flag: MAVSDK lands vehicle 2 of the
  flying fleet; the mission goes on with the other and completes (exit 0).
"""

from __future__ import annotations

import asyncio
import re
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, System
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from sitl import CLI, Listener, child_process

from protocol.mavlink import mavlink2, new_parser, px4_custom_mode
from protocol.ports import PortPlan, free_port_offset
from protocol.signing import SignedParser, write_key
from world.fleets import fleet_scenario_text

m = mavlink2
ARMED = m.MAV_MODE_FLAG_SAFETY_ARMED
STARTUP_S = 90.0
STEP_S = 60.0


def _config() -> Configuration:
    return Configuration.create_with_component_type(ComponentType.GROUND_STATION)


async def _until(get: Any, cond: Any, timeout_s: float, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    last: object = None
    while time.monotonic() < deadline:
        try:
            last = await get()
        except Exception as exc:  # a getter before its first value (MavsdkError)
            last = exc
        else:
            if cond(last):
                return last
        await asyncio.sleep(0.1)
    raise AssertionError(f"MAVSDK: {what} not seen in {timeout_s} s (last: {last!r})")


async def _system(sdk: Mavsdk, plan: PortPlan, vid: int) -> System:
    await sdk.add_any_connection(plan.mavsdk_url(vid))
    system = await sdk.first_autopilot(timeout_s=STARTUP_S)
    assert system is not None and await system.get_system_id() == vid
    return system


def _vehicle(offset: int, key: Path, *extra: str) -> list[str]:
    return [
        *CLI,
        "vehicle",
        "--id",
        "1",
        "--port-offset",
        str(offset),
        "--signing-key",
        str(key),
        *extra,
    ]


def _stop_line(log: Path) -> str:
    return next(line for line in log.read_text().splitlines() if "stopped at t =" in line)


def _arm_frame(sender: Any) -> bytes:
    return bytes(m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(sender))


async def _arm_and_take_off(plan: PortPlan, gcs_view: Listener) -> None:
    async with Mavsdk(_config()) as sdk:
        system = await _system(sdk, plan, 1)
        tel, action = TelemetryAsync(system), ActionAsync(system)
        await _until(tel.health_all_ok, bool, 30.0, "health_all_ok")
        await action.arm()
        assert await _until(tel.armed, bool, 10.0, "armed")
        await action.takeoff()
        await _until(tel.in_air, bool, STEP_S, "in air")
        await _until(tel.flight_mode, lambda f: f == FlightMode.HOLD, STEP_S, "Hold after takeoff")
        # the signed ground-station link shows the same (read with the key)
        gcs_view.wait(
            "HEARTBEAT",
            lambda h: h.custom_mode == px4_custom_mode(4, 3) and h.base_mode & ARMED,
            10.0,
        )
        await action.land()
        await _until(tel.armed, lambda a: not a, STEP_S, "landed and disarmed by itself")


class SignedListener(Listener):
    """A Listener whose parser holds the key: it takes in only what is signed with it."""

    def __init__(self, port: int, key: bytes) -> None:
        super().__init__(port, 1, heartbeat=False)
        self._rx = SignedParser(key, 0, 0, time.time)


def test_mavsdk_arms_a_signing_vehicle_over_a_loopback_api_link_that_takes_unsigned(
    tmp_path: Path,
) -> None:
    key_file = tmp_path / "fleet.key"
    key = write_key(key_file)
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    gcs_view = SignedListener(plan.gcs_port, key)  # where the (signing) ground station would be
    log = tmp_path / "vehicle.log"
    try:
        with child_process(_vehicle(offset, key_file, "--api-unsigned-loopback"), log) as proc:
            gcs_view.wait("HEARTBEAT", lambda h: not h.base_mode & ARMED, STARTUP_S)
            # the ground-station link is signed-only: an unsigned arm there changes nothing
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
                raw.sendto(_arm_frame(new_parser(250, 190)), plan.vehicle_gcs_local(1))
                # and the API link refuses a frame signed with another key
                raw.sendto(
                    _arm_frame(SignedParser(bytes(32), 250, 190, time.time)),
                    plan.vehicle_api_local(1),
                )
            time.sleep(2.0)
            assert not gcs_view.latest["HEARTBEAT"].base_mode & ARMED
            asyncio.run(asyncio.wait_for(_arm_and_take_off(plan, gcs_view), timeout=300.0))
            assert proc.poll() is None
    finally:
        gcs_view.close()
    text = log.read_text()
    assert "the API link (loopback) also takes unsigned messages" in text
    stop = _stop_line(log)
    accepted = re.search(r"unsigned accepted on the API link (\d+)", stop)
    assert accepted and int(accepted[1]) > 10, stop  # MAVSDK's heartbeats and commands
    rejected = re.search(r"signing rejections \{'unsigned': (\d+), 'bad_signature': (\d+)", stop)
    assert rejected and int(rejected[1]) >= 1 and int(rejected[2]) >= 1, stop


async def _arm_unanswered(plan: PortPlan) -> None:
    async with Mavsdk(_config()) as sdk:
        system = await _system(sdk, plan, 1)  # its signed telemetry is heard
        tel, action = TelemetryAsync(system), ActionAsync(system)
        with pytest.raises(ActionError):
            await action.arm()
        await asyncio.sleep(1.0)
        assert not await tel.armed()


def test_without_the_flag_mavsdk_cannot_arm_a_signing_vehicle(tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key = write_key(key_file)
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    gcs_view = SignedListener(plan.gcs_port, key)
    log = tmp_path / "vehicle.log"
    try:
        with child_process(_vehicle(offset, key_file), log):
            gcs_view.wait("HEARTBEAT", lambda h: True, STARTUP_S)
            asyncio.run(asyncio.wait_for(_arm_unanswered(plan), timeout=200.0))
            assert not gcs_view.latest["HEARTBEAT"].base_mode & ARMED
            assert all(not armed for armed, _ in gcs_view.modes)
    finally:
        gcs_view.close()
    stop = _stop_line(log)
    rejected = re.search(r"signing rejections \{'unsigned': (\d+)", stop)
    assert rejected and int(rejected[1]) > 0, stop
    assert "unsigned accepted" not in stop


async def _land_vehicle_2(plan: PortPlan) -> None:
    async with Mavsdk(_config()) as sdk:
        system = await _system(sdk, plan, 2)
        tel, action = TelemetryAsync(system), ActionAsync(system)
        await _until(tel.in_air, bool, STARTUP_S + STEP_S, "vehicle 2 in formation flight")
        await asyncio.sleep(3.0)
        await action.land()
        await _until(tel.flight_mode, lambda f: f == FlightMode.LAND, 10.0, "Land")
        await _until(tel.armed, lambda a: not a, STEP_S, "vehicle 2 landed and disarmed")


@pytest.mark.slow
def test_mavsdk_lands_one_vehicle_of_a_signed_launch(tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    write_key(key_file)
    scn = tmp_path / "fleet-2.toml"
    scn.write_text(fleet_scenario_text(2, 40.0))
    offset = free_port_offset(2)
    plan = PortPlan(offset)
    out = tmp_path / "run"
    args = [*CLI, "launch", str(scn), "--clock", "realtime", "--out", str(out), "--no-web"]
    args += [
        "--port-offset",
        str(offset),
        "--signing-key",
        str(key_file),
        "--api-unsigned-loopback",
    ]
    log = tmp_path / "launch.log"
    with child_process(args, log) as launch:
        asyncio.run(asyncio.wait_for(_land_vehicle_2(plan), timeout=400.0))
        try:
            launch.wait(timeout=300)
        except subprocess.TimeoutExpired:
            raise AssertionError("the launch did not finish") from None
    assert launch.returncode == 0, log.read_text()[-3000:]
    assert "MAVLink 2 signing" in log.read_text()
    for vid in (1, 2):
        vlog = (out / "logs" / f"vehicle-{vid}.log").read_text()
        assert "the API link (loopback) also takes unsigned messages" in vlog
    stop2 = _stop_line(out / "logs" / "vehicle-2.log")
    # vehicle 2 took MAVSDK's unsigned messages; the ground station's were all signed
    assert int(re.search(r"unsigned accepted on the API link (\d+)", stop2)[1]) > 0  # type: ignore[index]
    assert "'unsigned': 0, 'bad_signature': 0, 'replay': 0" in stop2, stop2
    assert (out / "metrics.json").is_file()

"""The ground station's start of a real-time fleet, on real vehicle processes:
a vehicle that disarmed by itself while the rest of the fleet was slow to arm
(COM_DISARM_PRFLT) is armed again, once, before its formation start is
retried; without the re-arm, the refusal names the vehicle, its armed state
and the reason it gave."""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as m
from sitl import CLI, child_process, short_paper_dynamic

from gcs.station import GroundStation, StationError
from protocol.mavlink import FORMATION_MODE, param_set_message
from protocol.ports import PortPlan, free_port_offset
from world.scenario import load_scenario

ARM = m.MAV_CMD_COMPONENT_ARM_DISARM
FORMATION = (float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), *map(float, FORMATION_MODE))


def _until(gs: GroundStation, cond: Callable[[], bool], what: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
        time.sleep(0.02)
        gs.poll()


def test_formation_start_arms_again_a_vehicle_that_disarmed_while_waiting(
    tmp_path: Path,
) -> None:
    scn = load_scenario(str(short_paper_dynamic(tmp_path, 20.0)))
    offset = free_port_offset(scn.n_vehicles)
    fleet = f"rearm{offset}"
    lines: list[str] = []
    gs = GroundStation.open(scn, "proposed", PortPlan(offset), fleet, None, log=lines.append)
    common = ["--port-offset", str(offset), "--fleet", fleet, "--clock", "realtime"]
    try:
        with ExitStack() as stack:
            for i, pos in enumerate(scn.initial_enu_m, start=1):
                args = [*CLI, "vehicle", "--id", str(i), "--start=" + ",".join(map(repr, pos))]
                stack.enter_context(child_process([*args, *common], tmp_path / f"v{i}.log"))
            n = scn.n_vehicles
            _until(gs, lambda: len(gs.hub.vehicles) == n, "heartbeats of every vehicle", 60.0)
            gs.publish_world()
            # vehicle 1 disarms after 3 s armed on the ground without taking off
            gs.hub.send(
                1, param_set_message(1, 1, "COM_DISARM_PRFLT", 3.0, m.MAV_PARAM_TYPE_REAL32)
            )
            gs.command_all(ARM, (1.0,), "arm", retry_s=60.0)
            armed = lambda v: gs.hub.vehicles[v].armed  # noqa: E731 (as its heartbeat says)
            _until(gs, lambda: all(armed(v) for v in range(1, n + 1)), "armed heartbeats", 10.0)
            _until(gs, lambda: not armed(1), "disarm of vehicle 1", 10.0)
            assert all(armed(v) for v in range(2, n + 1))  # their COM_DISARM_PRFLT is 10 s
            with pytest.raises(StationError) as refused:
                gs.command_all(m.MAV_CMD_DO_SET_MODE, FORMATION, "formation start", retry_s=2.0)
            assert str(refused.value) == (
                "vehicles [1] did not accept formation start: "
                "vehicle 1 disarmed, last said 'Formation rejected: not armed'"
            )
            gs.command_all(
                m.MAV_CMD_DO_SET_MODE, FORMATION, "formation start", retry_s=60.0, rearm=True
            )
            rearms = [line for line in lines if "arming again" in line]
            # once: a heartbeat older than the new arming (1 Hz) is no reason to arm again
            assert rearms == ["gcs: vehicles [1] disarmed while waiting; arming again"]
            _until(gs, lambda: armed(1), "vehicle 1 armed again", 10.0)
    finally:
        gs.close()

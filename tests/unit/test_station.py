"""The ground station on a fake clock, built around fakes (its constructor does
no I/O): a stand-in UDP socket with scripted vehicles behind it (they answer
COMMAND_LONG with COMMAND_ACK and send heartbeats, packed and parsed by
pymavlink as on the wire) and a fake zenoh bus. What real time made slow or
flaky to test on processes: link-loss detection, command retries, the
formation start's retry and re-arm, the lockstep tick's timeout."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from gcs.mav_hub import MavHub
from gcs.station import TICK_TIMEOUT_S, GroundStation, StationError
from protocol import payloads
from protocol.mavlink import (
    FORMATION_MODE,
    heartbeat_base_mode,
    mavlink2,
    new_parser,
    parse_datagram,
    px4_custom_mode,
)
from world.fleets import fleet_scenario_text
from world.scenario import load_scenario_text

m = mavlink2
ARM = m.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = m.MAV_CMD_DO_SET_MODE


class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class FakeSocket:
    """The hub's UDP socket: what the station sends is handed to `fleet`,
    what the fleet sends waits in `inbox`."""

    def __init__(self) -> None:
        self.inbox: deque[tuple[bytes, tuple[str, int]]] = deque()
        self.sent: list[tuple[Any, tuple[str, int]]] = []
        self._parser = new_parser()

    def recvfrom(self, _n: int) -> tuple[bytes, tuple[str, int]]:
        if not self.inbox:
            raise BlockingIOError
        return self.inbox.popleft()

    def sendto(self, data: bytes, addr: tuple[str, int]) -> None:
        msgs, _ = parse_datagram(self._parser, data)
        self.sent += [(msg, addr) for msg in msgs]

    def fileno(self) -> int:
        return -1

    def close(self) -> None:
        pass


class FakeFleet:
    """Vehicles behind the socket. `answer(vid, command, n)` gives the n-th
    answer (0, 1, ...) of vehicle vid to a command: a MAV_RESULT, or None for
    no answer at all."""

    def __init__(
        self, sock: FakeSocket, clock: FakeClock, n: int, answer: Callable[[int, int, int], Any]
    ) -> None:
        self.sock, self.clock, self.answer = sock, clock, answer
        self.armed = dict.fromkeys(range(1, n + 1), False)
        self.beating = dict.fromkeys(range(1, n + 1), True)
        self.heard: dict[tuple[int, int], list[Any]] = {}
        self._mavs = {v: m.MAVLink(None, srcSystem=v, srcComponent=1) for v in self.armed}
        self._seen = 0
        self._last_beat = -1e9

    def _send(self, vid: int, msg: Any) -> None:
        self.sock.inbox.append((bytes(msg.pack(self._mavs[vid])), ("127.0.0.1", 18570 + vid)))

    def step(self) -> None:
        for msg, (_, port) in self.sock.sent[self._seen :]:
            vid = port - 18570
            if msg.get_type() != "COMMAND_LONG" or vid not in self.armed:
                continue
            got = self.heard.setdefault((vid, msg.command), [])
            got.append(msg)
            result = self.answer(vid, msg.command, len(got) - 1)
            if result is None:
                continue
            if msg.command == ARM and result == m.MAV_RESULT_ACCEPTED:
                self.armed[vid] = msg.param1 == 1.0
            self._send(vid, m.MAVLink_command_ack_message(msg.command, result, 0, 0, 250, 190))
        self._seen = len(self.sock.sent)
        if self.clock.t - self._last_beat >= 1.0:
            self._last_beat = self.clock.t
            for vid, beating in self.beating.items():
                if beating:
                    mode = px4_custom_mode(4, 3)
                    base = heartbeat_base_mode(self.armed[vid])
                    self._send(vid, m.MAVLink_heartbeat_message(2, 12, base, mode, 4, 3))


class FakeBus:
    """The zenoh side: every vehicle's state of tick 0 is there at once."""

    def __init__(self, n: int, clock: FakeClock) -> None:
        self.clock, self.n = clock, n
        self.put_log: list[tuple[str, Any]] = []
        self.on_wait: Callable[[], None] = lambda: None
        """The vehicles go on (heartbeats) while the station waits on zenoh."""
        self._pending = [self._state(v, 0) for v in range(1, n + 1)]

    @staticmethod
    def _state(vid: int, tick: int) -> tuple[str, float, bytes]:
        st = payloads.VehicleState(
            vid=vid, t_s=tick * 0.01, tick=tick, agent_pos_enu_m=(0, 0, 0),
            agent_vel_enu_mps=(0, 0, 0), pos_enu_m=(0, 0, 0), vel_enu_mps=(0, 0, 0),
            q_wxyz=(1, 0, 0, 0), armed=False, landed=True, mode="hold",
        )  # fmt: skip
        return ("state", 0.0, payloads.encode(st))

    def put(self, what: str, payload: Any) -> None:
        self.put_log.append((what, payload))

    def put_mesh(self, mesh: Any) -> None:
        self.put_log.append(("mesh", mesh))

    def poll_states(self, n_vehicles: int) -> None:
        pass

    def drain(self) -> list[tuple[str, float, bytes]]:
        out, self._pending = self._pending, []
        return out

    def wait(self, timeout_s: float) -> list[tuple[str, float, bytes]]:
        self.clock.t += timeout_s
        self.on_wait()
        return self.drain()

    def fileno(self) -> int:
        return -2

    def close(self) -> None:
        pass


def _station(
    n: int, answer: Callable[[int, int, int], Any]
) -> tuple[GroundStation, FakeFleet, FakeBus, list[str]]:
    text = fleet_scenario_text(n, 10.0)
    scn = load_scenario_text(text, Path("<fleet>"))
    clock = FakeClock()
    sock = FakeSocket()
    fleet = FakeFleet(sock, clock, n, answer)
    bus = FakeBus(n, clock)
    lines: list[str] = []

    def wait_io(_fds: list[int], timeout_s: float) -> None:
        clock.t += timeout_s
        fleet.step()

    bus.on_wait = fleet.step
    hub = MavHub(sock, clock=clock, log=lines.append)
    gs = GroundStation(
        scn, "proposed", "fake", hub, bus, clock=clock, wait_io=wait_io, log=lines.append
    )
    gs.config_text = text
    for _ in range(3):
        wait_io([], 0.5)
        gs.poll()
    return gs, fleet, bus, lines


def _accept(vid: int, command: int, n: int) -> int:
    return m.MAV_RESULT_ACCEPTED


def test_a_vehicle_whose_heartbeat_stops_is_lost_and_comes_back() -> None:
    gs, fleet, _, lines = _station(3, _accept)
    assert set(gs.hub.vehicles) == {1, 2, 3} and gs.lost == {}
    fleet.beating[2] = False
    for _ in range(5):  # 2.5 s: not yet
        gs.wait_io([], 0.5)
        gs.poll()
    assert gs.lost == {}
    for _ in range(2):  # past 3 s without a heartbeat
        gs.wait_io([], 0.5)
        gs.poll()
    assert list(gs.lost) == [2] and gs.active() == [1, 3]
    assert any("vehicle 2 lost" in line for line in lines)
    fleet.beating[2] = True
    gs.wait_io([], 1.0)
    gs.poll()
    assert gs.lost == {} and any("vehicle 2 is back" in line for line in lines)


def test_a_command_nobody_answers_is_sent_again_with_its_confirmation_counted() -> None:
    def first_lost(vid: int, command: int, n: int) -> int | None:
        return None if n == 0 else m.MAV_RESULT_ACCEPTED

    gs, fleet, _, _ = _station(2, first_lost)
    gs.command_all(ARM, (1.0,), "arm", retry_s=10.0)
    for vid in (1, 2):
        sent = fleet.heard[(vid, ARM)]
        assert [c.confirmation for c in sent] == [0, 1]  # the retry 0.5 s later
    assert all(fleet.armed.values())


def test_the_formation_start_retries_and_arms_again_a_vehicle_that_disarmed() -> None:
    """Vehicle 1 refuses the start for a while (its formation data is late),
    disarms meanwhile (COM_DISARM_PRFLT on the ground), is armed again by the
    station, then accepts."""

    def answer(vid: int, command: int, n: int) -> int:
        if vid == 1 and command == SET_MODE:
            return m.MAV_RESULT_TEMPORARILY_REJECTED if n < 4 else m.MAV_RESULT_ACCEPTED
        return m.MAV_RESULT_ACCEPTED

    gs, fleet, _, lines = _station(2, answer)
    gs.command_all(ARM, (1.0,), "arm", retry_s=60.0)
    fleet.armed[1] = False  # disarmed by itself on the ground
    gs.wait_io([], 1.0)
    gs.poll()
    main, sub = FORMATION_MODE
    params = (float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub))
    gs.command_all(SET_MODE, params, "formation start", retry_s=60.0, rearm=True)
    assert len(fleet.heard[(1, ARM)]) == 2 and len(fleet.heard[(2, ARM)]) == 1
    assert len(fleet.heard[(1, SET_MODE)]) == 5 and len(fleet.heard[(2, SET_MODE)]) == 1
    assert fleet.armed[1] and any("[1] disarmed while waiting; arming again" in ln for ln in lines)


def test_a_start_that_never_succeeds_fails_naming_the_vehicle_and_its_reason() -> None:
    def never(vid: int, command: int, n: int) -> int:
        return m.MAV_RESULT_TEMPORARILY_REJECTED

    gs, _, _, _ = _station(2, never)
    with pytest.raises(StationError, match=r"vehicles \[1, 2\] did not accept arm: vehicle 1"):
        gs.command_all(ARM, (1.0,), "arm", retry_s=5.0)


def test_a_refusal_that_cannot_change_is_an_error_at_once() -> None:
    def denied(vid: int, command: int, n: int) -> int:
        return m.MAV_RESULT_DENIED if vid == 2 else m.MAV_RESULT_ACCEPTED

    gs, _, _, _ = _station(2, denied)
    t0 = gs.clock()
    with pytest.raises(StationError, match=r"vehicle 2 refused arm \(MAV_RESULT 2\)"):
        gs.command_all(ARM, (1.0,), "arm", retry_s=60.0)
    assert gs.clock() - t0 < 5.0


def test_a_lockstep_tick_no_vehicle_reports_times_out() -> None:
    from gcs.mission import tick

    gs, _, bus, _ = _station(2, _accept)
    t0 = gs.clock()
    with pytest.raises(StationError, match="waiting for tick 0 from every vehicle"):
        tick(gs, 0)
    assert TICK_TIMEOUT_S <= gs.clock() - t0 < TICK_TIMEOUT_S + 1.0
    assert [w for w, _ in bus.put_log] == ["tick"]


def test_a_tick_goes_on_without_a_vehicle_lost_meanwhile() -> None:
    """A vehicle that stops reporting and heartbeating leaves the tick after 3 s
    (the others' states of tick 1 arrived): the lockstep flies on."""
    from gcs.mission import tick

    gs, fleet, bus, _ = _station(2, _accept)
    fleet.beating[2] = False
    bus._pending = [bus._state(1, 1)]
    tick(gs, 0)
    assert list(gs.lost) == [2] and 1 in gs.states[1]

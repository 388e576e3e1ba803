"""A MAVLink client on one autopilot, as the conformance rules use it: it
finds the target, answers with a ground-station heartbeat at 1 Hz, keeps what
it hears, and sends commands, requests and parameters.

Every wait is bounded by the client's `deadline` (set per rule by the runner):
past it, `RuleTimeoutError` ends the rule, so one silent rule never hangs a run.
The link statistics the link rules read (frame versions, sequence gaps per
component) are counted for every frame of the target system.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from swarm_sitl.conform.link import Link
from swarm_sitl.conform.messages import mavall, new_parser, with_header

m = mavall
CLIENT_SYSID = 246  # not 245 (MAVSDK), 250 (our ground station), 255 (QGC, MAVProxy)
CLIENT_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER
AUTOPILOT_COMPID = 1
KEPT = frozenset({"STATUSTEXT", "HOME_POSITION", "AUTOPILOT_VERSION", "MISSION_ITEM_REACHED"})
"""Kept while waiting for something else (events and one-shot answers)."""
NON_VEHICLE_TYPES = frozenset(
    {
        m.MAV_TYPE_GCS,
        m.MAV_TYPE_ONBOARD_CONTROLLER,
        m.MAV_TYPE_GIMBAL,
        m.MAV_TYPE_ADSB,
        m.MAV_TYPE_CAMERA,
        m.MAV_TYPE_ANTENNA_TRACKER,
    }
)
ACK_QUIET_S = 0.6


class RuleTimeoutError(Exception):
    """The rule's time is up."""


class CheckError(Exception):
    """A rule's check failed; the message says what was seen."""


Cond = Callable[[Any], bool]


def _always(msg: Any) -> bool:
    return True


class Client:
    """One target autopilot (system `sysid`, component 1) behind a Link."""

    def __init__(self, link: Link, sysid: int | None = None) -> None:
        self.link = link
        self.parser = new_parser(CLIENT_SYSID, CLIENT_COMPID)
        self.link.parser = self.parser
        self.sysid = sysid
        self.deadline: float | None = None
        self.backlog: deque[Any] = deque(maxlen=500)
        self.inbox: deque[Any] = deque()
        """Received and not yet looked at (a datagram carries several messages)."""
        self.latest: dict[str, Any] = {}
        self._last_beat_s = -math.inf
        self.frames_v1 = 0
        self.frames_v2 = 0
        self.seq_frames = 0
        self.seq_lost = 0
        self._last_seq: dict[int, int] = {}

    # --- the target -----------------------------------------------------------
    def find_target(self, timeout_s: float) -> Any:
        """The first HEARTBEAT of a vehicle's autopilot (component 1; of `sysid`
        if given); its system becomes the target. None if none is heard."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for msg in self.link.receive(min(0.2, max(end - time.monotonic(), 0.0))):
                if (
                    msg.get_type() == "HEARTBEAT"
                    and msg.get_srcComponent() == AUTOPILOT_COMPID
                    and msg.type not in NON_VEHICLE_TYPES
                    and (self.sysid is None or msg.get_srcSystem() == self.sysid)
                ):
                    self.sysid = msg.get_srcSystem()
                    self.send_heartbeat()
                    return msg
            self.send_heartbeat(due_only=True)
        return None

    # --- sending ----------------------------------------------------------------
    def send(self, msg: Any) -> None:
        self.link.send(msg.pack(self.parser))

    def send_heartbeat(self, due_only: bool = False) -> None:
        now = time.monotonic()
        if due_only and now - self._last_beat_s < 1.0:
            return
        self._last_beat_s = now
        self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    @property
    def target(self) -> tuple[int, int]:
        assert self.sysid is not None, "no target yet"
        return (self.sysid, AUTOPILOT_COMPID)

    def command_long(
        self,
        command: int,
        *params: float,
        target: tuple[int, int] | None = None,
        confirmation: int = 0,
    ) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.send(
            m.MAVLink_command_long_message(*(target or self.target), command, confirmation, *p)
        )

    def command_int(
        self,
        command: int,
        frame: int,
        p: Iterable[float] = (0.0, 0.0, 0.0, 0.0),
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        target: tuple[int, int] | None = None,
    ) -> None:
        self.send(
            m.MAVLink_command_int_message(
                *(target or self.target), frame, command, 0, 0, *p, x, y, z
            )
        )

    # --- receiving --------------------------------------------------------------
    def _left(self, timeout_s: float) -> float:
        now = time.monotonic()
        if self.deadline is not None:
            if now >= self.deadline:
                raise RuleTimeoutError()
            return min(timeout_s, self.deadline - now)
        return timeout_s

    def _count(self, msg: Any) -> None:
        buf = msg.get_msgbuf()
        if buf and buf[0] == 0xFD:
            self.frames_v2 += 1
        else:
            self.frames_v1 += 1
        comp = msg.get_srcComponent()
        seq = msg.get_seq()
        last = self._last_seq.get(comp)
        if last is not None:
            self.seq_frames += 1
            # as pymavlink and QGroundControl count loss: the numbers skipped
            self.seq_lost += (seq - last - 1) % 256
        self._last_seq[comp] = seq

    def pump(self, timeout_s: float) -> list[Any]:
        """The target's messages (any component) that arrive within timeout_s."""
        got = self.link.receive(self._left(timeout_s))
        self.send_heartbeat(due_only=True)
        out = []
        for msg in map(with_header, got):
            if msg.get_srcSystem() != self.sysid:
                continue
            self._count(msg)
            if msg.get_srcComponent() == AUTOPILOT_COMPID:
                self.latest[msg.get_type()] = msg
            out.append(msg)
        return out

    def recv(
        self, kinds: set[str], timeout_s: float, cond: Cond = _always, any_component: bool = False
    ) -> Any:
        """The next message of `kinds` from the autopilot (backlog first) meeting cond."""
        for msg in list(self.backlog):
            if msg.get_type() in kinds and cond(msg):
                self.backlog.remove(msg)
                return msg
        end = time.monotonic() + timeout_s
        while True:
            while self.inbox:
                msg = self.inbox.popleft()
                if not any_component and msg.get_srcComponent() != AUTOPILOT_COMPID:
                    continue
                if msg.get_type() in kinds and cond(msg):
                    return msg
                if msg.get_type() in KEPT:
                    self.backlog.append(msg)
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.inbox.extend(self.pump(min(left, 0.2)))

    def wait(
        self,
        kind: str | Iterable[str],
        timeout_s: float = 5.0,
        cond: Cond = _always,
        what: str = "",
    ) -> Any:
        """The next matching message; Fail naming it if none comes in timeout_s."""
        kinds = {kind} if isinstance(kind, str) else set(kind)
        msg = self.recv(kinds, timeout_s, cond)
        if msg is None:
            raise CheckError(f"no {what or '/'.join(sorted(kinds))} within {timeout_s:g} s")
        return msg

    def collect(
        self, kind: str | Iterable[str], seconds: float, cond: Cond = _always, limit: int = 0
    ) -> list[Any]:
        kinds = {kind} if isinstance(kind, str) else set(kind)
        out: list[Any] = []
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0 and not (limit and len(out) >= limit):
            msg = self.recv(kinds, min(left, 0.2), cond)
            if msg is not None:
                out.append(msg)
        return out

    def drain(self) -> None:
        """Forget what was received so far (kept events too)."""
        self.backlog.clear()
        self.inbox.clear()
        while self.pump(0.0):
            pass

    # --- commands -----------------------------------------------------------------
    def acks(self, command: int, timeout_s: float = 3.0, quiet_s: float = ACK_QUIET_S) -> list[Any]:
        """The COMMAND_ACKs for `command`: the first within timeout_s, then any
        more within quiet_s; [] when none came."""

        def is_it(a: Any) -> bool:
            return bool(a.command == command)

        first = self.recv({"COMMAND_ACK"}, timeout_s, is_it)
        if first is None:
            return []
        return [first, *self.collect("COMMAND_ACK", quiet_s, is_it)]

    def command(self, command: int, *params: float, timeout_s: float = 3.0, **kw: Any) -> int:
        """COMMAND_LONG; the result of its one ACK addressed to us. Fail otherwise."""
        self.drain()
        self.command_long(command, *params, **kw)
        return self.one_ack(command, timeout_s)

    def one_ack(self, command: int, timeout_s: float = 3.0) -> int:
        acks = self.acks(command, timeout_s)
        if not acks:
            raise CheckError(f"no COMMAND_ACK for command {command} within {timeout_s:g} s")
        if len(acks) != 1:
            raise CheckError(f"{len(acks)} COMMAND_ACKs for one command {command}")
        ack = acks[0]
        if (ack.target_system, ack.target_component) not in ((CLIENT_SYSID, CLIENT_COMPID), (0, 0)):
            raise CheckError(
                f"COMMAND_ACK of {command} addressed to "
                f"{ack.target_system}/{ack.target_component}, not to us"
            )
        return int(ack.result)

    def request_message(
        self,
        msg_id: int,
        kind: str | Iterable[str],
        *params: float,
        timeout_s: float = 3.0,
        cond: Cond = _always,
    ) -> tuple[int, Any]:
        """MAV_CMD_REQUEST_MESSAGE(msg_id, params...): (ACK result, the message or
        None). The message may come before the ACK."""
        kinds = {kind} if isinstance(kind, str) else set(kind)
        self.drain()
        self.command_long(m.MAV_CMD_REQUEST_MESSAGE, msg_id, *params)
        got: Any = None
        result: int | None = None
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0 and (
            result is None or (result == 0 and got is None)
        ):
            msg = self.recv({"COMMAND_ACK", *kinds}, min(left, 0.2))
            if msg is None:
                continue
            if msg.get_type() == "COMMAND_ACK":
                if msg.command == m.MAV_CMD_REQUEST_MESSAGE and result is None:
                    result = int(msg.result)
            elif got is None and cond(msg):
                got = msg
        if result is None:
            raise CheckError(f"no COMMAND_ACK for REQUEST_MESSAGE({msg_id}) within {timeout_s:g} s")
        return result, got

    def heartbeat(self, cond: Cond = _always, timeout_s: float = 5.0) -> Any:
        return self.wait("HEARTBEAT", timeout_s, cond)

    def armed(self) -> bool:
        return bool(self.heartbeat().base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)

"""QGroundControl's connect sequence, as a reusable pymavlink client.

QGroundControl (src/Vehicle/InitialConnectStateMachine.cc) runs these steps
one after the other when it first hears a vehicle; each REQUEST_MESSAGE goes
to component 1 and is resent when no COMMAND_ACK comes (Vehicle.h: 3 retries):

1. AUTOPILOT_VERSION (REQUEST_MESSAGE 148): capabilities, firmware version;
2. PROTOCOL_VERSION (REQUEST_MESSAGE 300; skipped for ArduPilot): without it QGC
   assumes MAVLink 1, and then skips the fence and rally steps;
3. standard modes (StandardModes.cc): AVAILABLE_MODES by REQUEST_MESSAGE 435
   with param2 = mode index, one at a time from 1 until mode_index ==
   number_modes; a refusal ends the step (QGC then uses its firmware plugin's
   mode table);
4. component metadata (ComponentInformationManager): COMPONENT_METADATA 397
   (refused: QGC goes on without it);
5. parameters (ParameterManager): PARAM_REQUEST_LIST, missing indices re-read;
6. mission, 7. geofence, 8. rally points (PlanManager): REQUEST_LIST -> COUNT ->
   items; fence and rally only if AUTOPILOT_VERSION has MISSION_FENCE /
   MISSION_RALLY and the protocol version is 2.

`QgcConnect(client).run()` gives one `Step` per step: done on the first try,
done after retries, skipped (as QGC would) or failed; `first_try()` is the
acceptance of the whole sequence."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from swarm_sitl.conform import mission_client as mc
from swarm_sitl.conform.client import CheckError, Client, m
from swarm_sitl.conform.messages import (
    MSG_ID_AVAILABLE_MODES,
    MSG_ID_COMPONENT_METADATA,
    MSG_ID_PROTOCOL_VERSION,
    protocol_version,
)
from swarm_sitl.conform.rules_params import download as download_params

COMMAND_RETRIES = 3  # Vehicle.h _mavCommandMaxRetryCount
ACK_TIMEOUT_S = 3.0  # Vehicle.h _mavCommandAckTimeoutMSecs
MESSAGE_TIMEOUT_S = 3.0  # after an ACCEPTED, how long we wait for the message


@dataclass(frozen=True)
class Step:
    name: str
    status: str  # "ok", "retried", "refused", "skipped", "failed"
    tries: int
    detail: str

    @property
    def first_try(self) -> bool:
        """Completed without a retry: done, refused at once (QGC goes on) or
        skipped as QGC skips it."""
        return self.status in ("ok", "refused", "skipped") and self.tries <= 1


class QgcConnect:
    """QGroundControl's initial connect, step by step, on one client."""

    def __init__(self, client: Client) -> None:
        self.c = client
        self.capabilities = 0
        self.max_proto = 100
        self.steps: list[Step] = []

    def request(self, msg_id: int, kinds: set[str], *params: float) -> tuple[str, int, Any]:
        """REQUEST_MESSAGE as QGC's Vehicle::requestMessage: resent until ACKed
        (COMMAND_RETRIES); ('ok'|'refused'|'no-ack'|'no-message', tries, msg or
        the refusal's result)."""
        c = self.c
        for tries in range(1, COMMAND_RETRIES + 2):
            c.drain()
            c.command_long(m.MAV_CMD_REQUEST_MESSAGE, msg_id, *params)
            sent_s = time.monotonic()
            acked_s: float | None = None
            got: Any = None
            while True:
                now = time.monotonic()
                if acked_s is None and now - sent_s > ACK_TIMEOUT_S:
                    break  # no ACK: QGC sends the command again
                if acked_s is not None and now - acked_s > MESSAGE_TIMEOUT_S:
                    return "no-message", tries, None
                msg = c.recv({"COMMAND_ACK", *kinds}, 0.2)
                if msg is None:
                    continue
                if msg.get_type() != "COMMAND_ACK":
                    got = got or msg
                elif msg.command == m.MAV_CMD_REQUEST_MESSAGE and acked_s is None:
                    if msg.result != m.MAV_RESULT_ACCEPTED:
                        return "refused", tries, int(msg.result)
                    acked_s = now
                if acked_s is not None and got is not None:
                    return "ok", tries, got
        return "no-ack", COMMAND_RETRIES + 1, None

    def _add(self, name: str, status: str, tries: int, detail: str) -> None:
        self.steps.append(Step(name, status, tries, detail))

    def run(self) -> list[Step]:
        self.steps = []
        self._autopilot_version()
        self._protocol_version()
        self._standard_modes()
        self._component_metadata()
        self._parameters()
        for mission_type, cap in (
            (0, 0),
            (1, m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE),
            (2, m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY),
        ):
            self._plan(mission_type, cap)
        return self.steps

    def first_try(self) -> bool:
        return bool(self.steps) and all(s.first_try for s in self.steps)

    def _autopilot_version(self) -> None:
        how, tries, msg = self.request(m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, {"AUTOPILOT_VERSION"})
        if how == "ok":
            self.capabilities = int(msg.capabilities)
            self._add(
                "autopilot version",
                "ok" if tries == 1 else "retried",
                tries,
                f"capabilities {self.capabilities:#x}",
            )
        else:
            self._add("autopilot version", "failed", tries, how)

    def _protocol_version(self) -> None:
        how, tries, msg = self.request(MSG_ID_PROTOCOL_VERSION, {"PROTOCOL_VERSION", "UNKNOWN_300"})
        pv = protocol_version(msg) if how == "ok" else None
        if pv is None:
            self._add("protocol version", "failed", tries, how if how != "ok" else "undecodable")
            return
        self.max_proto = pv.max_version
        self._add(
            "protocol version",
            "ok" if tries == 1 else "retried",
            tries,
            f"max_version {pv.max_version}",
        )

    def _standard_modes(self) -> None:
        names: list[str] = []
        index, number, tries_all = 1, None, 0
        while number is None or index <= number:
            how, tries, msg = self.request(MSG_ID_AVAILABLE_MODES, {"AVAILABLE_MODES"}, index)
            tries_all += tries - 1
            if how != "ok":
                status = "refused" if how == "refused" and index == 1 else "failed"
                self._add("standard modes", status, tries, f"mode {index}: {how}")
                return
            if msg.mode_index != index:
                self._add(
                    "standard modes", "failed", tries, f"asked mode {index}, got {msg.mode_index}"
                )
                return
            number = int(msg.number_modes)
            names.append(str(msg.mode_name) or f"standard {msg.standard_mode}")
            index += 1
        self._add(
            "standard modes",
            "ok" if tries_all == 0 else "retried",
            tries_all + 1,
            f"{len(names)} modes: {', '.join(names)}",
        )

    def _component_metadata(self) -> None:
        how, tries, msg = self.request(
            MSG_ID_COMPONENT_METADATA, {"COMPONENT_METADATA", "UNKNOWN_397"}
        )
        if how in ("ok", "refused"):
            # a quick refusal is what QGC needs to go on at once
            self._add(
                "component metadata",
                "ok" if tries == 1 else "retried",
                tries,
                "metadata sent" if how == "ok" else f"refused ({msg}): QGC goes on",
            )
        else:
            self._add("component metadata", "failed", tries, f"{how}: QGC waits for timeouts")

    def _parameters(self) -> None:
        pl = download_params(self.c)
        tries = pl.list_requests + (1 if pl.reread else 0)
        if not pl.complete():
            self._add("parameters", "failed", tries, f"{len(pl.by_index)} of {pl.count}")
        else:
            status = "ok" if tries == 1 else "retried"
            self._add(
                "parameters", status, tries, f"{pl.count} parameters, {pl.reread} re-read by index"
            )

    def _plan(self, mission_type: int, cap: int) -> None:
        name = mc.TYPE_NAMES[mission_type]
        if mission_type and not (self.capabilities & cap and self.max_proto >= 200):
            self._add(name, "skipped", 0, "QGC skips it: no capability bit or MAVLink 1")
            return
        try:
            t = mc.download(self.c, mission_type)
        except CheckError as exc:
            self._add(name, "failed", mc.MAX_RETRIES + 1, str(exc))
            return
        self._add(name, "ok" if t.tries == 0 else "retried", t.tries + 1, f"{len(t.items)} items")

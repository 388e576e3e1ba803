"""The MAVLink mission microservice, vehicle side (devguide services/mission.md): upload,
download and clear of the mission, fence and rally plans (pure: messages in, messages
out, time an argument).

`MissionServer.handle(msg, link, t_s)` takes one received mission-protocol message and
returns the messages to send, each with the link to send it on (the link it came in on);
`poll(t_s)` returns the re-requests and cancellations of a timed-out upload. `t_s` is a
wall-clock time in seconds (the shell's monotonic clock: a transfer goes on while a
lockstep simulation clock stands still).

Concurrency (one vehicle, two links, several clients): downloads are stateless reads of
the committed plans, answered to anyone at any time (REQUEST_LIST -> COUNT with the plan's
opaque id; REQUEST_INT or the deprecated REQUEST (seq) -> ITEM_INT), so any number of
clients read at once, during an upload too. Uploads: one at a time for the whole vehicle,
as PX4. A COUNT or CLEAR_ALL from another partner (link, system, component), or of another
mission type, while an upload runs is answered MISSION_ACK MAV_MISSION_DENIED ("not
accepting mission commands from this partner"; PX4 sends ERROR with "busy"), and the
upload goes on.

Upload (partner P, type T): COUNT(n) - n = 0 clears T (ACK ACCEPTED); n over the type's
capacity: NO_SPACE; else REQUEST_INT(0). The expected item is checked (mission_items
.check_item; the plan's structure at the end by check_plan): a bad one ends the upload with
that result code, the stored plan unchanged; a good one is followed by the next request,
and the last by the commit and ACK ACCEPTED with the new opaque id. An out-of-sequence item
is dropped and the expected one re-requested (devguide). COUNT again before item 0
arrived: REQUEST_INT(0) again (our request was lost); later: a new upload with the new
count. The partner's own MISSION_ACK (e.g. OPERATION_CANCELLED) ends the upload silently.
No item for ITEM_TIMEOUT_S: the request is sent again, at most MAX_RETRIES times, then ACK
OPERATION_CANCELLED and idle. A repeat of the last item of the upload that just ended is
answered with the same final ACK again (the partner lost it; PX4 does this). So every upload
ends with one ACK decision, repeated only on such a repeat. MISSION_ITEM (float) is taken
like MISSION_ITEM_INT.

A complete fence plan the shell's `fence_refusal` refuses (home outside it, or the
flying vehicle outside it: PX4's rules) ends with MAV_MISSION_ERROR and a STATUSTEXT.

Clear: CLEAR_ALL(T, or ALL) -> ACK ACCEPTED. MISSION_WRITE_PARTIAL_LIST: not supported
(PX4 has no handler either); ignored. `changed` collects the types whose plan changed,
for the shell to fly the new plan (taken by `take_changes`); `notices` the STATUSTEXT
texts to send.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from protocol import mavlink_ext as ext
from protocol.mavlink import mavlink2
from vehicle_sim.autopilot.mission_items import (
    CAPACITY,
    FENCE,
    MISSION,
    TYPE_NAMES,
    TYPES,
    Item,
    check_item,
    check_plan,
    item_from_message,
    item_message,
    plan_id,
)

m = mavlink2

ITEM_TIMEOUT_S = 0.25
"""Devguide: the timeout for a mission item before it is requested again."""
MAX_RETRIES = 5
"""Devguide: requests sent again before the upload is given up (1.5 s of silence)."""

MESSAGES = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ACK",
        "MISSION_CLEAR_ALL",
    }
)
"""What `handle` takes."""


class Out(NamedTuple):
    link: int
    msg: Any


Partner = tuple[int, int, int]
"""(link index, system id, component id) of a client."""


@dataclass
class _Upload:
    partner: Partner
    mission_type: int
    count: int
    items: list[Item] = field(default_factory=list)
    requested_s: float = 0.0
    retries: int = 0


@dataclass
class _Ended:
    """The last upload's end, to answer a repeat of its last item."""

    partner: Partner
    mission_type: int
    last_seq: int
    result: int
    opaque_id: int


class MissionServer:
    def __init__(self) -> None:
        self.plans: dict[int, tuple[Item, ...]] = {t: () for t in TYPES}
        self.ids: dict[int, int] = {t: 0 for t in TYPES}
        self.current_seq = 0
        """The mission's current item (marked `current` in downloads; set by the shell)."""
        self.upload: _Upload | None = None
        self._ended: _Ended | None = None
        self.changed: set[int] = set()
        self.notices: list[str] = []
        self.ignored = 0
        """Messages that fit no state (stray items, acks, partial lists...)."""
        self.fence_refusal: Callable[[tuple[Item, ...]], str | None] = lambda items: None
        """Why a complete, well-formed fence plan is refused (None: accepted), set by the
        shell: PX4 refuses a fence that leaves home outside, or that the flying vehicle
        would breach at once (MAV_MISSION_ERROR)."""

    # --- the stored plans ------------------------------------------------------
    def _commit(self, mission_type: int, items: tuple[Item, ...]) -> None:
        new_id = plan_id(items)
        if new_id != self.ids[mission_type]:  # the id is the content's (NaN-safe) hash
            self.changed.add(mission_type)
        self.plans[mission_type] = items
        self.ids[mission_type] = new_id

    def take_changes(self) -> set[int]:
        out, self.changed = self.changed, set()
        return out

    # --- messages ----------------------------------------------------------------
    def handle(self, msg: Any, link: int, t_s: float) -> list[Out]:
        kind = msg.get_type()
        partner = (link, msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = int(getattr(msg, "mission_type", MISSION))
        if kind == "MISSION_REQUEST_LIST":
            return self._count(partner, mission_type)
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._item(partner, mission_type, int(msg.seq))
        if kind == "MISSION_COUNT":
            return self._start(partner, mission_type, int(msg.count), t_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._receive(partner, item_from_message(msg), t_s)
        if kind == "MISSION_CLEAR_ALL":
            return self._clear(partner, mission_type)
        if kind == "MISSION_ACK":
            up = self.upload
            if up is not None and up.partner == partner and up.mission_type == mission_type:
                self.upload = None  # the partner cancelled
            else:
                self.ignored += 1  # the end of a download, or stray
            return []
        self.ignored += 1
        return []

    def poll(self, t_s: float) -> list[Out]:
        """Re-request a missing item, or give the upload up."""
        up = self.upload
        if up is None or t_s - up.requested_s < ITEM_TIMEOUT_S:
            return []
        if up.retries >= MAX_RETRIES:
            self.upload = None
            self.notices.append(f"{TYPE_NAMES[up.mission_type]} upload timed out")
            return [self._ack(up.partner, up.mission_type, m.MAV_MISSION_OPERATION_CANCELLED)]
        up.retries += 1
        up.requested_s = t_s
        return [self._request(up)]

    # --- helpers -----------------------------------------------------------------
    @staticmethod
    def _target(partner: Partner) -> tuple[int, int]:
        return partner[1], partner[2]

    def _ack(self, partner: Partner, mission_type: int, result: int, opaque_id: int = 0) -> Out:
        sysid, compid = self._target(partner)
        msg = ext.MAVLink_mission_ack_message(
            sysid, compid, int(result), mission_type, opaque_id=opaque_id
        )
        return Out(partner[0], msg)

    def _request(self, up: _Upload) -> Out:
        sysid, compid = self._target(up.partner)
        seq = len(up.items)
        return Out(
            up.partner[0],
            m.MAVLink_mission_request_int_message(sysid, compid, seq, up.mission_type),
        )

    def _busy(self, partner: Partner, mission_type: int) -> bool:
        up = self.upload
        return up is not None and (up.partner != partner or up.mission_type != mission_type)

    def _refuse_busy(self, partner: Partner, mission_type: int) -> list[Out]:
        self.notices.append("Mission upload busy: try again")
        return [self._ack(partner, mission_type, m.MAV_MISSION_DENIED)]

    # --- download (stateless reads) ----------------------------------------------
    def _count(self, partner: Partner, mission_type: int) -> list[Out]:
        if mission_type not in TYPES:
            return [self._ack(partner, mission_type, m.MAV_MISSION_INVALID)]
        sysid, compid = self._target(partner)
        n = len(self.plans[mission_type])
        msg = ext.MAVLink_mission_count_message(
            sysid, compid, n, mission_type, opaque_id=self.ids[mission_type]
        )
        return [Out(partner[0], msg)]

    def _item(self, partner: Partner, mission_type: int, seq: int) -> list[Out]:
        if mission_type not in TYPES:
            return [self._ack(partner, mission_type, m.MAV_MISSION_INVALID)]
        plan = self.plans[mission_type]
        if not 0 <= seq < len(plan):
            return [self._ack(partner, mission_type, m.MAV_MISSION_INVALID_SEQUENCE)]
        return [Out(partner[0], item_message(plan[seq], self._target(partner), self.current_seq))]

    # --- upload ------------------------------------------------------------------
    def _start(self, partner: Partner, mission_type: int, count: int, t_s: float) -> list[Out]:
        if mission_type not in TYPES:
            return [self._ack(partner, mission_type, m.MAV_MISSION_INVALID)]
        if self._busy(partner, mission_type):
            return self._refuse_busy(partner, mission_type)
        up = self.upload
        if up is not None and not up.items and up.count == count:
            up.requested_s, up.retries = t_s, 0
            return [self._request(up)]  # our first request was lost
        self._ended = None
        if count == 0:
            self.upload = None
            self._commit(mission_type, ())
            return [self._ack(partner, mission_type, m.MAV_MISSION_ACCEPTED)]
        if count > CAPACITY[mission_type]:
            self.upload = None
            return [self._ack(partner, mission_type, m.MAV_MISSION_NO_SPACE)]
        self.upload = _Upload(partner, mission_type, count, [], t_s, 0)
        return [self._request(self.upload)]

    def _receive(self, partner: Partner, item: Item, t_s: float) -> list[Out]:
        up = self.upload
        if up is None or up.partner != partner:
            ended = self._ended
            if (
                up is None
                and ended is not None
                and ended.partner == partner
                and ended.mission_type == item.mission_type
                and ended.last_seq == item.seq
            ):
                return [self._ack(partner, ended.mission_type, ended.result, ended.opaque_id)]
            self.ignored += 1
            return []
        if item.seq != len(up.items) or item.mission_type != up.mission_type:
            up.requested_s = t_s
            return [self._request(up)]  # out of sequence: dropped, the expected one again
        code = check_item(item, up.mission_type, up.count)
        if code == 0:
            up.items.append(item)
            if len(up.items) < up.count:
                up.requested_s, up.retries = t_s, 0
                return [self._request(up)]
            code, _ = check_plan(up.items)
            why = None
            if code == 0 and up.mission_type == FENCE:
                why = self.fence_refusal(tuple(up.items))
            if why is not None:
                code = int(m.MAV_MISSION_ERROR)
                self.notices.append(f"Fence refused: {why}")
        self.upload = None
        opaque = 0
        if code == 0:
            self._commit(up.mission_type, tuple(up.items))
            opaque = self.ids[up.mission_type]
        elif code != m.MAV_MISSION_ERROR:
            self.notices.append(f"{TYPE_NAMES[up.mission_type]} item {item.seq} refused")
        self._ended = _Ended(partner, up.mission_type, item.seq, code, opaque)
        return [self._ack(partner, up.mission_type, code, opaque)]

    # --- clear ---------------------------------------------------------------------
    def _clear(self, partner: Partner, mission_type: int) -> list[Out]:
        types = TYPES if mission_type == m.MAV_MISSION_TYPE_ALL else (mission_type,)
        if not all(t in TYPES for t in types):
            return [self._ack(partner, mission_type, m.MAV_MISSION_INVALID)]
        if any(self._busy(partner, t) for t in types):
            return self._refuse_busy(partner, mission_type)
        if self.upload is not None:
            self.upload = None  # the partner's own upload of that type: cancelled by the clear
        self._ended = None
        for t in types:
            self._commit(t, ())
        return [self._ack(partner, mission_type, m.MAV_MISSION_ACCEPTED)]

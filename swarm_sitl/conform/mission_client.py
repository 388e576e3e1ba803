"""The mission protocol, client side (download, upload, clear of the mission,
fence and rally plans), with QGroundControl's PlanManager timeouts: 1.5 s for
an answer, up to 5 retries.

Items are `Item` tuples of MISSION_ITEM_INT's fields; `tries` counts the
requests that had to be sent again (0: everything on the first try)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from swarm_sitl.conform.client import CheckError, Client, m

ACK_TIMEOUT_S = 1.5
MAX_RETRIES = 5
TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally"}


class Item(NamedTuple):
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    def same(self, other: Item) -> bool:
        """Equal, NaN equal to NaN (floats travel as float32)."""
        for a, b in zip(self, other, strict=True):
            if isinstance(a, float) and math.isnan(a):
                if not (isinstance(b, float) and math.isnan(b)):
                    return False
            elif a != b and not (isinstance(a, float) and abs(a - b) <= 1e-6 * max(1, abs(a))):
                return False
        return True


def item_of(msg: Any) -> Item:
    return Item(
        msg.frame,
        msg.command,
        0,
        msg.autocontinue,
        msg.param1,
        msg.param2,
        msg.param3,
        msg.param4,
        int(msg.x),
        int(msg.y),
        msg.z,
    )


@dataclass
class Transfer:
    """How one transfer went."""

    mission_type: int
    items: list[Item] = field(default_factory=list)
    tries: int = 0
    result: int | None = None
    """The vehicle's MISSION_ACK type (uploads and clears)."""
    requests: list[str] = field(default_factory=list)
    """What the vehicle asked for (uploads): REQUEST_INT / REQUEST of each seq."""


def _typed(mission_type: int) -> Any:
    return lambda msg: getattr(msg, "mission_type", 0) == mission_type


def _item_of_seq(seq: int, mission_type: int) -> Callable[[Any], bool]:
    def match(msg: Any) -> bool:
        return bool(msg.seq == seq and getattr(msg, "mission_type", 0) == mission_type)

    return match


def request_count(c: Client, mission_type: int, t: Transfer) -> int | None:
    """MISSION_REQUEST_LIST until a MISSION_COUNT of the type (None: none came)."""
    for attempt in range(MAX_RETRIES + 1):
        t.tries += attempt > 0
        c.send(m.MAVLink_mission_request_list_message(*c.target, mission_type))
        cnt = c.recv({"MISSION_COUNT"}, ACK_TIMEOUT_S, _typed(mission_type))
        if cnt is not None:
            return int(cnt.count)
    return None


def download(c: Client, mission_type: int) -> Transfer:
    """The vehicle's plan of one type. CheckError naming the step that failed."""
    name = TYPE_NAMES[mission_type]
    t = Transfer(mission_type)
    c.drain()
    count = request_count(c, mission_type, t)
    if count is None:
        raise CheckError(f"no MISSION_COUNT ({name}) after {MAX_RETRIES + 1} MISSION_REQUEST_LIST")
    for seq in range(count):
        for attempt in range(MAX_RETRIES + 1):
            t.tries += attempt > 0
            c.send(m.MAVLink_mission_request_int_message(*c.target, seq, mission_type))
            it = c.recv(
                {"MISSION_ITEM_INT"},
                ACK_TIMEOUT_S,
                _item_of_seq(seq, mission_type),
            )
            if it is not None:
                t.items.append(item_of(it))
                break
        else:
            raise CheckError(f"no MISSION_ITEM_INT {seq} of {count} ({name})")
    c.send(m.MAVLink_mission_ack_message(*c.target, m.MAV_MISSION_ACCEPTED, mission_type))
    return t


def _item_msg(c: Client, seq: int, it: Item, mission_type: int) -> Any:
    return m.MAVLink_mission_item_int_message(
        *c.target,
        seq,
        it.frame,
        it.command,
        1 if seq == 0 else 0,
        it.autocontinue,
        it.param1,
        it.param2,
        it.param3,
        it.param4,
        it.x,
        it.y,
        it.z,
        mission_type,
    )


def upload(c: Client, mission_type: int, items: list[Item]) -> Transfer:
    """Write a plan: MISSION_COUNT, each item the vehicle asks for, its MISSION_ACK.
    Returns the transfer with the ACK's type in `result`; CheckError if the
    vehicle stops answering."""
    name = TYPE_NAMES[mission_type]
    t = Transfer(mission_type, list(items))
    c.drain()
    kinds = {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}
    asked = False
    silent = 0
    c.send(m.MAVLink_mission_count_message(*c.target, len(items), mission_type))
    while True:
        msg = c.recv(kinds, ACK_TIMEOUT_S, _typed(mission_type))
        if msg is None:
            silent += 1
            t.tries += 1
            if silent > MAX_RETRIES:
                raise CheckError(
                    f"upload ({name}): the vehicle went silent ({len(t.requests)} requests so far)"
                )
            if not asked:
                c.send(m.MAVLink_mission_count_message(*c.target, len(items), mission_type))
            continue
        silent = 0
        if msg.get_type() == "MISSION_ACK":
            t.result = int(msg.type)
            return t
        asked = True
        seq = int(msg.seq)
        t.requests.append(f"{msg.get_type().removeprefix('MISSION_')} {seq}")
        if not 0 <= seq < len(items):
            raise CheckError(f"upload ({name}): the vehicle asked for item {seq} of {len(items)}")
        c.send(_item_msg(c, seq, items[seq], mission_type))


def clear(c: Client, mission_type: int) -> int | None:
    """MISSION_CLEAR_ALL: the MISSION_ACK's type (None: no answer)."""
    c.drain()
    for _ in range(MAX_RETRIES + 1):
        c.send(m.MAVLink_mission_clear_all_message(*c.target, mission_type))
        ack = c.recv({"MISSION_ACK"}, ACK_TIMEOUT_S, _typed(mission_type))
        if ack is not None:
            return int(ack.type)
    return None


def restore(c: Client, mission_type: int, items: list[Item]) -> str:
    """Put back the plan the vehicle had; '' or what went wrong."""
    try:
        res = upload(c, mission_type, items).result if items else clear(c, mission_type)
    except CheckError as exc:
        return f"; restoring the vehicle's {TYPE_NAMES[mission_type]} failed: {exc}"
    if res != m.MAV_MISSION_ACCEPTED:
        return f"; restoring the vehicle's {TYPE_NAMES[mission_type]} answered {res}"
    return ""

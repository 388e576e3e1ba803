"""Mission items as the vehicle stores them, and their checks (pure).

An `Item` holds the fields of a MISSION_ITEM_INT (x, y in degE7 for global frames);
a plan is a tuple of items of one mission type. `check_item` gives the MAV_MISSION_RESULT
for one received item (0: accepted), `check_plan` the structure of a whole plan (fence
polygons whose vertices come in groups of their count, DO_JUMP targets inside the plan),
`plan_id` the opaque id of a plan: a CRC32 of its items (PX4's scheme), 0 when empty, so
equal content has an equal id and changed content (almost surely) a new one.

Commands accepted per type (what the vehicle flies, vehicle_sim.autopilot.mission):
mission NAV_WAYPOINT, LOITER_UNLIM, LOITER_TIME, RETURN_TO_LAUNCH, LAND, TAKEOFF,
NAV_DELAY, DO_JUMP, DO_CHANGE_SPEED; fence the return point, polygon vertices and circles
(inclusion and exclusion); rally NAV_RALLY_POINT. Frames: GLOBAL(_INT) (altitude AMSL) and
GLOBAL_RELATIVE_ALT(_INT) (above home) for items with a position, MISSION for the others
(DO items, NAV_DELAY, RETURN_TO_LAUNCH; a position frame is accepted there too).
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Sequence
from typing import Any, NamedTuple

from protocol.mavlink import mavlink2

m = mavlink2

MISSION, FENCE, RALLY = (
    m.MAV_MISSION_TYPE_MISSION,
    m.MAV_MISSION_TYPE_FENCE,
    m.MAV_MISSION_TYPE_RALLY,
)
TYPES = (MISSION, FENCE, RALLY)
TYPE_NAMES = {MISSION: "Mission", FENCE: "Fence", RALLY: "Rally"}
CAPACITY = {MISSION: 500, FENCE: 256, RALLY: 32}
"""Most items a plan of each type may hold (a larger COUNT: MAV_MISSION_NO_SPACE)."""

POSITION_FRAMES = frozenset(
    {
        m.MAV_FRAME_GLOBAL,
        m.MAV_FRAME_GLOBAL_INT,
        m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
AMSL_FRAMES = frozenset({m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT})
ALT_MIN_M, ALT_MAX_M = -1000.0, 10000.0
"""Altitudes an item may carry (AMSL or above home)."""
SPEED_MAX_MPS = 20.0

NAV_WITH_POSITION = frozenset(
    {
        m.MAV_CMD_NAV_WAYPOINT,
        m.MAV_CMD_NAV_LOITER_UNLIM,
        m.MAV_CMD_NAV_LOITER_TIME,
        m.MAV_CMD_NAV_LAND,
        m.MAV_CMD_NAV_TAKEOFF,
    }
)
NO_POSITION = frozenset(
    {
        m.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        m.MAV_CMD_NAV_DELAY,
        m.MAV_CMD_DO_JUMP,
        m.MAV_CMD_DO_CHANGE_SPEED,
    }
)
POLYGONS = frozenset(
    {m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
)
CIRCLES = frozenset({m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION})
COMMANDS = {
    MISSION: NAV_WITH_POSITION | NO_POSITION,
    FENCE: POLYGONS | CIRCLES | {m.MAV_CMD_NAV_FENCE_RETURN_POINT},
    RALLY: frozenset({m.MAV_CMD_NAV_RALLY_POINT}),
}
# lat/lon may be 0 ("here") on these
_POSITION_OPTIONAL = frozenset({m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND})


class Item(NamedTuple):
    """The fields of one MISSION_ITEM_INT."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    """Latitude [degE7] in the global frames."""
    y: int
    """Longitude [degE7]."""
    z: float
    """Altitude [m]: AMSL or above home, by frame."""
    mission_type: int


def item_from_message(msg: Any) -> Item:
    """MISSION_ITEM_INT, or the deprecated MISSION_ITEM (float lat/lon in degrees)."""
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = int(msg.x), int(msg.y)
    else:
        x, y = _deg_e7(msg.x), _deg_e7(msg.y)
    return Item(
        int(msg.seq),
        int(msg.frame),
        int(msg.command),
        int(msg.current),
        int(msg.autocontinue),
        float(msg.param1),
        float(msg.param2),
        float(msg.param3),
        float(msg.param4),
        x,
        y,
        float(msg.z),
        int(getattr(msg, "mission_type", MISSION)),
    )


def _deg_e7(deg: float) -> int:
    """Degrees -> degE7, clamped into int32 (a bad value is then refused by range)."""
    if not math.isfinite(deg):
        return 2**31 - 1
    return max(-(2**31), min(2**31 - 1, round(deg * 1e7)))


def item_message(item: Item, target: tuple[int, int], current_seq: int) -> Any:
    """The MISSION_ITEM_INT of a stored item for a download."""
    return m.MAVLink_mission_item_int_message(
        target[0],
        target[1],
        item.seq,
        item.frame,
        item.command,
        int(item.seq == current_seq and item.mission_type == MISSION),
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


def _finite_or_nan(v: float) -> bool:
    return math.isfinite(v) or math.isnan(v)


def check_item(item: Item, mission_type: int, count: int) -> int:
    """MAV_MISSION_RESULT of one received item of a `count`-item plan (0: accepted)."""
    if item.mission_type != mission_type:
        return int(m.MAV_MISSION_INVALID)
    cmd = item.command
    if cmd not in COMMANDS[mission_type]:
        return int(m.MAV_MISSION_UNSUPPORTED)
    if not all(_finite_or_nan(p) for p in (item.param1, item.param2, item.param3, item.param4)):
        return int(m.MAV_MISSION_INVALID)  # infinities
    positional = cmd not in NO_POSITION
    if positional and item.frame not in POSITION_FRAMES:
        return int(m.MAV_MISSION_UNSUPPORTED_FRAME)
    if not positional and item.frame not in POSITION_FRAMES | {m.MAV_FRAME_MISSION}:
        return int(m.MAV_MISSION_UNSUPPORTED_FRAME)
    if positional:
        code = _check_position(item)
        if code:
            return code
    return _check_params(item, count)


def _check_position(item: Item) -> int:
    optional = item.command in _POSITION_OPTIONAL and item.x == 0 and item.y == 0
    if not optional:
        if not -900_000_000 <= item.x <= 900_000_000:
            return int(m.MAV_MISSION_INVALID_PARAM5_X)
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return int(m.MAV_MISSION_INVALID_PARAM6_Y)
    z_ok = math.isfinite(item.z) and ALT_MIN_M <= item.z <= ALT_MAX_M
    if not z_ok and not (item.command in _POSITION_OPTIONAL and math.isnan(item.z)):
        return int(m.MAV_MISSION_INVALID_PARAM7)
    return 0


def _nonneg_or_nan(v: float) -> bool:
    return math.isnan(v) or v >= 0.0


def _check_params(item: Item, count: int) -> int:
    cmd, p1, p2 = item.command, item.param1, item.param2
    bad1, bad2 = int(m.MAV_MISSION_INVALID_PARAM1), int(m.MAV_MISSION_INVALID_PARAM2)
    if cmd == m.MAV_CMD_NAV_WAYPOINT:
        if not _nonneg_or_nan(p1):
            return bad1  # hold time
        if not _nonneg_or_nan(p2):
            return bad2  # acceptance radius
    elif cmd in (m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_NAV_DELAY):
        if not (math.isfinite(p1) and p1 >= 0.0):
            return bad1
    elif cmd == m.MAV_CMD_DO_JUMP:
        if not (math.isfinite(p1) and p1 == int(p1) and 0 <= p1 < count):
            return bad1
        if not (math.isfinite(p2) and p2 == int(p2) and p2 >= -1):
            return bad2
    elif cmd == m.MAV_CMD_DO_CHANGE_SPEED:
        if not (math.isnan(p2) or p2 in (-1.0, -2.0) or 0.0 < p2 <= SPEED_MAX_MPS):
            return bad2
    elif cmd in POLYGONS:
        if not (math.isfinite(p1) and p1 == int(p1) and 3 <= p1 <= CAPACITY[FENCE]):
            return bad1
    elif cmd in CIRCLES and not (math.isfinite(p1) and p1 > 0.0):
        return bad1
    return 0


def check_plan(items: Sequence[Item]) -> tuple[int, int]:
    """(MAV_MISSION_RESULT, seq of the item at fault) of a whole plan's structure: fence
    polygon vertices in consecutive groups of their count with one command. (0, -1): good."""
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in POLYGONS:
            n = int(it.param1)
            group = items[i : i + n]
            if len(group) < n or any(g.command != it.command or int(g.param1) != n for g in group):
                bad = next(
                    (g.seq for g in group if g.command != it.command or int(g.param1) != n),
                    items[-1].seq,
                )
                return int(m.MAV_MISSION_INVALID_PARAM1), bad
            i += n
        else:
            i += 1
    return 0, -1


_PACK = struct.Struct("<HBHBBffffiifB")


def plan_id(items: Sequence[Item]) -> int:
    """Opaque id of a plan: CRC32 of its items, never 0 for a non-empty plan; 0 when empty."""
    if not items:
        return 0
    crc = 0
    for it in items:
        crc = zlib.crc32(
            _PACK.pack(
                it.seq,
                it.frame,
                it.command,
                0,  # `current` is a flag of the transfer, not content
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
                it.mission_type,
            ),
            crc,
        )
    return crc or 1

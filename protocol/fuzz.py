"""Hostile but well-formed MAVLink 2: frames of every message class of the
common dialect with valid CRCs, whose fields are drawn from hostile sets.

A structure-aware fuzzer: random bytes mostly die at the CRC check, so they
never reach a handler; these frames do. For every field, by its wire type:

- float / double: NaN, +-inf, +-1e38, +-FLT_MAX (+-1e308 for doubles), the
  smallest denormal, -0.0, and large random values;
- integers: the type's bounds, 0, and random values over the whole range;
- char arrays: random bytes without NUL (non-ASCII included), 1 byte to the
  field's length, or exactly its length (no terminator, as MAVLink allows);
- `target_system` / `target_component`: most often the vehicle under test (so
  the frames are not dropped as someone else's), else 0 (broadcast) or random;
- the sender: a client's own system id or spoofed ones (a vehicle's, the
  ground station's, random).

Orders are not attacks: a well-formed NAV_LAND or DO_REPOSITION addressed to a
vehicle is a command it must obey (signing is the defence against strangers'
orders), so commands that move a vehicle or change its mode or arming
(`ORDERS`) are never drawn as COMMAND_LONG / COMMAND_INT ids. Every other
frame must be refused or ignored, or answered without changing what the
vehicle flies. Seeded: the same seed gives the same frames.

Pure: builds bytes, sends nothing.
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Final

from protocol.mavlink import mavlink2 as m

FLT_MAX: Final = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
HOSTILE_FLOATS: Final = (
    math.nan,
    math.inf,
    -math.inf,
    1e38,
    -1e38,
    FLT_MAX,
    -FLT_MAX,
    1e-45,
    -0.0,
)
HOSTILE_DOUBLES: Final = (*HOSTILE_FLOATS, 1e308, -1e308, 5e-324)
INT_RANGES: Final = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}
ORDERS: Final = frozenset(
    {
        m.MAV_CMD_NAV_WAYPOINT,
        m.MAV_CMD_NAV_LOITER_UNLIM,
        m.MAV_CMD_NAV_LOITER_TURNS,
        m.MAV_CMD_NAV_LOITER_TIME,
        m.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        m.MAV_CMD_NAV_LAND,
        m.MAV_CMD_NAV_TAKEOFF,
        m.MAV_CMD_NAV_LAND_LOCAL,
        m.MAV_CMD_NAV_TAKEOFF_LOCAL,
        m.MAV_CMD_NAV_VTOL_TAKEOFF,
        m.MAV_CMD_NAV_VTOL_LAND,
        m.MAV_CMD_NAV_GUIDED_ENABLE,
        m.MAV_CMD_NAV_DELAY,
        m.MAV_CMD_DO_SET_MODE,
        m.MAV_CMD_DO_JUMP,
        m.MAV_CMD_DO_CHANGE_SPEED,
        m.MAV_CMD_DO_SET_HOME,
        m.MAV_CMD_DO_FLIGHTTERMINATION,
        m.MAV_CMD_DO_LAND_START,
        m.MAV_CMD_DO_GO_AROUND,
        m.MAV_CMD_DO_REPOSITION,
        m.MAV_CMD_DO_PAUSE_CONTINUE,
        m.MAV_CMD_DO_SET_MISSION_CURRENT,
        m.MAV_CMD_DO_ORBIT,
        m.MAV_CMD_DO_FENCE_ENABLE,
        m.MAV_CMD_MISSION_START,
        m.MAV_CMD_COMPONENT_ARM_DISARM,
        m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
        m.MAV_CMD_DO_MOTOR_TEST,
        m.MAV_CMD_NAV_RALLY_POINT,
        m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    }
)
"""Commands that are orders: obeyed when well-formed (see the module docstring)."""
ORDER_MESSAGES: Final = frozenset(
    {
        "SET_MODE",
        "MANUAL_CONTROL",
        "RC_CHANNELS_OVERRIDE",
        "SET_POSITION_TARGET_LOCAL_NED",
        "SET_POSITION_TARGET_GLOBAL_INT",
        "SET_ATTITUDE_TARGET",
        "SET_ACTUATOR_CONTROL_TARGET",
        "MISSION_SET_CURRENT",
        "SET_HOME_POSITION",
    }
)
"""Message kinds that are orders in some mode (offboard setpoints, sticks, ...):
drawn only with hostile (non-finite or absurd) values, see `_order_fields`."""

_COMMAND_IDS: Final = tuple(
    sorted(
        {v for k, v in vars(m).items() if k.startswith("MAV_CMD_") and isinstance(v, int)}
        - set(ORDERS)
    )
)


@dataclass(frozen=True)
class FieldSpec:
    name: str
    wire_type: str
    length: int
    """Array length (char arrays: string capacity); 0 for a scalar."""


def message_classes() -> list[type[Any]]:
    """Every message class of the dialect, in message-id order."""
    return [m.mavlink_map[k] for k in sorted(m.mavlink_map)]


def field_specs(cls: type[Any]) -> list[FieldSpec]:
    """The fields of a message class in constructor order, with wire types and
    array lengths (pymavlink keeps the lengths in wire order)."""
    specs = _SPECS.get(cls.msgname)
    if specs is None:
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        specs = _SPECS[cls.msgname] = [
            FieldSpec(name, wire_type, lengths[name])
            for name, wire_type in zip(cls.fieldnames, cls.fieldtypes, strict=True)
        ]
    return specs


_SPECS: dict[str, list[FieldSpec]] = {}


def _scalar(rng: random.Random, wire_type: str) -> Any:
    if wire_type in ("float", "double"):
        pool = HOSTILE_FLOATS if wire_type == "float" else HOSTILE_DOUBLES
        if rng.random() < 0.75:
            return rng.choice(pool)
        value = rng.uniform(-1.0, 1.0) * 10.0 ** rng.uniform(3, 38)
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    lo, hi = INT_RANGES[wire_type]
    pick = rng.random()
    if pick < 0.3:
        return lo
    if pick < 0.6:
        return hi
    if pick < 0.7:
        return 0
    return rng.randint(lo, hi)


def _text(rng: random.Random, length: int) -> bytes:
    size = length if rng.random() < 0.3 else rng.randint(1, max(1, length))
    return rng.randbytes(size).replace(b"\x00", b"\x01")


def hostile_value(rng: random.Random, spec: FieldSpec) -> Any:
    """One hostile value for a field (a list for arrays, bytes for char arrays)."""
    if spec.wire_type == "char":
        return _text(rng, max(1, spec.length))
    if spec.length:
        # long arrays (up to 250 entries) repeat a few draws: as hostile, far cheaper
        some = [_scalar(rng, spec.wire_type) for _ in range(min(spec.length, 4))]
        return [some[k % len(some)] for k in range(spec.length)]
    return _scalar(rng, spec.wire_type)


def hostile_message(
    rng: random.Random, cls: type[Any], target: tuple[int, int] = (1, 1)
) -> Any:
    """A message of class `cls` with hostile fields, addressed to `target`
    (system, component) most of the time."""
    values = {}
    for spec in field_specs(cls):
        if spec.name in ("target_system", "target_component") and not spec.length:
            pick = rng.random()
            own = target[0] if spec.name == "target_system" else target[1]
            values[spec.name] = own if pick < 0.7 else (0 if pick < 0.85 else rng.randint(0, 255))
        else:
            values[spec.name] = hostile_value(rng, spec)
    if cls.msgname in ("COMMAND_LONG", "COMMAND_INT"):
        values["command"] = rng.choice(_COMMAND_IDS)
    if cls.msgname in ORDER_MESSAGES:
        _order_fields(rng, cls, values)
    return cls(**values)


def _order_fields(rng: random.Random, cls: type[Any], values: dict[str, Any]) -> None:
    """An order message with every float field non-finite or absurd, so that
    it cannot be a valid order (integer fields stay hostile as drawn)."""
    for spec in field_specs(cls):
        if spec.wire_type in ("float", "double"):
            bad = (math.nan, math.inf, -math.inf)
            values[spec.name] = (
                [rng.choice(bad) for _ in range(spec.length)] if spec.length else rng.choice(bad)
            )
    if cls.msgname in _ELSEWHERE and "target_system" in values:
        # integer-coded orders (a mode number, an item index) cannot be made
        # invalid by their floats: they go to other systems, which ignore them
        values["target_system"] = rng.choice((2, 77, 200))
    if cls.msgname == "MANUAL_CONTROL":
        # sticks are integers: one axis out of -1000..1000 (INT16_MAX, "axis unused",
        # would be valid) makes the message one a vehicle must refuse
        axis = rng.choice(("x", "y", "z", "r"))
        values[axis] = rng.choice((-(2**15), -1001, 1001, 2**15 - 2, rng.randint(1001, 32766)))


_ELSEWHERE: Final = frozenset({"SET_MODE", "MISSION_SET_CURRENT", "SET_HOME_POSITION"})


def pack(msg: Any, sender: tuple[int, int]) -> bytes:
    """The MAVLink 2 frame of `msg` from system/component `sender` (valid CRC)."""
    mav = m.MAVLink(None, srcSystem=sender[0], srcComponent=sender[1])
    return bytes(msg.pack(mav))


@dataclass
class FrameFuzzer:
    """A seeded stream of hostile frames for one target vehicle.

    `senders`: the (system, component) pairs frames come from: a client's own
    and spoofed ones. `classes`: the message classes to draw from (every class
    of the dialect by default)."""

    seed: int
    target: tuple[int, int] = (1, 1)
    senders: Sequence[tuple[int, int]] = ((201, 190), (1, 1), (250, 190), (255, 0), (77, 1))
    classes: Sequence[type[Any]] | None = None

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed)
        self._classes = list(self.classes) if self.classes is not None else message_classes()
        self._mavs = {s: m.MAVLink(None, srcSystem=s[0], srcComponent=s[1]) for s in self.senders}
        self.kinds: dict[str, int] = {}
        """Frames made, by message kind."""

    def message(self) -> Any:
        cls = self.rng.choice(self._classes)
        return hostile_message(self.rng, cls, self.target)

    def frame(self) -> bytes:
        msg = self.message()
        sender = self.rng.choice(list(self._mavs))
        self.kinds[msg.msgname] = self.kinds.get(msg.msgname, 0) + 1
        return bytes(msg.pack(self._mavs[sender]))

    def frames(self, n: int) -> Iterator[bytes]:
        for _ in range(n):
            yield self.frame()

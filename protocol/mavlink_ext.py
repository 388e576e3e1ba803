"""MAVLink messages and fields newer than pymavlink 2.4.50's `common` dialect.

pymavlink 2.4.50 (the newest on PyPI) lacks PROTOCOL_VERSION (300), COMPONENT_METADATA
(397), AVAILABLE_MODES (435), CURRENT_MODE (436) and AVAILABLE_MODES_MONITOR (437), and
the extension fields MISSION_CURRENT.mission_id/fence_id/rally_points_id,
MISSION_COUNT.opaque_id, MISSION_ACK.opaque_id and TIMESYNC.target_system/component. The
field lists below are those of upstream common.xml (mavlink/mavlink, 2026); each class is
built by `message_class` the way pymavlink's generator builds its own: fields in wire order
(the base fields sorted by element size, stable; extensions after, as declared) and the CRC
extra by MAVLink's rule (x25 over the name and the base fields' types, names and array
lengths). Extensions never enter the CRC extra, so a peer with older definitions (MAVProxy's
pymavlink) reads the base fields and drops the rest, one with newer ones (MAVSDK, QGC) reads
them all.

`register()` puts the classes into common's `mavlink_map` (done once on import of
protocol.mavlink), so every parser of this project decodes them; the extended classes keep
the positional fields of pymavlink's and take the new ones as keyword arguments with 0
defaults. Pure: definitions only.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as _common
from pymavlink.generator.mavcrc import x25crc

_FORMATS: dict[str, tuple[str, int]] = {
    "uint8_t": ("B", 1),
    "int8_t": ("b", 1),
    "uint16_t": ("H", 2),
    "int16_t": ("h", 2),
    "uint32_t": ("I", 4),
    "int32_t": ("i", 4),
    "float": ("f", 4),
    "uint64_t": ("Q", 8),
    "int64_t": ("q", 8),
    "double": ("d", 8),
    "char": ("s", 1),
}


class Field(NamedTuple):
    name: str
    type: str
    """A MAVLink element type: uint8_t ... double, char."""
    array: int = 0
    """Array length (0: a scalar)."""


def wire_order(fields: Sequence[Field], base_count: int) -> list[int]:
    """Indices of `fields` in wire order: the first `base_count` (the base fields) sorted by
    element size, largest first, stable; the extensions after them as declared."""
    base = sorted(range(base_count), key=lambda i: -_FORMATS[fields[i].type][1])
    return base + list(range(base_count, len(fields)))


def crc_extra(name: str, fields: Sequence[Field], base_count: int) -> int:
    """MAVLink's CRC extra of a message definition (pymavlink's mavparse.message_checksum)."""
    crc = x25crc()
    crc.accumulate_str(name + " ")
    for i in wire_order(fields, base_count)[:base_count]:
        f = fields[i]
        crc.accumulate_str(f.type + " ")
        crc.accumulate_str(f.name + " ")
        if f.array:
            crc.accumulate([f.array])
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


def message_class(
    msgid: int, name: str, fields: Sequence[Field], base_count: int | None = None
) -> type[_common.MAVLink_message]:
    """A pymavlink message class for this definition (decoded by pymavlink's MAVLink.decode,
    packed by `pack`). Constructor: the fields in declaration order, extensions optional."""
    base_count = len(fields) if base_count is None else base_count
    order = wire_order(fields, base_count)
    position = {i: w for w, i in enumerate(order)}
    fmt = "<"
    lengths = []
    for i in order:
        f = fields[i]
        code = _FORMATS[f.type][0]
        if f.type == "char":
            fmt += f"{max(f.array, 1)}s"
            lengths.append(1)
        elif f.array:
            fmt += f"{f.array}{code}"
            lengths.append(f.array)
        else:
            fmt += code
            lengths.append(1)
    names = [f.name for f in fields]
    defaults = {f.name: _default(f) for f in fields[base_count:]}

    def init(self: Any, *args: Any, **kwargs: Any) -> None:
        _common.MAVLink_message.__init__(self, msgid, name)
        self._fieldnames = names
        self._instance_field = None
        self._instance_offset = -1
        values = dict(zip(names, args, strict=False))
        values.update(kwargs)
        for f in fields:
            if f.name not in values and f.name not in defaults:
                raise TypeError(f"{name}: field {f.name!r} missing")
            value = values.get(f.name, defaults.get(f.name))
            if f.type == "char" and isinstance(value, str):
                value = value.encode("ascii")
            setattr(self, f.name, value)

    def pack(self: Any, mav: Any, force_mavlink1: bool = False) -> bytes:
        flat: list[Any] = []
        for i in order:
            f = fields[i]
            value = getattr(self, f.name)
            if f.array and f.type != "char":
                items = list(value)[: f.array]
                flat.extend(items + [0] * (f.array - len(items)))
            else:
                flat.append(value)
        return self._pack(mav, self.crc_extra, self.unpacker.pack(*flat), force_mavlink1)

    attrs = {
        "id": msgid,
        "msgname": name,
        "fieldnames": names,
        "ordered_fieldnames": [fields[i].name for i in order],
        "fieldtypes": [f.type for f in fields],
        "fielddisplays_by_name": {},
        "fieldenums_by_name": {},
        "fieldunits_by_name": {},
        "native_format": bytearray(fmt.encode()),
        "orders": [position[i] for i in range(len(fields))],
        "lengths": lengths,
        "array_lengths": [fields[i].array for i in order],
        "crc_extra": crc_extra(name, fields, base_count),
        "unpacker": struct.Struct(fmt),
        "instance_field": None,
        "instance_offset": -1,
        "__init__": init,
        "pack": pack,
    }
    cls = type(f"MAVLink_{name.lower()}_message", (_common.MAVLink_message,), attrs)
    return cls


def _default(f: Field) -> Any:
    if f.type == "char":
        return b""
    if f.array:
        return [0] * f.array
    return 0


_U8, _U16, _U32, _I64 = "uint8_t", "uint16_t", "uint32_t", "int64_t"

PROTOCOL_VERSION_ID = 300
COMPONENT_METADATA_ID = 397
AVAILABLE_MODES_ID = 435
CURRENT_MODE_ID = 436
AVAILABLE_MODES_MONITOR_ID = 437

MAVLink_protocol_version_message = message_class(
    PROTOCOL_VERSION_ID,
    "PROTOCOL_VERSION",
    [
        Field("version", _U16),
        Field("min_version", _U16),
        Field("max_version", _U16),
        Field("spec_version_hash", _U8, 8),
        Field("library_version_hash", _U8, 8),
    ],
)
MAVLink_component_metadata_message = message_class(
    COMPONENT_METADATA_ID,
    "COMPONENT_METADATA",
    [Field("time_boot_ms", _U32), Field("file_crc", _U32), Field("uri", "char", 100)],
)
MAVLink_available_modes_message = message_class(
    AVAILABLE_MODES_ID,
    "AVAILABLE_MODES",
    [
        Field("number_modes", _U8),
        Field("mode_index", _U8),
        Field("standard_mode", _U8),
        Field("custom_mode", _U32),
        Field("properties", _U32),
        Field("mode_name", "char", 35),
    ],
)
MAVLink_current_mode_message = message_class(
    CURRENT_MODE_ID,
    "CURRENT_MODE",
    [Field("standard_mode", _U8), Field("custom_mode", _U32), Field("intended_custom_mode", _U32)],
)
MAVLink_available_modes_monitor_message = message_class(
    AVAILABLE_MODES_MONITOR_ID, "AVAILABLE_MODES_MONITOR", [Field("seq", _U8)]
)
MAVLink_mission_current_message = message_class(
    _common.MAVLINK_MSG_ID_MISSION_CURRENT,
    "MISSION_CURRENT",
    [
        Field("seq", _U16),
        Field("total", _U16),
        Field("mission_state", _U8),
        Field("mission_mode", _U8),
        Field("mission_id", _U32),
        Field("fence_id", _U32),
        Field("rally_points_id", _U32),
    ],
    base_count=1,
)
MAVLink_mission_count_message = message_class(
    _common.MAVLINK_MSG_ID_MISSION_COUNT,
    "MISSION_COUNT",
    [
        Field("target_system", _U8),
        Field("target_component", _U8),
        Field("count", _U16),
        Field("mission_type", _U8),
        Field("opaque_id", _U32),
    ],
    base_count=3,
)
MAVLink_mission_ack_message = message_class(
    _common.MAVLINK_MSG_ID_MISSION_ACK,
    "MISSION_ACK",
    [
        Field("target_system", _U8),
        Field("target_component", _U8),
        Field("type", _U8),
        Field("mission_type", _U8),
        Field("opaque_id", _U32),
    ],
    base_count=3,
)
MAVLink_timesync_message = message_class(
    _common.MAVLINK_MSG_ID_TIMESYNC,
    "TIMESYNC",
    [
        Field("tc1", _I64),
        Field("ts1", _I64),
        Field("target_system", _U8),
        Field("target_component", _U8),
    ],
    base_count=2,
)

CLASSES: tuple[type[_common.MAVLink_message], ...] = (
    MAVLink_protocol_version_message,
    MAVLink_component_metadata_message,
    MAVLink_available_modes_message,
    MAVLink_current_mode_message,
    MAVLink_available_modes_monitor_message,
    MAVLink_mission_current_message,
    MAVLink_mission_count_message,
    MAVLink_mission_ack_message,
    MAVLink_timesync_message,
)

# MAV_STANDARD_MODE and MAV_MODE_PROPERTY (upstream common.xml; pymavlink 2.4.50's
# MAV_STANDARD_MODE has the same values, MAV_MODE_PROPERTY it lacks)
MAV_MODE_PROPERTY_ADVANCED = 1
MAV_MODE_PROPERTY_NOT_USER_SELECTABLE = 2
MAV_MODE_PROPERTY_AUTO_MODE = 4


def register() -> None:
    """Decode these messages with common's parsers (idempotent)."""
    for cls in CLASSES:
        _common.mavlink_map[cls.id] = cls

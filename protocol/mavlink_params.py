"""MAVLink parameters on the wire: bytewise encoding (PX4, QGC, MAVSDK; not
ArduPilot's C cast): an integer's little-endian bytes are carried in the 4
bytes of the float `param_value`. A Python float cannot hold every such bit
pattern: one that is a *signalling* NaN (int32 values -8388607..-4194305 and
2139095041..2143289343, and the uint32 values with those bits) is quieted (bit
22 set) by the float32 -> float64 -> float32 round trip inside pymavlink's pack
and unpack, which changes the integer (verified with pymavlink 2.4.50 on
x86-64). So: `param_encode` refuses such values, `param_value_message` and
`param_set_message` build messages that put the exact bytes on the wire, and
`param_value_bytes` reads the exact bytes back from a received message's
buffer. Pure; protocol.mavlink re-exports every name.
"""

from __future__ import annotations

import math
import struct
from typing import Final

from protocol.mavlink_dialect import mavlink2

PARAM_ID_MAX: Final = 16
ParamValue = int | float

_INT_FORMATS: Final[dict[int, str]] = {
    mavlink2.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink2.MAV_PARAM_TYPE_INT8: "<b",
    mavlink2.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink2.MAV_PARAM_TYPE_INT16: "<h",
    mavlink2.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink2.MAV_PARAM_TYPE_INT32: "<i",
}
PARAM_TYPES: Final = frozenset({*_INT_FORMATS, mavlink2.MAV_PARAM_TYPE_REAL32})


def param_id_str(name: str | bytes) -> str:
    """A validated parameter id: 1..16 printable ASCII characters.

    Bytes are read as they come off the wire: up to the first NUL (16 characters
    leave no room for one, which MAVLink allows).
    """
    if isinstance(name, bytes | bytearray):
        raw = bytes(name).split(b"\x00", 1)[0]
        try:
            name = raw.decode("ascii")
        except UnicodeDecodeError:
            raise ValueError(f"param id {raw!r} is not ASCII") from None
    if not isinstance(name, str):
        raise ValueError(f"param id must be str or bytes, got {type(name).__name__}")
    if not 1 <= len(name) <= PARAM_ID_MAX:
        raise ValueError(f"param id {name!r} must be 1..{PARAM_ID_MAX} characters")
    if not (name.isascii() and name.isprintable()):
        raise ValueError(f"param id {name!r} must be printable ASCII")
    return name


def _check_param_type(param_type: int) -> None:
    if param_type not in PARAM_TYPES:
        raise ValueError(
            f"param type {param_type!r} is not carried in a 4-byte param_value "
            "(INT8/16/32, UINT8/16/32, REAL32)"
        )


def param_bytes(value: ParamValue, param_type: int) -> bytes:
    """The exact 4 bytes of `param_value` for `value` (bytewise encoding).

    Integers go little-endian into the low bytes, the rest zero (as a zeroed
    mavlink_param_union_t leaves them); REAL32 is the float32. Raises ValueError
    for a value out of its type's range, a non-finite REAL32 or a bool.
    """
    _check_param_type(param_type)
    if isinstance(value, bool):
        raise ValueError("param value must be a number, not a bool")
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:  # REAL32
        if not isinstance(value, int | float):
            raise ValueError(f"REAL32 param value must be a number, got {type(value).__name__}")
        f = float(value)
        if not math.isfinite(f):
            raise ValueError(f"REAL32 param value {f!r} is not finite")
        try:
            return struct.pack("<f", f)
        except OverflowError:
            raise ValueError(f"REAL32 param value {f!r} is out of float32 range") from None
    if not isinstance(value, int):
        raise ValueError(f"integer param value must be an int, got {type(value).__name__}")
    try:
        packed = struct.pack(fmt, value)
    except struct.error:
        raise ValueError(
            f"param value {value} does not fit {fmt[1]!r} (type {param_type})"
        ) from None
    return packed.ljust(4, b"\x00")


def _survives_float(raw: bytes) -> bool:
    return struct.pack("<f", struct.unpack("<f", raw)[0]) == raw


def param_encode(value: ParamValue, param_type: int) -> float:
    """The float for `param_value` that carries `value` bytewise.

    Raises ValueError for the integers whose bytes form a signalling NaN: no Python
    float carries them through pymavlink; send those with `param_value_message` /
    `param_set_message`, which always put the exact bytes on the wire.
    """
    raw = param_bytes(value, param_type)
    if not _survives_float(raw):
        raise ValueError(
            f"param value {value} is a signalling-NaN bit pattern that a Python float "
            "cannot carry; use param_value_message/param_set_message"
        )
    return float(struct.unpack("<f", raw)[0])


def param_decode(value: float | bytes, param_type: int) -> ParamValue:
    """The value carried by `param_value`, given as its float or (exact) its 4 bytes.

    Integers are read from the low bytes of their width (padding ignored). REAL32
    is returned as a float, NaN included (the caller decides whether to accept it).
    For a received message pass `param_value_bytes(msg)`: `msg.param_value` has
    already lost signalling-NaN bit patterns.
    """
    _check_param_type(param_type)
    if isinstance(value, bytes | bytearray):
        raw = bytes(value)
        if len(raw) != 4:
            raise ValueError(f"param_value has {len(raw)} bytes, expected 4")
    else:
        try:
            raw = struct.pack("<f", value)
        except (OverflowError, struct.error):
            raise ValueError(f"param_value {value!r} is not a float32") from None
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        return float(struct.unpack("<f", raw)[0])
    size = struct.calcsize(fmt)
    return int(struct.unpack(fmt, raw[:size])[0])


_HEADER_LEN: Final = {0xFD: 10, 0xFE: 6}  # MAVLink 2 / MAVLink 1 magic -> header bytes


def param_value_bytes(msg: mavlink2.MAVLink_message) -> bytes:
    """The exact 4 bytes of `param_value` of a received PARAM_VALUE or PARAM_SET.

    Read from the frame pymavlink keeps (`get_msgbuf()`); param_value is the first
    payload field of both messages. A MAVLink 2 payload truncated by trailing-zero
    stripping is padded back with zeros. A message that was built, not received,
    has no frame: then its float is packed.
    """
    if msg.get_type() not in ("PARAM_VALUE", "PARAM_SET"):
        raise ValueError(f"{msg.get_type()} has no param_value")
    raw_value = getattr(msg, "param_value_raw", None)
    if isinstance(raw_value, bytes):
        return raw_value
    buf = msg.get_msgbuf()
    if buf:
        header = _HEADER_LEN.get(buf[0])
        if header is not None:
            payload_len = buf[1]
            payload = bytes(buf[header : header + payload_len])
            return payload[:4].ljust(4, b"\x00")
    return struct.pack("<f", msg.param_value)


def _id_bytes(param_id: str | bytes) -> bytes:
    return param_id_str(param_id).encode("ascii")


class _ExactParamValue(mavlink2.MAVLink_param_value_message):
    """PARAM_VALUE whose param_value is packed from `param_value_raw` bytes."""

    def __init__(
        self, raw: bytes, param_id: bytes, param_type: int, param_count: int, param_index: int
    ) -> None:
        super().__init__(
            param_id=param_id,
            param_value=struct.unpack("<f", raw)[0],
            param_type=param_type,
            param_count=param_count,
            param_index=param_index,
        )
        self.param_value_raw = raw

    def pack(self, mav: mavlink2.MAVLink, force_mavlink1: bool = False) -> bytes:
        rest = self.unpacker.pack(
            0.0, self.param_count, self.param_index, self._param_id_raw, self.param_type
        )[4:]
        return self._pack(mav, self.crc_extra, self.param_value_raw + rest, force_mavlink1)


class _ExactParamSet(mavlink2.MAVLink_param_set_message):
    """PARAM_SET whose param_value is packed from `param_value_raw` bytes."""

    def __init__(
        self,
        raw: bytes,
        target_system: int,
        target_component: int,
        param_id: bytes,
        param_type: int,
    ) -> None:
        super().__init__(
            target_system=target_system,
            target_component=target_component,
            param_id=param_id,
            param_value=struct.unpack("<f", raw)[0],
            param_type=param_type,
        )
        self.param_value_raw = raw

    def pack(self, mav: mavlink2.MAVLink, force_mavlink1: bool = False) -> bytes:
        rest = self.unpacker.pack(
            0.0, self.target_system, self.target_component, self._param_id_raw, self.param_type
        )[4:]
        return self._pack(mav, self.crc_extra, self.param_value_raw + rest, force_mavlink1)


# Both exact packers assume param_value is the first (float) wire field.
assert mavlink2.MAVLink_param_value_message.unpacker.format.startswith("<f")
assert mavlink2.MAVLink_param_set_message.unpacker.format.startswith("<f")


def param_value_message(
    param_id: str, value: ParamValue, param_type: int, param_count: int, param_index: int
) -> mavlink2.MAVLink_param_value_message:
    """A PARAM_VALUE that carries `value` bit-exact (send it with `mav.send(msg)`)."""
    raw = param_bytes(value, param_type)
    return _ExactParamValue(raw, _id_bytes(param_id), param_type, param_count, param_index)


def param_set_message(
    target_system: int, target_component: int, param_id: str, value: ParamValue, param_type: int
) -> mavlink2.MAVLink_param_set_message:
    """A PARAM_SET that carries `value` bit-exact (send it with `mav.send(msg)`)."""
    raw = param_bytes(value, param_type)
    return _ExactParamSet(raw, target_system, target_component, _id_bytes(param_id), param_type)

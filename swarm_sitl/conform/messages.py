"""The few messages the conformance client reads that pymavlink 2.4.50's
dialects lack (PROTOCOL_VERSION 300, COMPONENT_METADATA 397), read from the
frame of a message pymavlink could not decode (`UNKNOWN_<id>`), CRC checked
with the message's CRC extra; and the `all` dialect the client parses with
(it has AVAILABLE_MODES, CURRENT_MODE; common messages have the same CRC
extras in every dialect)."""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import all as mavall
from pymavlink.generator.mavcrc import x25crc

MSG_ID_PROTOCOL_VERSION = 300
MSG_ID_COMPONENT_INFORMATION = 395
MSG_ID_COMPONENT_METADATA = 397
MSG_ID_AVAILABLE_MODES = 435
MSG_ID_CURRENT_MODE = 436
CMD_REQUEST_PROTOCOL_VERSION = 519
CMD_DO_SET_STANDARD_MODE = 262
CRC_EXTRA = {MSG_ID_PROTOCOL_VERSION: 217, MSG_ID_COMPONENT_METADATA: 182}
_HEADER_V2 = 10


def new_parser(sysid: int, compid: int) -> Any:
    """A MAVLink 2 packer/parser of the `all` dialect that skips garbage."""
    p = mavall.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    p.robust_parsing = True
    return p


def msg_id(msg: Any) -> int:
    """The message id, from the frame's header for one pymavlink did not decode
    (its get_msgId() is -2 then)."""
    buf = msg.get_msgbuf()
    if buf and buf[0] == 0xFD and len(buf) >= _HEADER_V2:
        return int(buf[7] | buf[8] << 8 | buf[9] << 16)
    return int(msg.get_msgId())


def with_header(msg: Any) -> Any:
    """A message pymavlink did not decode gets the header fields of its frame
    (pymavlink leaves them 0: source system and component, sequence)."""
    buf = msg.get_msgbuf()
    if msg.get_msgId() == mavall.MAVLINK_MSG_ID_UNKNOWN and buf and len(buf) >= _HEADER_V2:
        if buf[0] == 0xFD:
            msg._header = mavall.MAVLink_header(
                msg_id(msg), buf[2], buf[3], buf[1], buf[4], buf[5], buf[6]
            )
        elif buf[0] == 0xFE:
            msg._header = mavall.MAVLink_header(buf[5], 0, 0, buf[1], buf[2], buf[3], buf[4])
    return msg


def _payload(msg: Any, want_id: int) -> bytes | None:
    """The payload (zero-extended) of an undecoded MAVLink 2 frame of `want_id`
    whose CRC is right, else None."""
    if msg_id(msg) != want_id:
        return None
    buf = bytes(msg.get_msgbuf())
    if not buf or buf[0] != 0xFD or len(buf) < _HEADER_V2 + 2:
        return None
    n = buf[1]
    signed = 13 if buf[2] & 0x01 else 0
    body = buf[1 : _HEADER_V2 + n]
    crc = x25crc(bytearray(body))
    crc.accumulate([CRC_EXTRA[want_id]])
    (got,) = struct.unpack("<H", buf[_HEADER_V2 + n : _HEADER_V2 + n + 2])
    if got != crc.crc or len(buf) != _HEADER_V2 + n + 2 + signed:
        return None
    return buf[_HEADER_V2 : _HEADER_V2 + n]


@dataclass(frozen=True)
class ProtocolVersion:
    version: int
    min_version: int
    max_version: int
    mavlink2_frame: bool


def protocol_version(msg: Any) -> ProtocolVersion | None:
    """PROTOCOL_VERSION from a decoded message or an undecoded frame (None: not one)."""
    v2 = bytes(msg.get_msgbuf()[:1]) == b"\xfd"
    if msg.get_type() == "PROTOCOL_VERSION":
        return ProtocolVersion(msg.version, msg.min_version, msg.max_version, v2)
    raw = _payload(msg, MSG_ID_PROTOCOL_VERSION)
    if raw is None:
        return None
    version, lo, hi = struct.unpack("<HHH", raw.ljust(22, b"\x00")[:6])
    return ProtocolVersion(version, lo, hi, v2)


def component_metadata_uri(msg: Any) -> str | None:
    """The uri of a COMPONENT_METADATA (decoded or undecoded), None: not one."""
    if msg.get_type() == "COMPONENT_METADATA":
        return str(msg.uri)
    raw = _payload(msg, MSG_ID_COMPONENT_METADATA)
    if raw is None:
        return None
    return raw.ljust(108, b"\x00")[8:108].split(b"\x00", 1)[0].decode("ascii", "replace")

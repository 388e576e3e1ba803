"""MAVLink 2 conventions: dialect, system/component ids, PX4 flight modes, parameters.

Dialect: `mavlink2` is pymavlink's MAVLink 2 `common` dialect. Everything our
vehicles and ground station exchange is in common (HEARTBEAT, COMMAND_LONG/ACK,
PARAM_*, SET_POSITION_TARGET_LOCAL_NED, EXTENDED_SYS_STATE, HOME_POSITION, ...) and
PX4, whose conventions we present, speaks common. ardupilotmega would add nothing
we use, but its ArduPilot-only enums invite the quirks we avoid. Messages of other
dialects parse as `UNKNOWN_<id>` messages, which handlers ignore; CRC extras of
common messages are the same in every dialect, so MAVProxy (ardupilotmega) and
MAVSDK read us fine.

Ids: a vehicle's MAVLink system id is its fleet vehicle id (`protocol.keys`), in
1..244 (`check_vehicle_sysid`), the autopilot component is 1. Our ground station is
system 250, component 190 (MAV_COMP_ID_MISSIONPLANNER, the usual GCS component).
250 because MAVSDK uses 245 and MAVProxy, QGroundControl, Mission Planner and
pymavlink's default use 255, so our station can share a network with any of them
without two systems claiming one id; and it lies above every vehicle id.

Flight modes: HEARTBEAT.autopilot = MAV_AUTOPILOT_PX4 and the PX4 custom-mode
layout `custom_mode = main << 16 | sub << 24` (both MAVSDK and pymavlink/MAVProxy
decode it for PX4; see shared/notes/mavlink-clients.md). `mode_name` gives the
names QGroundControl shows ("Hold", "Position", ...), `mavsdk_flight_mode` the
names of MAVSDK's FlightMode enum. Formation flight is presented as PX4 presents a
companion-provided ("external") mode: AUTO with sub mode EXTERNAL1 (11), named
"Formation" in AVAILABLE_MODES (`FORMATION_MODE`); MAVSDK's FlightMode has no member
for external modes (UNKNOWN). Mission (AUTO.MISSION) is the uploaded mission.
`STANDARD_MODES` maps our modes to MAV_STANDARD_MODE (as PX4 maps a multicopter's).

Messages newer than pymavlink 2.4.50's common (PROTOCOL_VERSION, AVAILABLE_MODES,
CURRENT_MODE, the opaque mission ids...) are protocol.mavlink_ext's, registered on import.

Parameters: bytewise encoding (PX4, QGC, MAVSDK; not ArduPilot's C cast): an
integer's little-endian bytes are carried in the 4 bytes of the float
`param_value`. A Python float cannot hold every such bit pattern: one that is a
*signalling* NaN (int32 values -8388607..-4194305 and 2139095041..2143289343, and
the uint32 values with those bits) is quieted (bit 22 set) by the float32 ->
float64 -> float32 round trip inside pymavlink's pack and unpack, which changes the
integer (verified with pymavlink 2.4.50 on x86-64). So: `param_encode` refuses such values, `param_value_message`
and `param_set_message` build messages that put the exact bytes on the wire, and
`param_value_bytes` reads the exact bytes back from a received message's buffer.

Pure: builds and parses values and messages; sends nothing.
"""

from __future__ import annotations

import enum
import math
import os
import struct
from typing import Final

os.environ.setdefault("MAVLINK20", "1")

# imported after MAVLINK20 is set, so mavutil (if imported later) agrees on MAVLink 2
from pymavlink.dialects.v20 import common as mavlink2

from protocol import mavlink_ext

mavlink_ext.register()  # newer messages and fields decode with every parser of the project

# ---------------------------------------------------------------- datagrams


def new_parser(sysid: int = 0, compid: int = 0) -> mavlink2.MAVLink:
    """A MAVLink 2 packer/parser that skips garbage instead of raising on it."""
    parser = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    parser.robust_parsing = True
    return parser


def parse_datagram(
    parser: mavlink2.MAVLink, data: bytes
) -> tuple[list[mavlink2.MAVLink_message], bool]:
    """The whole frames in one UDP datagram, and whether anything in it was bad.

    Over UDP a datagram carries whole frames (a sender may pack several in one,
    as PX4 and our vehicles do), so the parser starts each datagram empty: a
    garbage datagram whose bogus header announces a long frame must not swallow
    the valid frames of the next datagrams (it did, under fuzzing).

    A datagram that splits cleanly into frames (known start markers and flags,
    lengths that add up) has each frame decoded directly (CRC, signature and
    payload checks are pymavlink's `decode`); anything else goes through
    pymavlink's robust byte-wise parser. Both give the same messages; the
    direct path costs about half.
    """
    frames = _split_frames(data)
    if frames is not None:
        good = []
        bad = not frames
        for frame in frames:
            try:
                good.append(parser.decode(frame))
            except Exception:  # MAVError (CRC, signature, length) or worse on garbage
                bad = True
        return good, bad
    try:
        msgs = parser.parse_buffer(data) or []
        bad = False
    except Exception:  # pymavlink raises several types on garbage
        msgs, bad = [], True
    good = [msg for msg in msgs if msg.get_type() != "BAD_DATA"]
    bad = bad or len(good) != len(msgs) or not good or parser.buf_len() > 0
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False
    return good, bad


def _split_frames(data: bytes) -> list[bytearray] | None:
    """The datagram cut into frames by their headers, or None unless every byte
    belongs to a frame with a known start marker and incompatibility flags."""
    frames = []
    i, n = 0, len(data)
    while i < n:
        magic = data[i]
        if magic == mavlink2.PROTOCOL_MARKER_V2:
            if i + 3 > n:
                return None
            flags = data[i + 2]
            if flags & ~mavlink2.MAVLINK_IFLAG_SIGNED:
                return None
            size = data[i + 1] + mavlink2.HEADER_LEN_V2 + 2
            if flags:
                size += mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN
        elif magic == mavlink2.PROTOCOL_MARKER_V1:
            if i + 2 > n:
                return None
            size = data[i + 1] + mavlink2.HEADER_LEN_V1 + 2
        else:
            return None
        if i + size > n:
            return None
        frames.append(bytearray(data[i : i + size]))
        i += size
    return frames


# ---------------------------------------------------------------- ids

AUTOPILOT_COMPID: Final = 1  # MAV_COMP_ID_AUTOPILOT1: MAVSDK's first_autopilot() needs it
GCS_SYSID: Final = 250
GCS_COMPID: Final = 190  # MAV_COMP_ID_MISSIONPLANNER
MAVSDK_SYSID: Final = 245
MAVPROXY_SYSID: Final = 255  # also QGroundControl and pymavlink's default
RESERVED_SYSIDS: Final = frozenset({0, MAVSDK_SYSID, GCS_SYSID, MAVPROXY_SYSID})
VEHICLE_SYSID_MIN: Final = 1
VEHICLE_SYSID_MAX: Final = 244

VEHICLE_TYPE: Final = mavlink2.MAV_TYPE_QUADROTOR
AUTOPILOT_TYPE: Final = mavlink2.MAV_AUTOPILOT_PX4


# MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME (mavlink/mavlink#2001): newer than the
# common.xml inside pymavlink 2.4.50, so it is defined here; a client whose dialect
# lacks it sees the number 9.
MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME: Final = 9

GLOBAL_AMSL_FRAMES: Final = frozenset({mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT})
"""COMMAND_INT frames whose z is an altitude above mean sea level (x, y: degE7)."""
GLOBAL_RELATIVE_FRAMES: Final = frozenset(
    {mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)
"""COMMAND_INT frames whose z is a height above home (x, y: degE7)."""
INT32_MAX: Final = 2**31 - 1
"""COMMAND_INT x/y value meaning "not set" (keep the current position)."""


MAV_RESULT_IN_PROGRESS: Final = int(mavlink2.MAV_RESULT_IN_PROGRESS)


def check_vehicle_sysid(vid: int) -> int:
    """Return `vid` if it may be a vehicle's MAVLink system id, else raise ValueError.

    Allowed: 1..244. That is every id below all the reserved ones (0 broadcast, 245
    MAVSDK, 250 our GCS, 255 MAVProxy/QGC); the few free ids above 245 are left out
    so the rule is one interval, wider than any fleet the port plan can hold.
    """
    if isinstance(vid, bool) or not isinstance(vid, int):
        raise ValueError(f"system id must be an int, got {type(vid).__name__}")
    if not VEHICLE_SYSID_MIN <= vid <= VEHICLE_SYSID_MAX:
        why = " (reserved)" if vid in RESERVED_SYSIDS else ""
        raise ValueError(
            f"system id {vid}{why} is outside {VEHICLE_SYSID_MIN}..{VEHICLE_SYSID_MAX}"
        )
    return vid


def heartbeat_base_mode(armed: bool) -> int:
    """HEARTBEAT.base_mode: CUSTOM_MODE_ENABLED (so modes decode), plus SAFETY_ARMED."""
    mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        mode |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    return int(mode)


# ---------------------------------------------------------------- PX4 custom modes


class PX4MainMode(enum.IntEnum):
    """PX4 main modes (px4_custom_mode.h). ACRO is decoded but not offered."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class PX4AutoSubMode(enum.IntEnum):
    """PX4 sub modes of AUTO."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3  # "Hold"
    MISSION = 4
    RTL = 5
    LAND = 6
    EXTERNAL1 = 11
    """PX4's first external (companion-provided) mode: our formation flight."""


class PX4Mode(enum.Enum):
    """The flight modes our vehicles present, as (main, sub); sub 0 outside AUTO."""

    MANUAL = (PX4MainMode.MANUAL, 0)
    ALTCTL = (PX4MainMode.ALTCTL, 0)
    POSCTL = (PX4MainMode.POSCTL, 0)
    READY = (PX4MainMode.AUTO, PX4AutoSubMode.READY)
    TAKEOFF = (PX4MainMode.AUTO, PX4AutoSubMode.TAKEOFF)
    HOLD = (PX4MainMode.AUTO, PX4AutoSubMode.LOITER)
    MISSION = (PX4MainMode.AUTO, PX4AutoSubMode.MISSION)
    FORMATION = (PX4MainMode.AUTO, PX4AutoSubMode.EXTERNAL1)
    RTL = (PX4MainMode.AUTO, PX4AutoSubMode.RTL)
    LAND = (PX4MainMode.AUTO, PX4AutoSubMode.LAND)
    OFFBOARD = (PX4MainMode.OFFBOARD, 0)
    STABILIZED = (PX4MainMode.STABILIZED, 0)

    @property
    def main(self) -> int:
        return int(self.value[0])

    @property
    def sub(self) -> int:
        return int(self.value[1])

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of this mode."""
        return px4_custom_mode(self.main, self.sub)

    @property
    def display_name(self) -> str:
        """The name QGroundControl shows, e.g. "Hold"."""
        return mode_name(self.main, self.sub)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> PX4Mode | None:
        """The presented mode with these numbers (sub ignored outside AUTO), or None."""
        key = (main, sub if main == PX4MainMode.AUTO else 0)
        for mode in cls:
            if (mode.main, mode.sub) == key:
                return mode
        return None


# Names QGroundControl shows for PX4 (main, sub); sub is ignored outside AUTO, as
# MAVSDK and pymavlink ignore it.
_QGC_NAMES: Final[dict[tuple[int, int], str]] = {
    (PX4MainMode.MANUAL, 0): "Manual",
    (PX4MainMode.ALTCTL, 0): "Altitude",
    (PX4MainMode.POSCTL, 0): "Position",
    (PX4MainMode.AUTO, PX4AutoSubMode.READY): "Ready",
    (PX4MainMode.AUTO, PX4AutoSubMode.TAKEOFF): "Takeoff",
    (PX4MainMode.AUTO, PX4AutoSubMode.LOITER): "Hold",
    (PX4MainMode.AUTO, PX4AutoSubMode.MISSION): "Mission",
    (PX4MainMode.AUTO, PX4AutoSubMode.EXTERNAL1): "Formation",
    (PX4MainMode.AUTO, PX4AutoSubMode.RTL): "Return",
    (PX4MainMode.AUTO, PX4AutoSubMode.LAND): "Land",
    (PX4MainMode.ACRO, 0): "Acro",
    (PX4MainMode.OFFBOARD, 0): "Offboard",
    (PX4MainMode.STABILIZED, 0): "Stabilized",
}

# MAVSDK's FlightMode (core/flight_mode.cpp, to_flight_mode_from_px4_mode) as the
# Python telemetry enum spells it.
_MAVSDK_NAMES: Final[dict[tuple[int, int], str]] = {
    (PX4MainMode.MANUAL, 0): "MANUAL",
    (PX4MainMode.ALTCTL, 0): "ALTCTL",
    (PX4MainMode.POSCTL, 0): "POSCTL",
    (PX4MainMode.AUTO, PX4AutoSubMode.READY): "READY",
    (PX4MainMode.AUTO, PX4AutoSubMode.TAKEOFF): "TAKEOFF",
    (PX4MainMode.AUTO, PX4AutoSubMode.LOITER): "HOLD",
    (PX4MainMode.AUTO, PX4AutoSubMode.MISSION): "MISSION",
    (PX4MainMode.AUTO, PX4AutoSubMode.RTL): "RETURN_TO_LAUNCH",
    (PX4MainMode.AUTO, PX4AutoSubMode.LAND): "LAND",
    (PX4MainMode.ACRO, 0): "ACRO",
    (PX4MainMode.OFFBOARD, 0): "OFFBOARD",
    (PX4MainMode.STABILIZED, 0): "STABILIZED",
}


FORMATION_MODE: Final = (int(PX4MainMode.AUTO), int(PX4AutoSubMode.EXTERNAL1))
"""(main, sub) of formation flight: DO_SET_MODE p2, p3 (the ground station's start)."""
MISSION_MODE: Final = (int(PX4MainMode.AUTO), int(PX4AutoSubMode.MISSION))

STANDARD_MODES: Final[dict[PX4Mode, int]] = {
    PX4Mode.POSCTL: mavlink2.MAV_STANDARD_MODE_POSITION_HOLD,
    PX4Mode.TAKEOFF: mavlink2.MAV_STANDARD_MODE_TAKEOFF,
    PX4Mode.LAND: mavlink2.MAV_STANDARD_MODE_LAND,
    PX4Mode.RTL: mavlink2.MAV_STANDARD_MODE_SAFE_RECOVERY,
    PX4Mode.MISSION: mavlink2.MAV_STANDARD_MODE_MISSION,
}
"""MAV_STANDARD_MODE of the presented modes that are standard ones (PX4, multicopter);
the others (Hold, Offboard, Formation) are NON_STANDARD and named in AVAILABLE_MODES."""


def _byte(what: str, x: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= 255:
        raise ValueError(f"{what} must be an int in 0..255, got {x!r}")
    return int(x)


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode for PX4 main/sub mode: `main << 16 | sub << 24`."""
    return _byte("main mode", main) << 16 | _byte("sub mode", sub) << 24


def decode_px4_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) from a uint32 custom_mode; the low 16 (reserved) bits are ignored."""
    if isinstance(custom_mode, bool) or not isinstance(custom_mode, int):
        raise ValueError(f"custom_mode must be an int, got {type(custom_mode).__name__}")
    if not 0 <= custom_mode <= 0xFFFFFFFF:
        raise ValueError(f"custom_mode {custom_mode} is not a uint32")
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def _key(main: int, sub: int) -> tuple[int, int]:
    return (main, sub if main == PX4MainMode.AUTO else 0)


def mode_name(main: int, sub: int = 0) -> str:
    """The name QGroundControl shows for a PX4 mode ("Hold", "Position", "Offboard",
    "Takeoff", "Land", "Return", "Mission", ...); "Unknown" for any other pair."""
    return _QGC_NAMES.get(_key(main, sub), "Unknown")


def mavsdk_flight_mode(main: int, sub: int = 0) -> str:
    """The member name of MAVSDK's telemetry FlightMode for a PX4 mode ("HOLD",
    "POSCTL", "RETURN_TO_LAUNCH", ...); "UNKNOWN" for any other pair."""
    return _MAVSDK_NAMES.get(_key(main, sub), "UNKNOWN")


def px4_mode_from_do_set_mode(param1: float, param2: float, param3: float) -> PX4Mode | None:
    """The presented mode a MAV_CMD_DO_SET_MODE (176) asks for, or None.

    param1 is a base mode that must have CUSTOM_MODE_ENABLED (MAVSDK sends 129,
    MAVProxy what the user typed); param2 the PX4 main mode, param3 the sub mode
    (NaN, "unset" in MAVLink, counts as 0). None: not a custom-mode request, not
    whole numbers, or not a mode we present (answer MAV_RESULT_DENIED/UNSUPPORTED).
    """
    if not (math.isfinite(param1) and math.isfinite(param2)):
        return None
    sub_f = 0.0 if math.isnan(param3) else param3
    if not math.isfinite(sub_f):
        return None
    if any(p != int(p) or not 0 <= p <= 255 for p in (param1, param2, sub_f)):
        return None
    if not int(param1) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return None
    return PX4Mode.from_main_sub(int(param2), int(sub_f))


# ---------------------------------------------------------------- parameters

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


__all__ = [
    "AUTOPILOT_COMPID",
    "AUTOPILOT_TYPE",
    "FORMATION_MODE",
    "GCS_COMPID",
    "GCS_SYSID",
    "GLOBAL_AMSL_FRAMES",
    "GLOBAL_RELATIVE_FRAMES",
    "INT32_MAX",
    "MAVPROXY_SYSID",
    "MAVSDK_SYSID",
    "MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME",
    "MAV_RESULT_IN_PROGRESS",
    "MISSION_MODE",
    "PARAM_ID_MAX",
    "PARAM_TYPES",
    "RESERVED_SYSIDS",
    "STANDARD_MODES",
    "VEHICLE_SYSID_MAX",
    "VEHICLE_SYSID_MIN",
    "VEHICLE_TYPE",
    "PX4AutoSubMode",
    "PX4MainMode",
    "PX4Mode",
    "check_vehicle_sysid",
    "decode_px4_custom_mode",
    "heartbeat_base_mode",
    "mavlink2",
    "mavsdk_flight_mode",
    "mode_name",
    "param_bytes",
    "param_decode",
    "param_encode",
    "param_id_str",
    "param_set_message",
    "param_value_bytes",
    "param_value_message",
    "px4_custom_mode",
    "px4_mode_from_do_set_mode",
]

"""MAVLink 2 conventions: dialect, system/component ids, datagrams; the one place
to import them from (PX4 flight modes live in protocol.px4_modes, the parameter
encoding in protocol.mavlink_params, and both are re-exported here).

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

Messages newer than pymavlink 2.4.50's common (PROTOCOL_VERSION, AVAILABLE_MODES,
CURRENT_MODE, the opaque mission ids...) are protocol.mavlink_ext's, registered on import.

Pure: builds and parses values and messages; sends nothing.
"""

from __future__ import annotations

from typing import Final

from protocol.mavlink_dialect import mavlink2
from protocol.mavlink_params import (
    PARAM_ID_MAX,
    PARAM_TYPES,
    ParamValue,
    param_bytes,
    param_decode,
    param_encode,
    param_id_str,
    param_set_message,
    param_value_bytes,
    param_value_message,
)
from protocol.px4_modes import (
    FORMATION_MODE,
    MISSION_MODE,
    STANDARD_MODES,
    PX4AutoSubMode,
    PX4MainMode,
    PX4Mode,
    decode_px4_custom_mode,
    mavsdk_flight_mode,
    mode_name,
    px4_custom_mode,
    px4_mode_from_do_set_mode,
)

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
    "ParamValue",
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

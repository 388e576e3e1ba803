"""What the ground station takes in from a vehicle's telemetry: each message
the station reads (the recorder, the browser view, the link state) is checked
here, field by field, before anything of it is stored.

`telemetry_fault(msg)` returns why a message must be dropped, or None. A
non-finite or absurd position, velocity, attitude, disturbance estimate or
battery figure never reaches the recorder, the view or the metrics; the hub
counts the drop (gcs.mav_hub). Messages the station does not read pass
(they are only logged to the tlog). Pure.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Final

from protocol.named_values import FORM_AVD_NAME, REPORT_NAMES, FormAvd

POSITION_LIMIT_M: Final = 1.0e4
"""A position farther than this from the fleet's origin is absurd here (a
formation flight spans tens of metres; the local frame is flat-earth)."""
SPEED_LIMIT_MPS: Final = 100.0
QUAT_NORM_TOLERANCE: Final = 0.01
"""|q| within 1 +- this (float32 on the wire keeps it within 1e-6)."""
RATE_LIMIT_RADPS: Final = 100.0
ESTIMATE_LIMIT_MPS2: Final = 1.0e3
REPORT_LIMIT: Final = 1.0e7
"""Latencies (ms), lags (ms) and CPU shares (%) above this are not measurements."""
AVOID_FLAGS_MAX: Final = sum(int(flag) for flag in FormAvd)  # every defined bit


def _finite(*values: float) -> bool:
    return all(isinstance(v, int | float) and math.isfinite(v) for v in values)


def _norm(*values: float) -> float:
    return math.sqrt(sum(v * v for v in values))


def _name(raw: Any) -> str | None:
    """A NAMED_VALUE / DEBUG_VECT name as text, or None if it is not printable ASCII."""
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    text = text.rstrip("\x00")
    return text if text and text.isascii() and text.isprintable() else None


def _local_position(msg: Any) -> str | None:
    pos = (msg.x, msg.y, msg.z)
    vel = (msg.vx, msg.vy, msg.vz)
    if not _finite(*pos, *vel):
        return "non-finite position or velocity"
    if _norm(*pos) > POSITION_LIMIT_M or _norm(*vel) > SPEED_LIMIT_MPS:
        return "position or velocity out of range"
    return None


def _attitude_quaternion(msg: Any) -> str | None:
    q = (msg.q1, msg.q2, msg.q3, msg.q4)
    rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if not _finite(*q, *rates):
        return "non-finite attitude"
    if abs(_norm(*q) - 1.0) > QUAT_NORM_TOLERANCE:
        return "quaternion not unit"
    if _norm(*rates) > RATE_LIMIT_RADPS:
        return "body rates out of range"
    return None


def _named_float(msg: Any) -> str | None:
    name = _name(msg.name)
    if name is None:
        return "name not printable ASCII"
    value = msg.value
    if math.isnan(value):
        return None  # "no figure yet" (a report before the mission)
    if not math.isfinite(value):
        return "infinite value"
    if name in REPORT_NAMES and not 0.0 <= value <= REPORT_LIMIT:
        return "report out of range"
    return None


def _named_int(msg: Any) -> str | None:
    name = _name(msg.name)
    if name is None:
        return "name not printable ASCII"
    if name == FORM_AVD_NAME and not 0 <= msg.value <= AVOID_FLAGS_MAX:
        return "avoidance flags out of range"
    return None


def _debug_vect(msg: Any) -> str | None:
    if _name(msg.name) is None:
        return "name not printable ASCII"
    if not _finite(msg.x, msg.y, msg.z):
        return "non-finite vector"
    if _norm(msg.x, msg.y, msg.z) > ESTIMATE_LIMIT_MPS2:
        return "vector out of range"
    return None


def _battery_remaining(msg: Any) -> str | None:
    if not -1 <= msg.battery_remaining <= 100:
        return "battery_remaining out of -1..100"
    return None


def _statustext(msg: Any) -> str | None:
    if not 0 <= msg.severity <= 7:
        return "severity out of 0..7"
    return None


CHECKS: Final[dict[str, Callable[[Any], str | None]]] = {
    "LOCAL_POSITION_NED": _local_position,
    "ATTITUDE_QUATERNION": _attitude_quaternion,
    "NAMED_VALUE_FLOAT": _named_float,
    "NAMED_VALUE_INT": _named_int,
    "DEBUG_VECT": _debug_vect,
    "SYS_STATUS": _battery_remaining,
    "BATTERY_STATUS": _battery_remaining,
    "STATUSTEXT": _statustext,
}
"""The checks of every message kind the station reads beyond HEARTBEAT and
COMMAND_ACK (whose integer fields need none)."""


def telemetry_fault(msg: Any) -> str | None:
    """Why `msg` must not be used, or None (also None for kinds not read)."""
    check = CHECKS.get(msg.get_type())
    return None if check is None else check(msg)


def printable(text: str, limit: int = 50) -> str:
    """A STATUSTEXT's text made safe for a log line or an error message."""
    return "".join(c if c.isprintable() else "?" for c in text[:limit])

"""Small MAVLink services a PX4 answers, vehicle side (pure: messages in, messages out):
PROTOCOL_VERSION, the standard modes protocol (AVAILABLE_MODES, CURRENT_MODE), PING,
TIMESYNC, and MISSION_CURRENT.

- PROTOCOL_VERSION (REQUEST_MESSAGE 300 or REQUEST_PROTOCOL_VERSION 519): version 200,
  min 100, max 200 (MAVLink 2; QGroundControl falls back to MAVLink 1, and skips fence and
  rally, without it); the hashes are not tracked (zeros).
- AVAILABLE_MODES (REQUEST_MESSAGE 435, p2 0: every mode, else that index from 1): every
  mode this vehicle flies, standard_mode per protocol.mavlink.STANDARD_MODES, the others
  NON_STANDARD with their name (Formation as PX4 presents an external mode).
- CURRENT_MODE: standard and custom mode now, and the last commanded one
  (`intended_custom_mode`; differs after a failsafe).
- PING: a request (target 0/0) is answered with the same time_usec and seq, addressed to
  its sender; a reply to us (target our ids) is not answered again.
- TIMESYNC: a request (tc1 0) is answered with tc1 = the vehicle's time [ns] (the
  time_boot_ms base of its telemetry) and ts1 copied, addressed to the sender.
- MISSION_CURRENT: seq, total (UINT16_MAX without a mission), mission_state (PAUSED when an
  active mission's vehicle left Mission mode), mission_mode (1 in Mission, 2 suspended) and
  the three plan ids.
"""

from __future__ import annotations

from typing import Any

from protocol import mavlink_ext as ext
from protocol.mavlink import STANDARD_MODES, PX4Mode, mavlink2, px4_custom_mode
from vehicle_sim.autopilot import mission
from vehicle_sim.autopilot.events import MODE_NAMES
from vehicle_sim.autopilot.mission_items import FENCE, MISSION, RALLY
from vehicle_sim.autopilot.modes import AutopilotState, Mode
from vehicle_sim.autopilot.telemetry import PX4_MODES

m = mavlink2

MAVLINK_VERSION = 200
MODES: tuple[Mode, ...] = (
    Mode.POSITION,
    Mode.HOLD,
    Mode.TAKEOFF,
    Mode.LAND,
    Mode.RTL,
    Mode.MISSION,
    Mode.OFFBOARD,
    Mode.FORMATION,
)
"""The modes AVAILABLE_MODES lists, in index order (1-based on the wire)."""
_AUTO = frozenset({Mode.HOLD, Mode.TAKEOFF, Mode.LAND, Mode.RTL, Mode.MISSION, Mode.FORMATION})


def custom_mode(mode: Mode) -> int:
    return px4_custom_mode(*PX4_MODES[mode])


def standard_mode(mode: Mode) -> int:
    px4 = PX4Mode.from_main_sub(*PX4_MODES[mode])
    return int(STANDARD_MODES.get(px4, m.MAV_STANDARD_MODE_NON_STANDARD)) if px4 else 0


MODES_BY_STANDARD = {standard_mode(md): md for md in MODES if standard_mode(md)}
"""DO_SET_STANDARD_MODE: our mode for each standard mode we fly."""


def protocol_version() -> Any:
    return ext.MAVLink_protocol_version_message(
        MAVLINK_VERSION, 100, MAVLINK_VERSION, [0] * 8, [0] * 8
    )


def available_modes(index: int) -> list[Any]:
    """AVAILABLE_MODES for mode `index` (1..n), or every mode for 0; [] out of range."""
    n = len(MODES)
    picks = range(1, n + 1) if index == 0 else ([index] if 1 <= index <= n else [])
    out = []
    for i in picks:
        mode = MODES[i - 1]
        std = standard_mode(mode)
        props = ext.MAV_MODE_PROPERTY_AUTO_MODE if mode in _AUTO else 0
        name = "" if std else MODE_NAMES[mode]
        out.append(ext.MAVLink_available_modes_message(n, i, std, custom_mode(mode), props, name))
    return out


def current_mode(ap: AutopilotState, intended: Mode) -> Any:
    return ext.MAVLink_current_mode_message(
        standard_mode(ap.mode), custom_mode(ap.mode), custom_mode(intended)
    )


def ping_reply(msg: Any, own: tuple[int, int]) -> Any | None:
    """The PING answering `msg`, or None when it is itself a reply (targeted at us)."""
    if (msg.target_system, msg.target_component) != (0, 0):
        return None
    return m.MAVLink_ping_message(
        msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
    )


def timesync_reply(msg: Any, now_ns: int) -> Any | None:
    """The TIMESYNC answering a request (tc1 == 0), or None for a reply."""
    if msg.tc1 != 0:
        return None
    return ext.MAVLink_timesync_message(
        now_ns, msg.ts1, msg.get_srcSystem(), msg.get_srcComponent()
    )


def mission_state(ap: AutopilotState) -> int:
    run = ap.mission
    if not ap.plan:
        return mission.NO_MISSION
    if run.state == mission.ACTIVE and ap.mode != Mode.MISSION:
        return mission.PAUSED
    return run.state


def mission_current(ap: AutopilotState, ids: dict[int, int]) -> Any:
    total = len(ap.plan) if ap.plan else 0xFFFF
    return ext.MAVLink_mission_current_message(
        ap.mission.seq if ap.plan else 0,
        total,
        mission_state(ap),
        1 if ap.mode == Mode.MISSION else 2,
        mission_id=ids.get(MISSION, 0),
        fence_id=ids.get(FENCE, 0),
        rally_points_id=ids.get(RALLY, 0),
    )


def mission_current_key(ap: AutopilotState, ids: dict[int, int]) -> tuple[int, ...]:
    """What a MISSION_CURRENT says: sent at once when it changes."""
    return (ap.mission.seq, len(ap.plan), mission_state(ap), ap.mode == Mode.MISSION, *ids.values())

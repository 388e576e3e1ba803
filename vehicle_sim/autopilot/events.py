"""What the vehicle tells its operators (STATUSTEXT), derived from its state (pure).

Events are found by comparing the autopilot state (and the landed flag, and
the battery level) before and after a tick or a command, so the flight core
never formats a string (a geofence breach and a loss of manual control are
counted in the state, vehicle_sim.autopilot.guards, and said once each): the
process shell calls `transition` only when one of the few compared fields
changed. Texts fit STATUSTEXT's 50 characters and use
the mode names QGroundControl shows ("Hold", "Return", ...).

Severities are MAVLink's MAV_SEVERITY values (the same numbers, kept here
without pymavlink): INFO for what an operator asked for or expects (arming,
modes, takeoff and landing detection), NOTICE for what the vehicle decided by
itself in the normal course (auto-disarm), WARNING for a failsafe or a
refused command, CRITICAL for a disarm in the air and a critical battery.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

from vehicle_sim.autopilot.geofence import reason_text
from vehicle_sim.autopilot.modes import AutopilotState, Mode

STATUSTEXT_MAX = 50


class Severity(enum.IntEnum):
    """MAV_SEVERITY."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class Event(NamedTuple):
    severity: Severity
    text: str


MODE_NAMES: dict[Mode, str] = {
    Mode.HOLD: "Hold",
    Mode.POSITION: "Position",
    Mode.TAKEOFF: "Takeoff",
    Mode.LAND: "Land",
    Mode.RTL: "Return",
    Mode.OFFBOARD: "Offboard",
    Mode.MISSION: "Mission",
    Mode.FORMATION: "Formation",
}
"""The QGroundControl name of the PX4 mode each of our modes is presented as."""


def changed(a: AutopilotState, b: AutopilotState, landed_a: bool, landed_b: bool) -> bool:
    """Cheap test, run every tick: could `transition` find anything?"""
    return (
        a.armed != b.armed
        or a.mode != b.mode
        or landed_a != landed_b
        or a.fence_watch.breaches != b.fence_watch.breaches
        or a.manual_losses != b.manual_losses
    )


FENCE_ACTION_NAMES = {1: "", 2: "Hold", 3: "Return", 5: "Land"}
"""What a geofence breach did (GF_ACTION taken; 1: warned only)."""


def failsafes(before: AutopilotState, after: AutopilotState) -> list[Event]:
    """A geofence breach (once per breach; nothing for GF_ACTION 0) and a loss of
    manual control, with the mode each switched to."""
    out: list[Event] = []
    w = after.fence_watch
    if w.breaches != before.fence_watch.breaches and w.action in FENCE_ACTION_NAMES:
        text = f"Geofence breached ({reason_text(w.breached)})"
        name = FENCE_ACTION_NAMES[w.action]
        severity = Severity.CRITICAL if name else Severity.WARNING
        out.append(Event(severity, f"{text}: {name}" if name else text))
    if after.manual_losses != before.manual_losses:
        out.append(Event(Severity.CRITICAL, f"Manual control lost: {MODE_NAMES[after.mode]}"))
    return out


def transition(
    before: AutopilotState,
    after: AutopilotState,
    landed_before: bool,
    landed_after: bool,
    by_command: bool,
) -> list[Event]:
    """The events between two autopilot states.

    `by_command`: the change came from a command (an operator's request), not
    from the autopilot's own logic in a tick (failsafes, auto-disarm, a mode
    finishing).
    """
    fs = failsafes(before, after)  # they name the mode they switched to
    out: list[Event] = list(fs)
    if landed_before and not landed_after:
        out.append(Event(Severity.INFO, "Takeoff detected"))
    if not landed_before and landed_after:
        out.append(Event(Severity.INFO, "Landing detected"))
    if not before.armed and after.armed:
        out.append(Event(Severity.INFO, "Armed by external command"))
    if before.armed and not after.armed:
        if not landed_after:
            out.append(Event(Severity.CRITICAL, "Disarmed in the air (forced)"))
        elif by_command:
            out.append(Event(Severity.INFO, "Disarmed by external command"))
        elif before.mode == Mode.LAND:
            out.append(Event(Severity.NOTICE, "Disarmed after landing"))
        else:
            out.append(Event(Severity.NOTICE, "Disarmed: no takeoff (COM_DISARM_PRFLT)"))
        return out  # a disarm also resets the mode: not a mode change to report
    if before.mode != after.mode and not fs:
        out.append(_mode_event(before, after, by_command))
    return out


def _mode_event(before: AutopilotState, after: AutopilotState, by_command: bool) -> Event:
    mode = after.mode
    if mode == Mode.TAKEOFF:
        height = after.target_enu_m[2] - after.home_enu_m[2]
        return Event(Severity.INFO, f"Takeoff to {height:.1f} m above home")
    if not by_command:
        if before.mode == Mode.OFFBOARD and mode == Mode.HOLD:
            return Event(Severity.WARNING, "Offboard setpoints lost: Hold")
        if before.mode == Mode.TAKEOFF and mode == Mode.HOLD:
            return Event(Severity.INFO, "Takeoff complete: Hold")
        if before.mode == Mode.RTL and mode == Mode.LAND:
            return Event(Severity.INFO, "Home reached: Land")
        if before.mode == Mode.MISSION and mode in (Mode.RTL, Mode.LAND):
            return Event(Severity.INFO, f"Mission complete: {MODE_NAMES[mode]}")
        if before.mode == Mode.MISSION and mode == Mode.HOLD:
            return Event(Severity.WARNING, "Mission cleared: Hold")
    return Event(Severity.INFO, f"Mode: {MODE_NAMES[mode]}")


def battery_event(level_before: str, level_after: str) -> Event | None:
    """A warning when the charge level (battery.charge_level) gets worse."""
    order = ("ok", "low", "critical", "empty")
    if order.index(level_after) <= order.index(level_before):
        return None
    if level_after == "low":
        return Event(Severity.WARNING, "Battery low")
    if level_after == "critical":
        return Event(Severity.CRITICAL, "Battery critical: land now")
    return Event(Severity.CRITICAL, "Battery empty")


def rejection(what: str, why: str, severity: Severity = Severity.WARNING) -> Event:
    """The reason a command was refused, e.g. ("Takeoff", "not armed")."""
    return Event(severity, f"{what} rejected: {why}"[:STATUSTEXT_MAX])

"""PX4 flight modes as our vehicles present them: HEARTBEAT.autopilot =
MAV_AUTOPILOT_PX4 and the PX4 custom-mode layout `custom_mode = main << 16 |
sub << 24` (both MAVSDK and pymavlink/MAVProxy decode it for PX4; see
shared/notes/mavlink-clients.md). `mode_name` gives the names QGroundControl
shows ("Hold", "Position", ...), `mavsdk_flight_mode` the names of MAVSDK's
FlightMode enum. Formation flight is presented as PX4 presents a
companion-provided ("external") mode: AUTO with sub mode EXTERNAL1 (11), named
"Formation" in AVAILABLE_MODES (`FORMATION_MODE`); MAVSDK's FlightMode has no
member for external modes (UNKNOWN). Mission (AUTO.MISSION) is the uploaded
mission. `STANDARD_MODES` maps our modes to MAV_STANDARD_MODE (as PX4 maps a
multicopter's). Pure; protocol.mavlink re-exports every name.
"""

from __future__ import annotations

import enum
import math
from typing import Final

from protocol.mavlink_dialect import mavlink2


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

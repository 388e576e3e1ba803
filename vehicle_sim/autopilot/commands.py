"""The MAVLink command protocol, vehicle side: COMMAND_LONG and COMMAND_INT
decoded, checked and applied to the autopilot, and SET_POSITION_TARGET_LOCAL_NED
decoded into offboard setpoints (pure: no sockets, time injected).

The process shell turns each received command into a `CommandIn`, calls
`execute` and sends exactly one COMMAND_ACK with the result, addressed to the
sender (target_system/component = the sender's ids), on the link the command
came in on. Interval changes and one-shot messages come back in the `Outcome`
for the shell to apply; so do the STATUSTEXT events of a refusal.

Commands (both COMMAND_LONG and COMMAND_INT; the same params 1-4; for
COMMAND_INT x, y are degE7 in the global frames and z is a float):

| command | what it does |
| --- | --- |
| COMPONENT_ARM_DISARM (400) | p1 1 arm / 0 disarm; p2 21196 forces (arm or disarm in the air) |
| NAV_TAKEOFF (22) | climb above home to p7 (AMSL, PX4's convention; COMMAND_INT: z in its frame), NaN: MIS_TAKEOFF_ALT |
| NAV_LAND (21) | land where the vehicle is (lat/lon ignored) |
| NAV_RETURN_TO_LAUNCH (20) | Return (climb to RTL_RETURN_ALT, fly home, land) |
| DO_SET_MODE (176) | p1 base mode with CUSTOM_MODE_ENABLED, p2 PX4 main mode, p3 sub mode |
| MISSION_START (300) | Mission mode: the uploaded mission (p1: first item, when a valid index) |
| DO_SET_MISSION_CURRENT (224) | p1 current item (-1: keep), p2 1 resets jump counters (and a completed mission) |
| DO_CHANGE_SPEED (178) | p1 0/1 horizontal speed, p2 m/s (-1 keep, -2 MPC_XY_CRUISE again) |
| DO_SET_STANDARD_MODE (262) | p1 MAV_STANDARD_MODE (FAILED for one we do not fly, devguide) |
| REQUEST_PROTOCOL_VERSION (519) | PROTOCOL_VERSION once |
| DO_REPOSITION (192) | Hold at x/y/z (lat, lon, alt; NaN or INT32_MAX: keep), p4 yaw deg (NaN: keep); DENIED outside the geofence (GF_ACTION 2, 3, 5) |
| SET_MESSAGE_INTERVAL (511) | p1 message id, p2 interval us (-1 off, 0 default, at most 60 s); HEARTBEAT stays at 1 Hz (DENIED) |
| REQUEST_MESSAGE (512) | p1 message id: sent once (AVAILABLE_MODES: p2 0 all, or an index) |
| REQUEST_AUTOPILOT_CAPABILITIES (520) | AUTOPILOT_VERSION once |
| GET_HOME_POSITION (410) | HOME_POSITION once |

Result codes (devguide meanings; where PX4 has a rule we follow it):
- ACCEPTED: valid and carried out ("will act", not "done"). A request for
  what is already so (arm when armed, the current mode, the same interval) is
  ACCEPTED and changes nothing: that is what makes repeats idempotent.
- DENIED: the request itself is invalid and retrying it cannot help: a NaN
  where a value is required (arm p1, DO_SET_MODE modes, a message id, an
  interval), a value out of range (arm p1 not 0/1, a takeoff height outside
  0.3..100 m, a mode number we do not fly, DO_SET_MODE without
  CUSTOM_MODE_ENABLED), arming or disarming in the air without force, and
  OFFBOARD without a fresh setpoint stream (PX4 denies it too).
- TEMPORARILY_REJECTED: valid but not now; waiting or another step first fixes
  it: takeoff, land, return, formation while disarmed; return or reposition on
  the ground; formation before the formation data arrived; mission (or
  DO_SET_MISSION_CURRENT) without an uploaded mission.
- UNSUPPORTED: a command we do not implement, and REQUEST_MESSAGE /
  SET_MESSAGE_INTERVAL for a message this vehicle cannot send.
- COMMAND_UNSUPPORTED_MAV_FRAME (9): COMMAND_INT takeoff (with an altitude) or
  DO_REPOSITION in a frame other than GLOBAL(_INT) or GLOBAL_RELATIVE_ALT(_INT).

Retries: a COMMAND_LONG with confirmation > 0 that repeats the sender's last
command of that id (same parameters, within RETRY_WINDOW_S) is answered with
the first result and not executed again (`RetryCache`).
MAVSDK retransmits with confirmation 0; those are executed again, which the
idempotent handlers make harmless.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

from protocol import frames
from protocol.mavlink import (
    GLOBAL_AMSL_FRAMES,
    GLOBAL_RELATIVE_FRAMES,
    INT32_MAX,
    MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME,
    mavlink2,
    px4_mode_from_do_set_mode,
)
from vehicle_sim.autopilot import geofence
from vehicle_sim.autopilot import mission as mission_mod
from vehicle_sim.autopilot import modes as ap_mod
from vehicle_sim.autopilot.events import MODE_NAMES, Event, rejection
from vehicle_sim.autopilot.modes import (
    AutopilotParams,
    AutopilotState,
    Mode,
    OffboardSetpoint,
    Result,
)
from vehicle_sim.autopilot.telemetry import MODES_BY_PX4
from vehicle_sim.core.dynamics import RigidBodyState

m = mavlink2

FORCE_MAGIC = 21196
"""COMPONENT_ARM_DISARM param2 that forces arming/disarming (PX4: kill in the air)."""
MAX_INTERVAL_US = 60e6
"""SET_MESSAGE_INTERVAL: longer intervals than a minute are refused (DENIED);
-1 disables a stream instead."""
RETRY_WINDOW_S = 3.0
"""How long a command's result is kept for its retries (MAVSDK gives up after ~2 s)."""

MAV_RESULTS: dict[Result, int] = {
    Result.ACCEPTED: m.MAV_RESULT_ACCEPTED,
    Result.DENIED: m.MAV_RESULT_DENIED,
    Result.TEMPORARILY_REJECTED: m.MAV_RESULT_TEMPORARILY_REJECTED,
    Result.UNSUPPORTED: m.MAV_RESULT_UNSUPPORTED,
}

_GLOBAL_FRAMES = GLOBAL_AMSL_FRAMES | GLOBAL_RELATIVE_FRAMES


class CommandIn(NamedTuple):
    """One received command, in the same shape whichever message carried it."""

    command: int
    params: tuple[float, float, float, float]
    x: float
    """param5: latitude [deg] (COMMAND_INT global frames: x / 1e7; NaN: not set)."""
    y: float
    """param6: longitude [deg]."""
    z: float
    """param7: altitude [m]: AMSL for COMMAND_LONG (PX4), else per `frame`."""
    frame: int | None
    """COMMAND_INT's MAV_FRAME; None for COMMAND_LONG."""
    confirmation: int = 0


def from_command_long(msg: Any) -> CommandIn:
    return CommandIn(
        msg.command,
        (msg.param1, msg.param2, msg.param3, msg.param4),
        msg.param5,
        msg.param6,
        msg.param7,
        None,
        msg.confirmation,
    )


def from_command_int(msg: Any) -> CommandIn:
    """x, y: degE7 -> deg in the global frames (INT32_MAX -> NaN, "keep");
    local frames give metres * 1e4 -> m (no command of ours uses them)."""
    scale = 1e-7 if msg.frame in _GLOBAL_FRAMES else 1e-4
    x = math.nan if msg.x == INT32_MAX else msg.x * scale
    y = math.nan if msg.y == INT32_MAX else msg.y * scale
    return CommandIn(
        msg.command,
        (msg.param1, msg.param2, msg.param3, msg.param4),
        x,
        y,
        msg.z,
        msg.frame,
        0,
    )


class VehicleView(NamedTuple):
    """What a command may read of the vehicle."""

    ap: AutopilotState
    body: RigidBodyState
    t_s: float
    ap_params: AutopilotParams
    formation_ready: bool
    origin: frames.Home
    """Geodetic origin of the local frame (the fleet's common home)."""
    message_ids: Mapping[int, str]
    """Messages this vehicle can send, by id (SET_MESSAGE_INTERVAL / REQUEST_MESSAGE)."""


class Outcome(NamedTuple):
    ap: AutopilotState
    result: int
    """MAV_RESULT."""
    events: tuple[Event, ...] = ()
    """Refusal reasons (STATUSTEXT); state-change events are derived by the shell."""
    interval: tuple[str, float] | None = None
    """(message name, interval_us as sent: -1 off, 0 default, > 0 period)."""
    send_once: str | None = None
    """A message name to send once, after the ACK."""
    modes_index: int = 0
    """AVAILABLE_MODES asked: 0 every mode, else that index (REQUEST_MESSAGE p2)."""


def _same(v: VehicleView, result: int, *events: Event) -> Outcome:
    return Outcome(v.ap, result, events)


def _from(v: VehicleView, ap: AutopilotState, r: Result, what: str, why: str) -> Outcome:
    """An autopilot result, with `why` as the reason if it was refused."""
    if r is Result.ACCEPTED:
        return Outcome(ap, MAV_RESULTS[r])
    return Outcome(ap, MAV_RESULTS[r], (rejection(what, why),))


def _is_int(x: float) -> bool:
    return math.isfinite(x) and x == int(x)


def _arm(c: CommandIn, v: VehicleView) -> Outcome:
    p1, p2 = c.params[0], c.params[1]
    if p1 not in (0.0, 1.0):  # NaN included
        return _same(v, m.MAV_RESULT_DENIED, rejection("Arming", "param1 must be 0 or 1"))
    arm_it = p1 == 1.0
    force = math.isfinite(p2) and abs(p2 - FORCE_MAGIC) < 0.5
    ap, r = ap_mod.arm(v.ap, v.body, arm_it, force)
    why = "not landed" if arm_it else "in the air (force needed)"
    return _from(v, ap, r, "Arming" if arm_it else "Disarming", why)


def _height_above_home(c: CommandIn, v: VehicleView) -> tuple[float | None, int | None]:
    """The takeoff height [m above home] asked by p7/z (None: MIS_TAKEOFF_ALT),
    or an error result for an unusable frame."""
    if not math.isfinite(c.z):
        return None, None
    home_amsl = frames.enu_to_geodetic(v.origin, v.ap.home_enu_m)[2]
    if c.frame is None or c.frame in GLOBAL_AMSL_FRAMES:
        return c.z - home_amsl, None
    if c.frame in GLOBAL_RELATIVE_FRAMES:
        return c.z, None
    return None, MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME


def _takeoff(c: CommandIn, v: VehicleView) -> Outcome:
    height, err = _height_above_home(c, v)
    if err is not None:
        return _same(v, err, rejection("Takeoff", f"frame {c.frame} not supported"))
    ap, r = ap_mod.takeoff(v.ap, v.body, v.ap_params, height)
    if r is Result.DENIED:
        h = v.ap_params.takeoff_alt_m if height is None else height
        why = f"height {h:.1f} m not in {ap_mod.TAKEOFF_MIN_M:g}..{ap_mod.TAKEOFF_MAX_M:g}"
        return _from(v, ap, r, "Takeoff", why)
    return _from(v, ap, r, "Takeoff", "not armed")


def _mode(v: VehicleView, mode: Mode) -> Outcome:
    ap, r = ap_mod.set_mode(
        v.ap, v.body, mode, v.t_s, v.ap_params, formation_ready=v.formation_ready
    )
    name = MODE_NAMES[mode]
    if mode == Mode.TAKEOFF:
        return _from(v, ap, r, "Takeoff", "not armed")
    if r is Result.DENIED and mode == Mode.OFFBOARD:
        why = "no setpoint stream"
    elif not v.ap.armed:
        why = "not armed"
    elif mode == Mode.FORMATION:
        why = "no formation data yet"
    elif mode == Mode.MISSION:
        why = "no mission uploaded"
    else:
        why = "on the ground"
    return _from(v, ap, r, name, why)


def _do_set_mode(c: CommandIn, v: VehicleView) -> Outcome:
    p1, p2, p3, _ = c.params
    px4 = px4_mode_from_do_set_mode(p1, p2, p3)
    mode = MODES_BY_PX4.get((px4.main, px4.sub)) if px4 is not None else None
    if mode is None:
        why = f"mode {p2:g}/{p3:g} not flown here"
        return _same(v, m.MAV_RESULT_DENIED, rejection("Mode change", why))
    return _mode(v, mode)


def _reposition(c: CommandIn, v: VehicleView) -> Outcome:
    if c.frame is not None and c.frame not in _GLOBAL_FRAMES:
        ev = rejection("Reposition", f"frame {c.frame} not supported")
        return _same(v, MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME, ev)
    here = v.ap.target_enu_m if v.ap.mode in (Mode.HOLD, Mode.POSITION) else v.body.pos_enu_m
    lat, lon, alt = frames.enu_to_geodetic(v.origin, here)
    lat = c.x if math.isfinite(c.x) else lat
    lon = c.y if math.isfinite(c.y) else lon
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return _same(v, m.MAV_RESULT_DENIED, rejection("Reposition", "lat/lon out of range"))
    if math.isfinite(c.z):
        home_amsl = frames.enu_to_geodetic(v.origin, v.ap.home_enu_m)[2]
        alt = c.z + home_amsl if c.frame in GLOBAL_RELATIVE_FRAMES else c.z
    target = frames.geodetic_to_enu(v.origin, lat, lon, alt)
    if target[2] < v.ap.home_enu_m[2] + ap_mod.TAKEOFF_MIN_M:
        return _same(v, m.MAV_RESULT_DENIED, rejection("Reposition", "below 0.3 m above home"))
    p = v.ap_params
    if p.fence_action > 1 and geofence.breach(
        v.ap.fence, target, v.ap.home_enu_m, p.fence_max_hor_m, p.fence_max_ver_m
    ):  # PX4 ignores such a reposition ("Reposition is outside geofence"); we say so
        return _same(v, m.MAV_RESULT_DENIED, rejection("Reposition", "outside the geofence"))
    yaw_deg = c.params[3]
    yaw = frames.heading_ned_to_yaw_enu(math.radians(yaw_deg)) if math.isfinite(yaw_deg) else None
    ap, r = ap_mod.reposition(v.ap, v.body, target, yaw)
    return _from(v, ap, r, "Reposition", "not flying")


def _message_name(c: CommandIn, v: VehicleView) -> str | int:
    """The message p1 names, or the result for a bad or unknown id."""
    p1 = c.params[0]
    if not _is_int(p1):
        return int(m.MAV_RESULT_DENIED)
    name = v.message_ids.get(int(p1))
    return int(m.MAV_RESULT_UNSUPPORTED) if name is None else name


def _set_interval(c: CommandIn, v: VehicleView) -> Outcome:
    name = _message_name(c, v)
    if isinstance(name, int):
        return _same(v, name)
    us = c.params[1]
    if not (math.isfinite(us) and us >= -1.0) or us > MAX_INTERVAL_US:
        return _same(v, m.MAV_RESULT_DENIED)
    if name == "HEARTBEAT" and us != 0.0:
        # a peer times a vehicle out after 3 s without one: the rate is not a peer's to change
        return _same(v, m.MAV_RESULT_DENIED, rejection("Interval", "HEARTBEAT stays at 1 Hz"))
    return Outcome(v.ap, m.MAV_RESULT_ACCEPTED, (), (name, us))


def _request(c: CommandIn, v: VehicleView) -> Outcome:
    name = _message_name(c, v)
    if isinstance(name, int):
        return _same(v, name)
    index = 0
    if name == "AVAILABLE_MODES":
        p2 = 0.0 if math.isnan(c.params[1]) else c.params[1]
        if not (_is_int(p2) and 0 <= p2 <= len(services_modes())):
            return _same(v, m.MAV_RESULT_DENIED)
        index = int(p2)
    return Outcome(v.ap, m.MAV_RESULT_ACCEPTED, send_once=name, modes_index=index)


def services_modes() -> tuple[Mode, ...]:
    from vehicle_sim.autopilot.services import MODES  # services imports this module's peers

    return MODES


def _mission_start(c: CommandIn, v: VehicleView) -> Outcome:
    first = c.params[0]
    ap = v.ap
    if v.ap.plan and _is_int(first) and 0 <= first < len(v.ap.plan) and first != ap.mission.seq:
        ap = ap._replace(mission=mission_mod.set_current(ap.plan, ap.mission, int(first), False))
    return _mode(v._replace(ap=ap), Mode.MISSION)


def _set_mission_current(c: CommandIn, v: VehicleView) -> Outcome:
    seq, reset = c.params[0], c.params[1]
    if not v.ap.plan:
        return _same(v, m.MAV_RESULT_TEMPORARILY_REJECTED, rejection("Set current", "no mission"))
    if not (_is_int(seq) and -1 <= seq < len(v.ap.plan)):
        return _same(
            v, m.MAV_RESULT_DENIED, rejection("Set current", f"item {seq:g} not in mission")
        )
    run = mission_mod.set_current(v.ap.plan, v.ap.mission, int(seq), reset == 1.0)
    return Outcome(v.ap._replace(mission=run), m.MAV_RESULT_ACCEPTED)


def _change_speed(c: CommandIn, v: VehicleView) -> Outcome:
    kind, speed = c.params[0], c.params[1]
    if kind not in (0.0, 1.0):
        return _same(v, m.MAV_RESULT_DENIED, rejection("Speed change", "only ground speed"))
    if speed == -1.0:
        return _same(v, m.MAV_RESULT_ACCEPTED)
    if speed == -2.0:
        return Outcome(ap_mod.set_speed(v.ap, None), m.MAV_RESULT_ACCEPTED)
    if not (math.isfinite(speed) and 0.1 <= speed <= v.ap_params.speed_max_mps):
        why = f"speed not in 0.1..{v.ap_params.speed_max_mps:g} m/s"
        return _same(v, m.MAV_RESULT_DENIED, rejection("Speed change", why))
    return Outcome(ap_mod.set_speed(v.ap, speed), m.MAV_RESULT_ACCEPTED)


def _standard_mode(c: CommandIn, v: VehicleView) -> Outcome:
    from vehicle_sim.autopilot.services import MODES_BY_STANDARD

    std = c.params[0]
    mode = MODES_BY_STANDARD.get(int(std)) if _is_int(std) else None
    if mode is None:
        return _same(v, m.MAV_RESULT_FAILED, rejection("Mode change", f"standard mode {std:g}"))
    return _mode(v, mode)


def _send(v: VehicleView, name: str) -> Outcome:
    return Outcome(v.ap, m.MAV_RESULT_ACCEPTED, send_once=name)


def execute(c: CommandIn, v: VehicleView) -> Outcome:
    """Apply one command; the result is the one final COMMAND_ACK's."""
    cmd = c.command
    if cmd == m.MAV_CMD_COMPONENT_ARM_DISARM:
        return _arm(c, v)
    if cmd == m.MAV_CMD_NAV_TAKEOFF:
        return _takeoff(c, v)
    if cmd == m.MAV_CMD_NAV_LAND:
        return _mode(v, Mode.LAND)
    if cmd == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return _mode(v, Mode.RTL)
    if cmd == m.MAV_CMD_MISSION_START:
        return _mission_start(c, v)
    if cmd == m.MAV_CMD_DO_SET_MISSION_CURRENT:
        return _set_mission_current(c, v)
    if cmd == m.MAV_CMD_DO_CHANGE_SPEED:
        return _change_speed(c, v)
    if cmd == m.MAV_CMD_DO_SET_STANDARD_MODE:
        return _standard_mode(c, v)
    if cmd == m.MAV_CMD_REQUEST_PROTOCOL_VERSION:
        return _send(v, "PROTOCOL_VERSION")
    if cmd == m.MAV_CMD_DO_SET_MODE:
        return _do_set_mode(c, v)
    if cmd == m.MAV_CMD_DO_REPOSITION:
        return _reposition(c, v)
    if cmd == m.MAV_CMD_SET_MESSAGE_INTERVAL:
        return _set_interval(c, v)
    if cmd == m.MAV_CMD_REQUEST_MESSAGE:
        return _request(c, v)
    if cmd == m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        return _send(v, "AUTOPILOT_VERSION")
    if cmd == m.MAV_CMD_GET_HOME_POSITION:
        return _send(v, "HOME_POSITION")
    return _same(v, m.MAV_RESULT_UNSUPPORTED)


class RetryCache:
    """The last instance of each command from each sender and its result, so a
    retry (confirmation > 0, same parameters) is answered, not run again."""

    def __init__(self, window_s: float = RETRY_WINDOW_S, max_entries: int = 64) -> None:
        self.window_s = window_s
        self.max_entries = max_entries
        self._last: dict[tuple[int, int, int], tuple[str, int, float]] = {}

    @staticmethod
    def _params(c: CommandIn) -> str:
        # NaN != NaN: compare parameters by their text so "unset" repeats match
        return repr((c.frame, c.params, c.x, c.y, c.z))

    def lookup(self, sender: tuple[int, int], c: CommandIn, now_s: float) -> int | None:
        """The earlier result if `c` is a retry of that sender's last such command."""
        if c.confirmation <= 0:
            return None
        hit = self._last.get((*sender, c.command))
        if hit is None:
            return None
        params, result, t = hit
        if now_s - t > self.window_s or params != self._params(c):
            return None
        return result

    def store(self, sender: tuple[int, int], c: CommandIn, result: int, now_s: float) -> None:
        key = (*sender, c.command)
        self._last.pop(key, None)
        if len(self._last) >= self.max_entries:
            del self._last[next(iter(self._last))]  # the oldest entry
        self._last[key] = (self._params(c), result, now_s)


SETPOINT_FRAMES = frozenset({m.MAV_FRAME_LOCAL_NED})
"""SET_POSITION_TARGET_LOCAL_NED frames we fly (about the fleet's local origin)."""
_MASK_POS = 0b111
_MASK_VEL = 0b111 << 3
_MASK_YAW = 1 << 10


def decode_setpoint(msg: Any, t_s: float) -> tuple[OffboardSetpoint | None, str | None]:
    """SET_POSITION_TARGET_LOCAL_NED -> an offboard setpoint stamped `t_s`.

    Position, velocity or both (the velocity is then a feed-forward), and yaw
    (a NED heading), each used unless its type_mask bits say ignore; an ignored
    field may hold anything, NaN included. Acceleration and yaw rate are not
    flown. Returns (None, reason) for a frame other than LOCAL_NED, (None, None)
    for neither position nor velocity or a non-finite used field: dropped, they
    do not keep the offboard stream alive.
    """
    if msg.coordinate_frame not in SETPOINT_FRAMES:
        return None, f"frame {msg.coordinate_frame} not supported"
    mask = msg.type_mask
    pos = None if mask & _MASK_POS else frames.ned_to_enu((msg.x, msg.y, msg.z))
    vel = None if mask & _MASK_VEL else frames.ned_to_enu((msg.vx, msg.vy, msg.vz))
    yaw = None if mask & _MASK_YAW else float(msg.yaw)
    used = [*(pos or ()), *(vel or ()), *(() if yaw is None else (yaw,))]
    if (pos is None and vel is None) or not all(math.isfinite(v) for v in used):
        return None, None
    yaw_enu = None if yaw is None else frames.heading_ned_to_yaw_enu(yaw)
    return OffboardSetpoint(pos, vel, yaw_enu, t_s), None

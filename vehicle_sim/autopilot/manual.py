"""Manual control (MAVLink MANUAL_CONTROL) as flown in Position mode (pure).

The message (devguide manual control; PX4's reading of it): x forward (+1000) /
backward, y right (+1000) / left, z thrust 0..1000 (500 centred: in Position mode the
climb rate), r yaw, clockwise (+1000) / counter-clockwise; each axis -1000..1000, and
INT16_MAX marks an axis the sender does not use (read as centred). `decode` refuses a
message with any other value outside -1000..1000 (a hostile sender's int16 bounds)
and one for another system (`target`, as PX4 checks it); z below 0 is read as 0.

Position mode (`stick_velocity`, used by vehicle_sim.autopilot.modes): the sticks
command a velocity in the vehicle's heading frame (x along the nose, y to its right)
of up to MPC_VEL_MANUAL horizontally, MPC_Z_VEL_MAX_UP / MPC_Z_VEL_MAX_DN vertically and
MPC_MAN_Y_MAX yaw rate, after a deadzone of MPC_HOLD_DZ about the centre (rescaled so
the output is continuous); centred sticks command nothing, so the vehicle holds where
its reference stopped. The last input is flown until COM_RC_LOSS_T after it arrived;
what happens then (NAV_RCL_ACT) is vehicle_sim.autopilot.guards'. Other modes ignore
the sticks.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from vehicle_sim.core.rotation import Vec3, wrap_pi

AXIS_MAX = 1000
AXIS_UNUSED = 32767
"""INT16_MAX: the axis is not used by the sender (devguide)."""


class Sticks(NamedTuple):
    """One MANUAL_CONTROL, normalised."""

    forward: float
    """x / 1000: -1 (back) .. 1 (forward)."""
    right: float
    """y / 1000: -1 (left) .. 1 (right)."""
    thrust: float
    """z / 1000: 0 .. 1, 0.5 centred."""
    yaw: float
    """r / 1000: -1 (counter-clockwise) .. 1 (clockwise)."""
    t_s: float
    """Vehicle time it arrived."""


class StickLimits(NamedTuple):
    """What the sticks command at full deflection (the autopilot's parameters)."""

    speed_mps: float
    climb_mps: float
    descent_mps: float
    yaw_rate_radps: float
    deadzone: float


def decode(msg: Any, own_sysid: int, t_s: float) -> tuple[Sticks | None, str | None]:
    """(Sticks, None), or (None, why) for a refused message ((None, None): another
    system's, ignored)."""
    if int(msg.target) != own_sysid:
        return None, None
    axes = []
    for name, neutral in (("x", 0), ("y", 0), ("z", AXIS_MAX // 2), ("r", 0)):
        v = int(getattr(msg, name))
        if v == AXIS_UNUSED:
            v = neutral
        elif not -AXIS_MAX <= v <= AXIS_MAX:
            return None, f"{name} outside -1000..1000"  # a fixed text: faults are counted by it
        axes.append(v)
    x, y, z, r = axes
    return Sticks(x / AXIS_MAX, y / AXIS_MAX, max(z, 0) / AXIS_MAX, r / AXIS_MAX, t_s), None


def _dead(s: float, zone: float) -> float:
    """A stick value after the deadzone about 0, rescaled to reach +-1 at full deflection."""
    a = abs(s)
    if a <= zone:
        return 0.0
    return math.copysign(min(1.0, (a - zone) / (1.0 - zone)), s)


def stick_velocity(sticks: Sticks, yaw_rad: float, lim: StickLimits) -> tuple[Vec3, float]:
    """(velocity ENU [m/s], yaw rate ENU [rad/s], counter-clockwise positive)."""
    fwd = _dead(sticks.forward, lim.deadzone)
    right = _dead(sticks.right, lim.deadzone)
    n = math.hypot(fwd, right)
    if n > 1.0:  # a diagonal deflection is no faster than a straight one
        fwd, right = fwd / n, right / n
    climb = _dead(2.0 * sticks.thrust - 1.0, lim.deadzone)
    turn = _dead(sticks.yaw, lim.deadzone)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    # nose (c, s), right of the nose (s, -c) in ENU
    vx = (fwd * c + right * s) * lim.speed_mps
    vy = (fwd * s - right * c) * lim.speed_mps
    vz = climb * (lim.climb_mps if climb > 0.0 else lim.descent_mps)
    return (vx, vy, vz), -turn * lim.yaw_rate_radps


def fresh(sticks: Sticks | None, t_s: float, timeout_s: float) -> bool:
    """Sticks that arrived within COM_RC_LOSS_T."""
    return sticks is not None and t_s - sticks.t_s <= timeout_s


LEASH_S = 1.0
"""The carrot leads the vehicle by at most this long at full speed (and 1 m): a vehicle
that cannot keep up (wind, a wall) is not left with a reference running away."""
FLOOR_M = 1.0
"""The carrot goes no lower than this under home (the vehicle is on the ground by then)."""


def fly(
    ref_enu_m: Vec3,
    yaw_rad: float,
    sticks: Sticks,
    pos_enu_m: Vec3,
    home_z_m: float,
    dt_s: float,
    lim: StickLimits,
) -> tuple[Vec3, float, Vec3]:
    """One control period of Position mode with these sticks: the carrot moved by the
    commanded velocity (leashed to the vehicle), the heading turned; and the velocity
    (the tracker's feed-forward)."""
    vel, yaw_rate = stick_velocity(sticks, yaw_rad, lim)
    x = ref_enu_m[0] + vel[0] * dt_s
    y = ref_enu_m[1] + vel[1] * dt_s
    z = max(ref_enu_m[2] + vel[2] * dt_s, home_z_m - FLOOR_M)
    leash = max(1.0, lim.speed_mps * LEASH_S)
    dx, dy = x - pos_enu_m[0], y - pos_enu_m[1]
    d = math.hypot(dx, dy)
    if d > leash:
        x, y = pos_enu_m[0] + dx * leash / d, pos_enu_m[1] + dy * leash / d
    up = max(1.0, max(lim.climb_mps, lim.descent_mps) * LEASH_S)
    z = min(max(z, pos_enu_m[2] - up), pos_enu_m[2] + up)
    yaw = wrap_pi(yaw_rad + yaw_rate * dt_s)
    return (x, y, z), yaw, vel

"""Rotation helpers on plain floats: quaternions (w, x, y, z), ZYX Euler angles.

One quaternion order across the project: `q_wxyz`, rotating body FLU vectors
into world ENU. Plain floats, not numpy: on 3-vectors numpy costs about twenty
times more per call, and these run inside the 500 Hz physics step.
"""

from __future__ import annotations

import math
from typing import Final

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

TUPLE_NEW: Final = tuple.__new__
"""Builds a NamedTuple from a tuple of its fields, in order, every field given.
The control tick's compiled code builds its per-tick NamedTuples with it: a
NamedTuple's own `__new__` is a Python-level function, slow to call from
compiled code (about 6 % of a sweep's flight time for a dozen a tick)."""


def quat_normalize(q: Quat) -> Quat:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 1e-12:  # also catches NaN
        return (1.0, 0.0, 0.0, 0.0)
    return (w / n, x / n, y / n, z / n)


def quat_multiply(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_from_euler_zyx(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """R = Rz(yaw) Ry(pitch) Rx(roll) as a quaternion."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_zyx_from_quat(q: Quat) -> Vec3:
    """(roll, pitch, yaw) in radians; pitch is clamped to [-pi/2, pi/2]."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def rotate_body_to_world(q: Quat, v: Vec3) -> Vec3:
    w, x, y, z = q
    vx, vy, vz = v
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def body_z_in_world(q: Quat) -> Vec3:
    """Third column of R(q): the thrust direction in ENU."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def quat_integrate(q: Quat, omega_body_radps: Vec3, dt_s: float) -> Quat:
    """Exact exponential-map update for a body rate held over dt (stays unit norm)."""
    p, qq, r = omega_body_radps
    rate = math.sqrt(p * p + qq * qq + r * r)
    half = 0.5 * rate * dt_s
    if rate < 1e-12:
        return q
    s = math.sin(half) / rate
    dq = (math.cos(half), p * s, qq * s, r * s)
    return quat_normalize(quat_multiply(q, dq))


def wrap_pi(angle_rad: float) -> float:
    """Wrap to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def tilt_rad(q: Quat) -> float:
    """Angle between body z and world z."""
    cz = body_z_in_world(q)[2]
    return math.acos(1.0 if cz > 1.0 else (-1.0 if cz < -1.0 else cz))

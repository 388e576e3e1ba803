"""The project's only ENU/NED, FLU/FRD and local/geodetic conversions.

Our frames: world ENU (x east, y north, z up), body FLU (x forward, y left, z up),
`q_wxyz` rotating body FLU into world ENU, yaw about +z from east, counter-clockwise.
MAVLink's (PX4's): world NED (x north, y east, z down), body FRD (x forward, y
right, z down), quaternions and ZYX Euler angles rotating FRD into NED, heading
from north, clockwise.

    R_ned_frd = R_ned_enu R_enu_flu R_flu_frd,   R_ned_enu = R_enu_ned = [[0,1,0],[1,0,0],[0,0,-1]],
                                                 R_flu_frd = R_frd_flu = diag(1, -1, -1)

Both fixed rotations are half turns (about (x+y)/sqrt(2) and about x), so the
quaternion map is its own inverse: q_ned_frd = (w + z, x + y, x - y, w - z) / sqrt(2).
Consequences, each tested: nose east level (ENU yaw 0) is NED yaw +90 deg, heading
90 deg; nose north is 0. ENU roll +phi (about the forward axis, right-handed in
FLU: +y, the left side, turns up) is the right side going down, which in FRD is
also roll +phi. ENU pitch +theta (about +y left: the nose turns down) is NED pitch
-theta (FRD pitch is positive nose up). Yaw psi (ENU) is pi/2 - psi (NED).

Geodetic: WGS-84 through ECEF, exact (no flat earth). `Home.alt_m` and returned
altitudes are heights above the WGS-84 ellipsoid; the simulator has no geoid, so
it reports them as MSL (GLOBAL_POSITION_INT.alt), as a simulator may.

Plain floats, like vehicle_sim.core.rotation: these run per message, per vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

TWO_PI: Final = 2.0 * math.pi
_S: Final = math.sqrt(0.5)

# WGS-84
WGS84_A_M: Final = 6378137.0
WGS84_F: Final = 1.0 / 298.257223563
WGS84_B_M: Final = WGS84_A_M * (1.0 - WGS84_F)
WGS84_E2: Final = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
WGS84_EP2: Final = WGS84_E2 / (1.0 - WGS84_E2)  # second eccentricity squared


# ---------------------------------------------------------------- vectors


def enu_to_ned(v_enu: Sequence[float]) -> Vec3:
    """World vector ENU -> NED: (e, n, u) -> (n, e, -u)."""
    e, n, u = v_enu
    return (float(n), float(e), -float(u))


def ned_to_enu(v_ned: Sequence[float]) -> Vec3:
    """World vector NED -> ENU: (n, e, d) -> (e, n, -d)."""
    n, e, d = v_ned
    return (float(e), float(n), -float(d))


def flu_to_frd(v_flu: Sequence[float]) -> Vec3:
    """Body vector FLU -> FRD (e.g. body rates for ATTITUDE): (x, y, z) -> (x, -y, -z)."""
    x, y, z = v_flu
    return (float(x), -float(y), -float(z))


def frd_to_flu(v_frd: Sequence[float]) -> Vec3:
    """Body vector FRD -> FLU: (x, y, z) -> (x, -y, -z)."""
    x, y, z = v_frd
    return (float(x), -float(y), -float(z))


# ---------------------------------------------------------------- attitude


def q_enu_flu_to_ned_frd(q_wxyz: Sequence[float]) -> Quat:
    """Attitude FLU->ENU (our q_wxyz) to FRD->NED (MAVLink ATTITUDE_QUATERNION)."""
    w, x, y, z = q_wxyz
    return (_S * (w + z), _S * (x + y), _S * (x - y), _S * (w - z))


def q_ned_frd_to_enu_flu(q_ned_frd: Sequence[float]) -> Quat:
    """Attitude FRD->NED (MAVLink) to FLU->ENU (our q_wxyz); the same involution."""
    return q_enu_flu_to_ned_frd(q_ned_frd)


def wrap_pi(angle_rad: float) -> float:
    """Wrap to [-pi, pi)."""
    a = (angle_rad + math.pi) % TWO_PI - math.pi
    return -math.pi if a >= math.pi else a


def wrap_two_pi(angle_rad: float) -> float:
    """Wrap to [0, 2 pi)."""
    a = angle_rad % TWO_PI
    return 0.0 if a >= TWO_PI else a  # % can round up to exactly 2 pi


def yaw_enu_to_heading_ned(yaw_rad: float) -> float:
    """ENU yaw (from east, counter-clockwise) -> heading (from north, clockwise), [0, 2 pi)."""
    return wrap_two_pi(0.5 * math.pi - yaw_rad)


def heading_ned_to_yaw_enu(heading_rad: float) -> float:
    """Heading (from north, clockwise) -> ENU yaw (from east, counter-clockwise), [-pi, pi)."""
    return wrap_pi(0.5 * math.pi - heading_rad)


def euler_ned_frd_from_q(q_ned_frd: Sequence[float]) -> Vec3:
    """(roll, pitch, yaw) in rad, ZYX, of an FRD->NED quaternion, as ATTITUDE wants.

    The argument is a MAVLink-frame quaternion: convert ours first with
    `q_enu_flu_to_ned_frd`. Roll and yaw in [-pi, pi], pitch in [-pi/2, pi/2].
    The quaternion is normalised first, so float drift cannot push asin past 1.
    """
    w, x, y, z = q_ned_frd
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        raise ValueError(f"quaternion {tuple(q_ned_frd)!r} has no direction")
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


# ---------------------------------------------------------------- geodetic


@dataclass(frozen=True)
class Home:
    """Origin of the local ENU frame: WGS-84 latitude, longitude (deg), ellipsoidal height (m).

    The default is PX4 SITL's home (Zurich Irchel park).
    """

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"Home.{name} must be finite")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"Home.lat_deg {self.lat_deg} is outside -90..90")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"Home.lon_deg {self.lon_deg} is outside -180..180")


def prime_vertical_radius_m(lat_deg: float) -> float:
    """WGS-84 radius of curvature in the prime vertical, N(lat)."""
    s = math.sin(math.radians(lat_deg))
    return WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
    """WGS-84 geodetic -> ECEF (m)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = prime_vertical_radius_m(lat_deg)
    cl = math.cos(lat)
    return (
        (n + alt_m) * cl * math.cos(lon),
        (n + alt_m) * cl * math.sin(lon),
        (n * (1.0 - WGS84_E2) + alt_m) * math.sin(lat),
    )


def ecef_to_geodetic(ecef_m: Sequence[float]) -> Vec3:
    """ECEF (m) -> WGS-84 (lat_deg, lon_deg in [-180, 180], ellipsoidal alt_m).

    Bowring's iteration on the parametric latitude; from his start value it reaches
    double precision in two or three steps for any point near the Earth's surface.
    The height formula is well conditioned everywhere, poles included.
    """
    x, y, z = (float(c) for c in ecef_m)
    p = math.hypot(x, y)
    lon = math.atan2(y, x)
    a, b = WGS84_A_M, WGS84_B_M
    beta = math.atan2(a * z, b * p)
    lat = 0.0
    for _ in range(8):
        sb, cb = math.sin(beta), math.cos(beta)
        lat_new = math.atan2(z + WGS84_EP2 * b * sb**3, p - WGS84_E2 * a * cb**3)
        beta = math.atan2((1.0 - WGS84_F) * math.sin(lat_new), math.cos(lat_new))
        done = abs(lat_new - lat) < 1e-15
        lat = lat_new
        if done:
            break
    sl, cl = math.sin(lat), math.cos(lat)
    alt = p * cl + z * sl - a * math.sqrt(1.0 - WGS84_E2 * sl * sl)
    return (math.degrees(lat), math.degrees(lon), alt)


def _enu_axes(home: Home) -> tuple[Vec3, Vec3, Vec3]:
    lat, lon = math.radians(home.lat_deg), math.radians(home.lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    east = (-so, co, 0.0)
    north = (-sl * co, -sl * so, cl)
    up = (cl * co, cl * so, sl)
    return east, north, up


def enu_to_geodetic(home: Home, pos_enu_m: Sequence[float]) -> Vec3:
    """Local ENU position (m, origin `home`) -> (lat_deg, lon_deg, alt_m), WGS-84."""
    e, n, u = (float(c) for c in pos_enu_m)
    hx, hy, hz = geodetic_to_ecef(home.lat_deg, home.lon_deg, home.alt_m)
    ex, nx, ux = _enu_axes(home)
    ecef = (
        hx + e * ex[0] + n * nx[0] + u * ux[0],
        hy + e * ex[1] + n * nx[1] + u * ux[1],
        hz + e * ex[2] + n * nx[2] + u * ux[2],
    )
    return ecef_to_geodetic(ecef)


def geodetic_to_enu(home: Home, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
    """WGS-84 (lat_deg, lon_deg, alt_m) -> local ENU position (m, origin `home`)."""
    px, py, pz = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
    hx, hy, hz = geodetic_to_ecef(home.lat_deg, home.lon_deg, home.alt_m)
    dx, dy, dz = px - hx, py - hy, pz - hz
    ex, nx, ux = _enu_axes(home)
    return (
        dx * ex[0] + dy * ex[1] + dz * ex[2],
        dx * nx[0] + dy * nx[1] + dz * nx[2],
        dx * ux[0] + dy * ux[1] + dz * ux[2],
    )

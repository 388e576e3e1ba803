"""Frame conversions: ENU/NED signs, FLU/FRD attitude, headings, WGS-84 geodetic."""

from __future__ import annotations

import math

import hypothesis.strategies as st
import pytest
from hypothesis import given, settings

from protocol.frames import (
    TWO_PI,
    WGS84_A_M,
    WGS84_E2,
    Home,
    ecef_to_geodetic,
    enu_to_geodetic,
    enu_to_ned,
    euler_ned_frd_from_q,
    flu_to_frd,
    frd_to_flu,
    geodetic_to_ecef,
    geodetic_to_enu,
    heading_ned_to_yaw_enu,
    ned_to_enu,
    prime_vertical_radius_m,
    q_enu_flu_to_ned_frd,
    q_ned_frd_to_enu_flu,
    yaw_enu_to_heading_ned,
)
from vehicle_sim.core.rotation import quat_from_euler_zyx, rotate_body_to_world, wrap_pi

DEG = math.pi / 180.0
finite = st.floats(-1e6, 1e6, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)
angles = st.floats(-10.0, 10.0, allow_nan=False)


def unit(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    n = math.sqrt(sum(c * c for c in q))
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


quats = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(c * c for c in q) > 0.01).map(unit)


def close_angle(a: float, b: float, tol: float = 1e-9) -> bool:
    return abs(wrap_pi(a - b)) < tol


# ---------------------------------------------------------------- vectors


def test_ned_enu_signs() -> None:
    north_enu, up_enu, east_enu = (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)
    assert enu_to_ned(north_enu) == (1.0, 0.0, -0.0)  # north: +y ENU = +x NED
    assert enu_to_ned(up_enu) == (0.0, 0.0, -1.0)  # up: +z ENU = -z NED
    assert enu_to_ned(east_enu) == (0.0, 1.0, -0.0)
    assert ned_to_enu((0.0, 0.0, 1.0)) == (0.0, 0.0, -1.0)  # down
    assert flu_to_frd((1.0, 1.0, 1.0)) == (1.0, -1.0, -1.0)


@given(vec3)
def test_vector_round_trips(v: tuple[float, float, float]) -> None:
    assert ned_to_enu(enu_to_ned(v)) == v
    assert enu_to_ned(ned_to_enu(v)) == v
    assert frd_to_flu(flu_to_frd(v)) == v


# ---------------------------------------------------------------- attitude


def test_nose_east_level_is_ned_yaw_90_heading_90() -> None:
    q_ned = q_enu_flu_to_ned_frd((1.0, 0.0, 0.0, 0.0))  # ENU yaw 0: nose east
    roll, pitch, yaw = euler_ned_frd_from_q(q_ned)
    assert roll == pytest.approx(0.0, abs=1e-12) and pitch == pytest.approx(0.0, abs=1e-12)
    assert yaw == pytest.approx(math.pi / 2)
    assert yaw_enu_to_heading_ned(0.0) == pytest.approx(math.pi / 2)


def test_nose_north_is_yaw_and_heading_zero() -> None:
    q_ned = q_enu_flu_to_ned_frd(quat_from_euler_zyx(0.0, 0.0, math.pi / 2))
    assert euler_ned_frd_from_q(q_ned) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert yaw_enu_to_heading_ned(math.pi / 2) == 0.0
    assert yaw_enu_to_heading_ned(math.pi) == pytest.approx(3 * math.pi / 2)  # nose west: 270
    assert yaw_enu_to_heading_ned(-math.pi / 2) == pytest.approx(math.pi)  # nose south: 180


def test_positive_roll_is_right_side_down_in_both_conventions() -> None:
    # FLU roll +0.3 about +x (forward): +y (left) turns towards +z (up), so the right
    # side goes down; in FRD the right side down is roll +0.3 too.
    q = quat_from_euler_zyx(0.3, 0.0, math.pi / 2)  # nose north, rolled
    left_enu = rotate_body_to_world(q, (0.0, 1.0, 0.0))
    assert left_enu[2] > 0.0  # the left side is up
    roll, pitch, yaw = euler_ned_frd_from_q(q_enu_flu_to_ned_frd(q))
    assert roll == pytest.approx(0.3) and pitch == pytest.approx(0.0, abs=1e-12)
    assert yaw == pytest.approx(0.0, abs=1e-12)


def test_positive_enu_pitch_is_nose_down_negative_ned_pitch() -> None:
    q = quat_from_euler_zyx(0.0, 0.2, 0.0)
    assert rotate_body_to_world(q, (1.0, 0.0, 0.0))[2] < 0.0  # nose down
    roll, pitch, _ = euler_ned_frd_from_q(q_enu_flu_to_ned_frd(q))
    assert pitch == pytest.approx(-0.2) and roll == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-1.5, 1.5), angles)
def test_euler_map_roll_minus_pitch_and_heading(roll: float, pitch: float, yaw: float) -> None:
    q = quat_from_euler_zyx(roll, pitch, yaw)
    r, p, y = euler_ned_frd_from_q(q_enu_flu_to_ned_frd(q))
    assert close_angle(r, roll, 1e-7) and p == pytest.approx(-pitch, abs=1e-7)
    assert close_angle(y, math.pi / 2 - yaw, 1e-7)
    assert close_angle(y, yaw_enu_to_heading_ned(yaw), 1e-7)


@settings(max_examples=300, deadline=None)
@given(quats, vec3)
def test_quaternion_map_rotates_vectors_consistently(
    q: tuple[float, float, float, float], v_flu: tuple[float, float, float]
) -> None:
    """R_ned_frd v_frd must equal enu_to_ned(R_enu_flu v_flu) for the same vector."""
    q_ned = q_enu_flu_to_ned_frd(q)
    assert sum(c * c for c in q_ned) == pytest.approx(1.0)
    expected = enu_to_ned(rotate_body_to_world(q, v_flu))
    got = rotate_body_to_world(q_ned, flu_to_frd(v_flu))
    assert got == pytest.approx(expected, abs=1e-9 * (1 + max(abs(c) for c in v_flu)))
    assert q_ned_frd_to_enu_flu(q_ned) == pytest.approx(q, abs=1e-15)


def test_euler_refuses_a_zero_quaternion() -> None:
    with pytest.raises(ValueError):
        euler_ned_frd_from_q((0.0, 0.0, 0.0, 0.0))


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_heading_range_and_round_trip(yaw: float) -> None:
    h = yaw_enu_to_heading_ned(yaw)
    assert 0.0 <= h < TWO_PI
    y = heading_ned_to_yaw_enu(h)
    assert -math.pi <= y < math.pi
    assert close_angle(y, yaw, 1e-9)


def test_heading_edges() -> None:
    assert yaw_enu_to_heading_ned(math.pi / 2 + 1e-17) == 0.0  # never exactly 2 pi
    assert yaw_enu_to_heading_ned(math.pi / 2 + 1e-300) < TWO_PI
    assert heading_ned_to_yaw_enu(math.pi / 2) == 0.0


# ---------------------------------------------------------------- geodetic


def test_home_defaults_and_validation() -> None:
    assert Home() == Home(47.397742, 8.545594, 488.0)
    assert enu_to_geodetic(Home(), (0.0, 0.0, 0.0)) == pytest.approx(
        (47.397742, 8.545594, 488.0), abs=1e-9
    )
    for bad in [(91.0, 0.0, 0.0), (0.0, 181.0, 0.0), (math.nan, 0.0, 0.0), (0.0, 0.0, math.inf)]:
        with pytest.raises(ValueError):
            Home(*bad)


def test_known_ecef_points() -> None:
    assert geodetic_to_ecef(0.0, 0.0, 0.0) == pytest.approx((WGS84_A_M, 0.0, 0.0))
    b = WGS84_A_M * math.sqrt(1.0 - WGS84_E2)
    assert geodetic_to_ecef(90.0, 0.0, 0.0) == pytest.approx((0.0, 0.0, b), abs=1e-6)
    assert ecef_to_geodetic((0.0, 0.0, -b - 10.0)) == pytest.approx((-90.0, 0.0, 10.0), abs=1e-9)
    assert ecef_to_geodetic((0.0, WGS84_A_M + 5.0, 0.0)) == pytest.approx((0.0, 90.0, 5.0))


def test_hundred_metres_east_is_the_wgs84_longitude_step() -> None:
    home = Home()
    lat, lon, alt = enu_to_geodetic(home, (100.0, 0.0, 0.0))
    # the point moves within the plane of home's parallel, at distance (N + h) cos(lat)
    # from the polar axis, perpendicular to that radius: exactly atan(100 / p)
    p = (prime_vertical_radius_m(home.lat_deg) + home.alt_m) * math.cos(home.lat_deg * DEG)
    assert lon - home.lon_deg == pytest.approx(math.degrees(math.atan2(100.0, p)), rel=1e-9)
    sphere = math.degrees(100.0 / (6371e3 * math.cos(home.lat_deg * DEG)))
    assert lon - home.lon_deg == pytest.approx(sphere, rel=5e-3)  # sanity: a sphere is close
    assert lon - home.lon_deg != pytest.approx(sphere, rel=1e-4)  # ...but not WGS-84
    assert lat == pytest.approx(home.lat_deg, abs=1e-6)  # 0.8 mm of curvature drop
    assert alt - home.alt_m == pytest.approx(100.0**2 / (2 * 6.38e6), rel=0.01)


def test_hundred_metres_north_and_up() -> None:
    home = Home()
    lat, lon, _ = enu_to_geodetic(home, (0.0, 100.0, 0.0))
    s = math.sin(home.lat_deg * DEG)
    meridian_radius = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s) ** 1.5
    assert lat - home.lat_deg == pytest.approx(math.degrees(100.0 / meridian_radius), rel=1e-4)
    assert lon == pytest.approx(home.lon_deg, abs=1e-12)
    up = enu_to_geodetic(home, (0.0, 0.0, 250.0))
    assert up == pytest.approx((home.lat_deg, home.lon_deg, home.alt_m + 250.0), abs=1e-8)


homes = st.builds(
    Home,
    lat_deg=st.floats(-89.99, 89.99),
    lon_deg=st.floats(-180.0, 180.0),
    alt_m=st.floats(-500.0, 9000.0),
)
local = st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-1e3, 1e4))


@settings(max_examples=400, deadline=None)
@given(homes, local)
def test_enu_geodetic_round_trip_within_a_micrometre(
    home: Home, pos: tuple[float, float, float]
) -> None:
    lat, lon, alt = enu_to_geodetic(home, pos)
    assert -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0
    assert geodetic_to_enu(home, lat, lon, alt) == pytest.approx(pos, abs=1e-6)


@settings(max_examples=300, deadline=None)
@given(homes, st.floats(-0.09, 0.09), st.floats(-0.09, 0.09), st.floats(-500.0, 9000.0))
def test_geodetic_enu_round_trip(home: Home, dlat: float, dlon: float, alt: float) -> None:
    lat = max(-90.0, min(90.0, home.lat_deg + dlat))
    lon = (home.lon_deg + dlon + 180.0) % 360.0 - 180.0
    back = enu_to_geodetic(home, geodetic_to_enu(home, lat, lon, alt))
    assert back[0] == pytest.approx(lat, abs=1e-10)
    assert back[2] == pytest.approx(alt, abs=1e-6)
    if abs(lat) < 89.999:  # at a pole every longitude is the same point
        assert abs((back[1] - lon + 180.0) % 360.0 - 180.0) < 1e-10 / max(math.cos(lat * DEG), 1e-3)


def test_round_trip_at_the_poles_and_the_date_line() -> None:
    for home in (Home(90.0, 0.0, 0.0), Home(-90.0, 45.0, 100.0), Home(0.0, 180.0, 0.0)):
        for pos in [(0.0, 0.0, 0.0), (100.0, 200.0, 50.0), (-5000.0, 7000.0, -300.0)]:
            back = geodetic_to_enu(home, *enu_to_geodetic(home, pos))
            assert back == pytest.approx(pos, abs=1e-6)

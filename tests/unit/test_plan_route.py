"""The leader along a QGroundControl .plan route (world/plan.py, world/route.py,
the scenario's [leader] plan).

Requirement (issue 17 item 6): a .plan named in the scenario's [leader] table is
flown at the given speed; position, velocity and acceleration are smooth and
bounded (the acceleration is the formation law's feed-forward); the geodetic ->
ENU conversion is protocol.frames'; a broken plan is one error naming the file
and the field.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.frames import Home, enu_to_geodetic
from world.plan import PlanError, parse_plan
from world.route import RouteError, RouteTrajectory, UnloadedRoute
from world.scenario import SCENARIO_DIR, ScenarioError, load_scenario, load_scenario_text

HOME = Home(-33.85, 151.2, 20.0)  # southern and eastern hemisphere


def _item(cmd: int, east: float, north: float, alt: float, frame: int = 3) -> dict[str, Any]:
    lat, lon, _ = enu_to_geodetic(HOME, (east, north, 0.0))
    return {
        "type": "SimpleItem",
        "command": cmd,
        "frame": frame,
        "autoContinue": True,
        "doJumpId": 1,
        "params": [0, 0, 0, None, lat, lon, alt],
    }


def _plan(items: list[dict[str, Any]], hover: float = 2.0) -> dict[str, Any]:
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "hoverSpeed": hover,
            "items": items,
            "plannedHomePosition": [HOME.lat_deg, HOME.lon_deg, HOME.alt_m],
        },
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }


BASE = _plan(
    [
        _item(22, 0, 0, 5),
        _item(16, 30, 0, 5),
        _item(16, 30, 20, 8),
        {"type": "SimpleItem", "command": 178, "frame": 2, "params": [1, 3, -1, 0, 0, 0, 0]},
        _item(16, 0, 20, 8, frame=0),
        {"type": "SimpleItem", "command": 20, "frame": 2, "params": [0] * 7},
    ]
)
BASE["mission"]["items"][4]["params"][6] = HOME.alt_m + 8.0  # AMSL frame: 8 m above home


def test_plan_points_in_enu_relative_amsl_and_return() -> None:
    pts = parse_plan(json.dumps(BASE)).points_enu_m(HOME)
    want = [(0, 0, 5), (30, 0, 5), (30, 20, 8), (0, 20, 8), (0, 0, 8)]  # RTL: home, same height
    assert np.allclose(pts, want, atol=1e-3), pts


def test_takeoff_and_land_without_position_and_a_complex_item() -> None:
    doc = copy.deepcopy(BASE)
    doc["mission"]["items"][0]["params"][4:6] = [None, None]  # QGC: takeoff at home
    survey = {
        "type": "ComplexItem",
        "complexItemType": "survey",
        "TransectStyleComplexItem": {"Items": [_item(16, 10, 30, 6), _item(16, 20, 30, 6)]},
    }
    land = _item(21, 5, 5, 0)
    doc["mission"]["items"][1:] = [survey, land]
    pts = parse_plan(json.dumps(doc)).points_enu_m(HOME)
    assert np.allclose(pts, [(0, 0, 5), (10, 30, 6), (20, 30, 6), (5, 5, 6)], atol=1e-3)


def _broken(path: str, value: Any) -> str:
    doc = copy.deepcopy(BASE)
    keys = path.replace("]", "").replace("[", ".").split(".")
    obj: Any = doc
    for k in keys[:-1]:
        obj = obj[int(k)] if isinstance(obj, list) else obj[k]
    last = keys[-1]
    if value is KeyError:
        del obj[last]
    elif isinstance(obj, list):
        obj[int(last)] = value
    else:
        obj[last] = value
    return json.dumps(doc)


@pytest.mark.parametrize(
    ("path", "value", "field", "needle"),
    [
        ("fileType", "Mission", "fileType", "Plan"),
        ("mission", KeyError, "mission", "missing"),
        ("mission.items", {}, "mission.items", "a list"),
        ("mission.items[1].params", [0, 0, 0], "mission.items[1].params", "7 params"),
        ("mission.items[1].params[4]", 123.0, "mission.items[1].params[4]", "-90..90"),
        ("mission.items[1].params[5]", "east", "mission.items[1].params[5]", "number"),
        ("mission.items[1].params[4]", None, "mission.items[1].params[4]", "must be set"),
        ("mission.items[1].params[6]", None, "mission.items[1].params[6]", "altitude"),
        ("mission.items[1].frame", 10, "mission.items[1].frame", "terrain"),
        ("mission.items[1].command", "16", "mission.items[1].command", "integer"),
        ("mission.items[1].type", "Waypoint", "mission.items[1].type", "SimpleItem"),
        ("mission.plannedHomePosition", [1.0], "mission.plannedHomePosition", "latitude"),
        ("mission.hoverSpeed", -1.0, "mission.hoverSpeed", "> 0"),
    ],
)
def test_broken_plan_names_the_field(path: str, value: Any, field: str, needle: str) -> None:
    with pytest.raises(PlanError) as info:
        parse_plan(_broken(path, value))
    assert info.value.field == field and needle in str(info.value), str(info.value)


def test_not_json_and_too_few_points() -> None:
    with pytest.raises(PlanError, match="not valid JSON"):
        parse_plan("{ nope")
    with pytest.raises(PlanError, match="two distinct"):
        parse_plan(json.dumps(_plan([_item(16, 0, 0, 5), _item(16, 0, 0, 5)])))


def test_a_plan_far_from_the_fleets_home_is_refused() -> None:
    plan = parse_plan(json.dumps(BASE))
    with pytest.raises(PlanError, match="km from the fleet's home") as info:
        plan.points_enu_m(Home())  # Zurich, the plan is in Sydney
    assert info.value.field == "mission.items[0]"


# --------------------------------------------------------------- the trajectory

points = st.lists(
    st.tuples(*(st.floats(-60, 60, allow_nan=False),) * 2, st.floats(1, 10, allow_nan=False)),
    min_size=2,
    max_size=6,
)


@settings(max_examples=30, deadline=None)
@given(pts=points, speed=st.floats(0.3, 3.0), accel=st.floats(0.2, 2.0))
def test_route_is_smooth_bounded_and_follows_the_polyline(
    pts: list[tuple[float, float, float]], speed: float, accel: float
) -> None:
    try:
        r = RouteTrajectory.build(pts, speed, accel)
    except RouteError as exc:
        assert "too short" in str(exc) or "distinct" in str(exc)
        return
    t = np.linspace(-1.0, r.duration_s + 1.0, 1501)
    dt = t[1] - t[0]
    states = [r.at(x) for x in t]
    p = np.array([s.pos_enu_m for s in states])
    v = np.array([s.vel_enu_mps for s in states])
    a = np.array([s.acc_enu_mps2 for s in states])
    assert np.linalg.norm(v, axis=1).max() <= speed * (1 + 1e-9)
    assert np.linalg.norm(a, axis=1).max() <= accel * (1 + 1e-6)
    # velocity and acceleration are the derivatives (continuity: no jumps)
    assert np.abs(np.diff(p, axis=0)).max() <= speed * dt * (1 + 1e-6)
    assert np.abs(np.gradient(p, dt, axis=0) - v)[1:-1].max() <= accel * dt + 1e-9
    assert np.abs(np.diff(v, axis=0)).max() <= accel * dt * (1 + 1e-6)
    # at rest at the first point before the start and at the last after the end
    assert np.allclose(p[0], r.points_enu_m[0]) and np.allclose(p[-1], r.points_enu_m[-1])
    assert not v[0].any() and not v[-1].any()
    # never farther from the polyline than a corner's rounding |dv| T / 8
    poly = np.array(r.points_enu_m)
    bound = 2 * speed * (1.5 * 2 * speed / accel) / 8 + 1e-6
    assert max(_dist_to_polyline(q, poly) for q in p[::5]) <= bound
    # each corner is passed close by (within the bound and half a sample's travel)
    for corner in poly[1:-1]:
        assert np.linalg.norm(p - corner, axis=1).min() <= bound + 0.5 * speed * dt


def _dist_to_polyline(q: np.ndarray, poly: np.ndarray) -> float:
    best = math.inf
    for a, b in itertools.pairwise(poly):
        ab = b - a
        s = float(np.clip(np.dot(q - a, ab) / np.dot(ab, ab), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(q - (a + s * ab))))
    return best


def test_a_leg_too_short_for_its_turns_is_refused_naming_the_point() -> None:
    with pytest.raises(RouteError, match="too short") as info:
        RouteTrajectory.build([(0, 0, 5), (40, 0, 5), (40, 0.5, 5), (0, 0.5, 5)], 2.0, 0.5)
    assert info.value.index == 2 and "0.50 m" in str(info.value)


# --------------------------------------------------------------- the scenario


def test_builtin_route_scenario_flies_its_plan() -> None:
    scn = load_scenario("qgc-route")
    assert isinstance(scn.leader, RouteTrajectory)
    assert scn.home == Home()  # the plan's plannedHomePosition
    assert scn.leader.speed_mps == 1.0 and scn.leader.duration_s < scn.duration_s
    assert np.allclose(scn.leader.points_enu_m[1], (20.0, 0.0, 3.0), atol=0.01)


def _scenario(
    tmp_path: Path, leader: str, plan: dict[str, Any] | None = None, home: str = ""
) -> Path:
    text = (SCENARIO_DIR / "qgc-route.toml").read_text()
    start = text.index("[leader]")
    end = text.index("[[vehicles]]")
    text = text[:start] + leader + "\n\n" + text[end:]
    if home:
        text = home + "\n" + text
    (tmp_path / "route.plan").write_text(json.dumps(plan or BASE))
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_scenario_home_and_speed(tmp_path: Path) -> None:
    path = _scenario(
        tmp_path,
        '[leader]\nplan = "route.plan"\nspeed_mps = 0.5',
        home=f"home = [{HOME.lat_deg}, {HOME.lon_deg}, {HOME.alt_m}]",
    )
    scn = load_scenario(str(path))
    assert scn.home == HOME and scn.leader.speed_mps == 0.5  # type: ignore[union-attr]
    # without speed_mps: the plan's hoverSpeed
    path = _scenario(tmp_path, '[leader]\nplan = "route.plan"')
    assert load_scenario(str(path)).leader.speed_mps == 2.0  # type: ignore[union-attr]


@pytest.mark.parametrize(
    ("leader", "where", "field", "needle"),
    [
        (
            '[leader]\nplan = "route.plan"\nstart_enu_m = [0.0, 0.0, 2.0]',
            "s.toml",
            "leader.plan",
            "exclude",
        ),
        ("[leader]\nspeed_mps = 1.0", "s.toml", "leader.speed_mps", "needs leader.plan"),
        (
            '[leader]\nplan = "route.plan"\nspeed_mps = -1.0',
            "s.toml",
            "leader.speed_mps",
            "positive",
        ),
        ('[leader]\nplan = "missing.plan"', "s.toml", "leader.plan", "no such file"),
        (
            '[leader]\nplan = "route.plan"\nspeed_mps = 20.0',
            "route.plan",
            "mission.items[1]",
            "too short",
        ),
    ],
)
def test_broken_route_scenario_is_one_error(
    tmp_path: Path, leader: str, where: str, field: str, needle: str
) -> None:
    path = _scenario(tmp_path, leader)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    err = info.value
    assert err.path == str(tmp_path / where) and err.field == field, str(err)
    assert needle in str(err) and "\n" not in str(err)


def test_broken_plan_file_is_named(tmp_path: Path) -> None:
    path = _scenario(tmp_path, '[leader]\nplan = "route.plan"')
    (tmp_path / "route.plan").write_text(_broken("mission.items[2].params[5]", 500.0))
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    assert str(info.value).startswith(
        f"{tmp_path / 'route.plan'}: field 'mission.items[2].params[5]': longitude 500.0"
    )


def test_a_vehicle_reads_the_scenario_without_the_plan(tmp_path: Path) -> None:
    path = _scenario(tmp_path, '[leader]\nplan = "route.plan"')
    scn = load_scenario_text(path.read_text(), Path("<zenoh config>"), with_obstacles=False)
    assert isinstance(scn.leader, UnloadedRoute)
    with pytest.raises(RuntimeError, match="not loaded"):
        scn.leader.at(0.0)

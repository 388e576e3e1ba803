"""QGroundControl `.plan` files: the route of the virtual leader (parse, check,
convert to the fleet's ENU frame).

A plan is JSON (QGC dev guide, "Plan File Format"): `fileType` "Plan",
`mission.items` (SimpleItem: `command`, `frame`, `params` of 7 where 4..6 are
latitude, longitude, altitude; ComplexItem: a survey or corridor scan whose
generated simple items are `TransectStyleComplexItem.Items`),
`mission.plannedHomePosition` [lat, lon, AMSL alt], `mission.hoverSpeed`
(QGC's multicopter speed), `geoFence`, `rallyPoints` (not used here).

Which items make the route:
- a position: NAV_WAYPOINT 16, NAV_TAKEOFF 22, NAV_LOITER_UNLIM/TURNS/TIME 17/18/19,
  NAV_LOITER_TO_ALT 31, NAV_LAND 21 (its place, at the previous altitude: the
  leader stays in the air). A latitude/longitude of null or 0 on TAKEOFF and
  LAND (QGC's "unset") means the previous point's (the plan's home first);
- NAV_RETURN_TO_LAUNCH 20: the plan's home, at the previous altitude;
- anything else (DO_* commands, hold times, speed changes) is not flown.

Altitude frames: 3 / 6 (GLOBAL_RELATIVE_ALT, QGC's default) are heights above
home, the ENU z; 0 / 5 (GLOBAL, AMSL) are `alt - home.alt_m`. Terrain frames are
refused: the simulator has no terrain.

Every problem is a `PlanError` naming the JSON field, e.g.
`mission.items[2].params[4]: latitude 123.0 is outside -90..90`; the scenario
loader adds the file name (ScenarioError). Pure: text in, numbers out.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from protocol.frames import Home, geodetic_to_enu

Vec3 = tuple[float, float, float]

NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TURNS = 18
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_LOITER_TO_ALT = 31
_POSITION_COMMANDS = frozenset(
    {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_LOITER_TO_ALT}
)
_UNSET_OK = frozenset({NAV_TAKEOFF, NAV_LAND})  # lat/lon may be unset (null or 0)
RELATIVE_FRAMES = frozenset({3, 6})  # MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)
AMSL_FRAMES = frozenset({0, 5})  # MAV_FRAME_GLOBAL(_INT)
MAX_DISTANCE_M = 20_000.0
"""How far from the fleet's home a route point may be (a plan drawn elsewhere)."""


class PlanError(ValueError):
    """A plan that cannot be flown; `field` is the JSON path of the problem."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}" if field else message)


@dataclass(frozen=True)
class PlanPoint:
    """One point of the route, as the plan gives it."""

    field: str
    """The JSON path of the item it comes from, e.g. `mission.items[3]`."""
    lat_deg: float
    lon_deg: float
    alt_m: float
    amsl: bool
    """alt_m is above mean sea level (else above home)."""


@dataclass(frozen=True)
class Plan:
    """What a .plan gives the leader: its home, speed and route points."""

    home: Home
    """plannedHomePosition (altitude AMSL)."""
    hover_speed_mps: float | None
    points: tuple[PlanPoint, ...]

    def points_enu_m(self, origin: Home) -> list[Vec3]:
        """The route in the ENU frame whose origin is `origin` (the fleet's home).

        PlanError for a point over MAX_DISTANCE_M from the origin (the plan was
        drawn somewhere else than the fleet flies).
        """
        out: list[Vec3] = []
        for p in self.points:
            east, north, _ = geodetic_to_enu(origin, p.lat_deg, p.lon_deg, origin.alt_m)
            dist = math.hypot(east, north)
            if dist > MAX_DISTANCE_M:
                raise PlanError(
                    p.field,
                    f"{dist / 1000.0:.1f} km from the fleet's home ({origin.lat_deg:.6f}, "
                    f"{origin.lon_deg:.6f}); set the scenario's `home` near the plan",
                )
            up = p.alt_m - origin.alt_m if p.amsl else p.alt_m
            out.append((east, north, up))
        return out


def _get(obj: Any, key: str, field: str, kind: type | tuple[type, ...]) -> Any:
    if not isinstance(obj, dict):
        raise PlanError(field, "expected a JSON object")
    if key not in obj:
        raise PlanError(f"{field}.{key}" if field else key, "missing")
    value = obj[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise PlanError(f"{field}.{key}" if field else key, f"expected {_kind_name(kind)}")
    return value


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {
        dict: "an object",
        list: "a list",
        str: "a string",
        int: "an integer",
        float: "a number",
        bool: "true or false",
    }
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(dict.fromkeys(names.get(k, k.__name__) for k in kinds))


def _number(value: Any, field: str) -> float | None:
    """A JSON number (None for null); PlanError for anything else or non-finite."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PlanError(field, "expected a number or null")
    f = float(value)
    if not math.isfinite(f):
        raise PlanError(field, "must be finite")
    return f


def _lat_lon(lat: float, lon: float, field: str) -> None:
    if not -90.0 <= lat <= 90.0:
        raise PlanError(
            f"{field}[4]" if field.endswith("params") else field,
            f"latitude {lat} is outside -90..90",
        )
    if not -180.0 <= lon <= 180.0:
        raise PlanError(
            f"{field}[5]" if field.endswith("params") else field,
            f"longitude {lon} is outside -180..180",
        )


def parse_plan(text: str) -> Plan:
    """A .plan file's text -> Plan; PlanError naming the field of any problem."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError("", f"not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise PlanError("", "expected a JSON object (a QGroundControl .plan)")
    if _get(doc, "fileType", "", str) != "Plan":
        raise PlanError("fileType", f'must be "Plan", got {doc["fileType"]!r}')
    mission = _get(doc, "mission", "", dict)
    home_raw = _get(mission, "plannedHomePosition", "mission", list)
    if len(home_raw) != 3:
        raise PlanError("mission.plannedHomePosition", "expected [latitude, longitude, altitude]")
    hvals = [_number(v, f"mission.plannedHomePosition[{i}]") for i, v in enumerate(home_raw)]
    if any(v is None for v in hvals):
        raise PlanError("mission.plannedHomePosition", "latitude, longitude, altitude must be set")
    hlat, hlon, halt = (float(v) for v in hvals)  # type: ignore[arg-type]
    _lat_lon(hlat, hlon, "mission.plannedHomePosition")
    home = Home(hlat, hlon, halt)
    hover = mission.get("hoverSpeed")
    hover_mps = _number(hover, "mission.hoverSpeed") if hover is not None else None
    if hover_mps is not None and hover_mps <= 0.0:
        raise PlanError("mission.hoverSpeed", "must be > 0")
    items = _get(mission, "items", "mission", list)
    points = _route_points(_simple_items(items, "mission.items"), home)
    if len({(p.lat_deg, p.lon_deg, p.alt_m, p.amsl) for p in points}) < 2:
        raise PlanError("mission.items", "the mission needs at least two distinct positions")
    return Plan(home, hover_mps, tuple(points))


def _simple_items(items: Sequence[Any], field: str) -> list[tuple[str, dict[str, Any]]]:
    """(field, item) of every simple item, complex items expanded."""
    out: list[tuple[str, dict[str, Any]]] = []
    for i, item in enumerate(items):
        f = f"{field}[{i}]"
        kind = _get(item, "type", f, str)
        if kind == "SimpleItem":
            out.append((f, item))
        elif kind == "ComplexItem":
            transect = item.get("TransectStyleComplexItem")
            if not isinstance(transect, dict) or not isinstance(transect.get("Items"), list):
                name = item.get("complexItemType", "?")
                raise PlanError(
                    f, f"complex item {name!r} has no TransectStyleComplexItem.Items to fly"
                )
            out.extend(_simple_items(transect["Items"], f"{f}.TransectStyleComplexItem.Items"))
        else:
            raise PlanError(f"{f}.type", f"must be SimpleItem or ComplexItem, got {kind!r}")
    return out


def _route_points(items: list[tuple[str, dict[str, Any]]], home: Home) -> list[PlanPoint]:
    points: list[PlanPoint] = []
    prev = PlanPoint("mission.plannedHomePosition", home.lat_deg, home.lon_deg, 0.0, False)
    for f, item in items:
        command = _get(item, "command", f, int)
        if command not in _POSITION_COMMANDS | _UNSET_OK | {NAV_RETURN_TO_LAUNCH}:
            continue
        if command == NAV_RETURN_TO_LAUNCH:
            prev = PlanPoint(f, home.lat_deg, home.lon_deg, prev.alt_m, prev.amsl)
            points.append(prev)
            continue
        frame = _get(item, "frame", f, int)
        params = _get(item, "params", f, list)
        if len(params) != 7:
            raise PlanError(f"{f}.params", f"expected 7 params, got {len(params)}")
        vals = [_number(v, f"{f}.params[{k}]") for k, v in enumerate(params)]
        lat, lon, alt = vals[4], vals[5], vals[6]
        unset = lat is None or lon is None or (lat == 0.0 and lon == 0.0)
        if unset:
            if command not in _UNSET_OK:
                raise PlanError(f"{f}.params[4]", "latitude and longitude must be set")
            lat, lon = prev.lat_deg, prev.lon_deg
        assert lat is not None and lon is not None
        _lat_lon(lat, lon, f"{f}.params")
        if command == NAV_LAND:
            point = PlanPoint(f, lat, lon, prev.alt_m, prev.amsl)
        else:
            if frame in RELATIVE_FRAMES:
                amsl = False
            elif frame in AMSL_FRAMES:
                amsl = True
            else:
                raise PlanError(
                    f"{f}.frame",
                    f"frame {frame} is not flown (use 3, relative to home, or 0, AMSL; "
                    "the simulator has no terrain)",
                )
            if alt is None:
                raise PlanError(f"{f}.params[6]", "the altitude must be set")
            point = PlanPoint(f, lat, lon, alt, amsl)
        points.append(point)
        prev = point
    return points

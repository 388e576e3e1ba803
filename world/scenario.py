"""Scenario files: TOML in, validated `Scenario` out, or one clear `ScenarioError`.

A scenario is a built-in name (`paper-static`, `paper-dynamic`: the files in
world/scenarios/) or a path to a .toml file. The schema is the msgspec
structs below; every error names the file and the field, e.g.
`paper.toml: field 'obstacles[1].scale': expected 3 numbers`. Mesh paths are
resolved relative to the scenario file, then among the built-in meshes.

This is the one module of the core that reads files; the geometry, control and
formation modules only see arrays and numbers.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import trimesh

from protocol.frames import Home
from vehicle_sim.core.barriers import SafetyParams
from vehicle_sim.core.params import AttitudeGains, PositionGains, Rates, VehicleParams
from vehicle_sim.core.rotation import Vec3
from vehicle_sim.core.vehicle import Disturbance
from vehicle_sim.formation.law import PROFILES, FormationGains, Zone
from vehicle_sim.formation.topology import Topology, TopologyError
from world.leader import FormationPhase, FormationSchedule, LeaderTrajectory
from world.obstacles import Obstacle, ObstacleMotion, obstacle_from_trimesh
from world.plan import PlanError, parse_plan
from world.route import RouteError, RouteTrajectory, UnloadedRoute

SCENARIO_DIR = Path(__file__).parent / "scenarios"
MESH_DIR = Path(__file__).parent / "meshes"
SAFETY_DISTANCE_M = 0.7
"""The separation every pair of vehicles must keep (the paper's requirement,
paper-notes): the plots' and the browser view's line, and a metric."""
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".glb", ".gltf", ".off")

Triple = tuple[float, float, float]


class ScenarioError(Exception):
    """A scenario or mesh file that cannot be used; the message names file and field."""

    def __init__(self, path: Path | str, field: str, message: str) -> None:
        self.path, self.field = str(path), field
        where = f"field '{field}': " if field else ""
        super().__init__(f"{path}: {where}{message}")


class _Struct(msgspec.Struct, forbid_unknown_fields=True):
    pass


class LeaderSpec(_Struct):
    """Either the sine trajectory (the first five keys) or a QGroundControl
    route (`plan`, with `speed_mps` and `accel_max_mps2`)."""

    start_enu_m: Triple | None = None
    velocity_enu_mps: Triple | None = None
    sine_amplitude_enu_m: Triple | None = None
    sine_omega_radps: Triple | None = None
    sine_phase_rad: Triple | None = None
    plan: str | None = None
    """A QGroundControl .plan file, relative to the scenario file (world.plan)."""
    speed_mps: float | None = None
    """Speed along the plan's route; default the plan's mission.hoverSpeed."""
    accel_max_mps2: float | None = None
    """Bound of the route's accelerations (start, corners, end); default 0.5."""


SINE_KEYS = (
    "start_enu_m",
    "velocity_enu_mps",
    "sine_amplitude_enu_m",
    "sine_omega_radps",
    "sine_phase_rad",
)
ROUTE_KEYS = ("speed_mps", "accel_max_mps2")
ROUTE_ACCEL_MAX_MPS2 = 0.5
ROUTE_SPEED_MPS = 1.0
"""The route's speed when neither the scenario nor the plan gives one."""


class VehicleSpec(_Struct):
    initial_enu_m: Triple
    yaw_rad: float = 0.0


class PhaseSpec(_Struct):
    start_s: float
    offsets_enu_m: list[Triple]


class TopologySpec(_Struct):
    leader_weights: list[float]
    adjacency: list[list[float]]


class GainsSpec(_Struct):
    beta: float | None = None
    vehicle_gain_mps2: float | None = None
    obstacle_gain_mps2: float | None = None
    vehicle_zone_m: tuple[float, float] | None = None
    obstacle_zone_m: tuple[float, float] | None = None
    profile: str | None = None
    accel_max_mps2: float | None = None
    speed_max_mps: float | None = None
    leader_feedforward: bool | None = None
    apf_gain: float | None = None
    apf_influence_m: float | None = None
    apf_rho_min_m: float | None = None


class DisturbanceSpec(_Struct):
    acc_amplitude_mps2: Triple = (0.0, 0.0, 0.0)
    ang_amplitude_radps2: Triple = (0.0, 0.0, 0.0)
    omega_radps: float = 0.1


class ObstacleSpec(_Struct):
    name: str
    mesh: str
    position_enu_m: Triple
    scale: Triple = (1.0, 1.0, 1.0)
    mesh_offset_m: Triple = (0.0, 0.0, 0.0)
    """Where the (scaled) mesh sits relative to the trajectory point, body frame."""
    velocity_enu_mps: Triple = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0


class ScenarioSpec(_Struct):
    name: str
    duration_s: float
    leader: LeaderSpec
    vehicles: list[VehicleSpec]
    formation: list[PhaseSpec]
    topology: TopologySpec
    description: str = ""
    gains: GainsSpec = msgspec.field(default_factory=GainsSpec)
    position_gains: dict[str, Any] = {}
    attitude_gains: dict[str, Any] = {}
    rates: dict[str, Any] = {}
    """Overrides of the params dataclasses; `_override` checks each key and type."""
    disturbance: DisturbanceSpec = msgspec.field(default_factory=DisturbanceSpec)
    obstacles: list[ObstacleSpec] = []
    tracking_start_s: float = 15.0
    """Tracking error counts from first assembly, or from here if that is later."""
    paper_results: dict[str, dict[str, float]] = {}
    """The paper's Table 2/3 figures for this scenario, keyed by method."""
    safety: dict[str, float] = {}  # the filter's tuning (numbers: on/off is --safety)
    home: Triple | None = None
    """The fleet's geodetic origin (lat deg, lon deg, alt m); default the plan's
    plannedHomePosition, else protocol.frames.Home()."""


Leader = LeaderTrajectory | RouteTrajectory | UnloadedRoute


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs, validated. Obstacles hold their meshes."""

    name: str
    description: str
    source: Path
    duration_s: float
    leader: Leader
    initial_enu_m: tuple[Vec3, ...]
    initial_yaw_rad: tuple[float, ...]
    schedule: FormationSchedule
    topology: Topology
    formation: FormationGains
    vehicle: VehicleParams
    disturbance: Disturbance
    obstacles: tuple[Obstacle, ...]
    paper_results: dict[str, dict[str, float]]
    tracking_start_s: float = 15.0
    home: Home = field(default_factory=Home)
    """The geodetic origin of the fleet's ENU frame (`swarm-sitl launch` gives
    it to every vehicle as --home)."""
    safety: SafetyParams = field(default_factory=SafetyParams)  # the [safety] table

    @property
    def n_vehicles(self) -> int:
        return len(self.initial_enu_m)


def builtin_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def resolve_scenario_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    builtin = SCENARIO_DIR / f"{name_or_path}.toml"
    if builtin.exists():
        return builtin
    raise ScenarioError(
        name_or_path,
        "",
        f"no such scenario file or built-in name (built-ins: {', '.join(builtin_scenarios())})",
    )


def load_scenario(name_or_path: str) -> Scenario:
    """Parse, validate and build a scenario; raises ScenarioError naming file and field."""
    path = resolve_scenario_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(path, "", "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(path, "", f"cannot read: {exc}") from None
    return load_scenario_text(text, path)


def load_scenario_text(text: str, path: Path, with_obstacles: bool = True) -> Scenario:
    """The same from TOML text. Without obstacles no mesh or plan file is read: a
    vehicle process gets the scenario text, the meshes and the leader over zenoh
    (its leader is then an UnloadedRoute if the scenario names a plan)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, "", f"not valid TOML: {exc}") from None
    try:
        spec = msgspec.convert(raw, ScenarioSpec)
    except msgspec.ValidationError as exc:
        msg, _, where = str(exc).partition(" - at `$")
        field = where.rstrip("`").lstrip(".") if where else ""
        raise ScenarioError(path, field, msg) from None
    return _build(spec, path, with_obstacles)


def _finite(path: Path, field: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise ScenarioError(path, field, "must be a finite number")


def _build(spec: ScenarioSpec, path: Path, with_obstacles: bool = True) -> Scenario:
    n = len(spec.vehicles)
    if n == 0:
        raise ScenarioError(path, "vehicles", "at least one vehicle is needed")
    if not (spec.duration_s > 0.0 and math.isfinite(spec.duration_s)):
        raise ScenarioError(path, "duration_s", "must be a positive, finite number of seconds")
    _finite(path, "tracking_start_s", spec.tracking_start_s)
    for i, v in enumerate(spec.vehicles):
        _finite(path, f"vehicles[{i}].initial_enu_m", *v.initial_enu_m, v.yaw_rad)
        if v.initial_enu_m[2] < 0.0:
            raise ScenarioError(path, f"vehicles[{i}].initial_enu_m", "z must be >= 0 (the ground)")
    if not spec.formation:
        raise ScenarioError(path, "formation", "at least one formation phase is needed")
    for k, ph in enumerate(spec.formation):
        _finite(path, f"formation[{k}].start_s", ph.start_s)
        if len(ph.offsets_enu_m) != n:
            raise ScenarioError(
                path,
                f"formation[{k}].offsets_enu_m",
                f"needs {n} offsets, one per vehicle, got {len(ph.offsets_enu_m)}",
            )
        for i, off in enumerate(ph.offsets_enu_m):
            _finite(path, f"formation[{k}].offsets_enu_m[{i}]", *off)
    try:
        schedule = FormationSchedule(
            tuple(FormationPhase(p.start_s, tuple(p.offsets_enu_m)) for p in spec.formation)
        )
    except ValueError as exc:
        raise ScenarioError(path, "formation", str(exc)) from None
    if len(spec.topology.leader_weights) != n:
        raise ScenarioError(path, "topology.leader_weights", f"needs {n} weights, one per vehicle")
    try:
        topology = Topology(
            tuple(spec.topology.leader_weights), tuple(tuple(r) for r in spec.topology.adjacency)
        )
    except TopologyError as exc:
        raise ScenarioError(path, "topology", str(exc)) from None
    leader, home = _leader(spec, path, with_obstacles)
    formation = _formation_gains(spec.gains, path)
    vehicle = VehicleParams(
        position=_override(PositionGains(), spec.position_gains, path, "position_gains"),
        attitude=_override(AttitudeGains(), spec.attitude_gains, path, "attitude_gains"),
        rates=_override(Rates(), spec.rates, path, "rates"),
    )
    try:
        _ = vehicle.rates.substeps
    except ValueError as exc:
        raise ScenarioError(path, "rates", str(exc)) from None
    if vehicle.rates.integrator not in ("rk4", "semi_implicit_euler"):
        raise ScenarioError(path, "rates.integrator", "must be 'rk4' or 'semi_implicit_euler'")
    d = spec.disturbance
    _finite(path, "disturbance", *d.acc_amplitude_mps2, *d.ang_amplitude_radps2, d.omega_radps)
    disturbance = Disturbance(d.acc_amplitude_mps2, d.ang_amplitude_radps2, d.omega_radps)
    obstacles = (
        tuple(_obstacle(o, i, path) for i, o in enumerate(spec.obstacles)) if with_obstacles else ()
    )
    names = [o.name for o in obstacles]
    if len(set(names)) != len(names):
        raise ScenarioError(path, "obstacles", "obstacle names must be unique")
    return Scenario(
        spec.name,
        spec.description,
        path,
        spec.duration_s,
        leader,
        tuple(v.initial_enu_m for v in spec.vehicles),
        tuple(v.yaw_rad for v in spec.vehicles),
        schedule,
        topology,
        formation,
        vehicle,
        disturbance,
        obstacles,
        dict(spec.paper_results),
        spec.tracking_start_s,
        home,
        _override(SafetyParams(), spec.safety, path, "safety"),
    )


def _home(spec: ScenarioSpec, path: Path) -> Home | None:
    if spec.home is None:
        return None
    _finite(path, "home", *spec.home)
    try:
        return Home(*spec.home)
    except ValueError as exc:
        raise ScenarioError(path, "home", str(exc)) from None


def _leader(spec: ScenarioSpec, path: Path, with_files: bool) -> tuple[Leader, Home]:
    """The leader (sine or route) and the fleet's home."""
    lead = spec.leader
    home = _home(spec, path)
    if lead.plan is None:
        for key in ROUTE_KEYS:
            if getattr(lead, key) is not None:
                raise ScenarioError(path, f"leader.{key}", "is a key of a route: needs leader.plan")
        sine = {k: getattr(lead, k) for k in SINE_KEYS if getattr(lead, k) is not None}
        for value in sine.values():
            _finite(path, "leader", *value)
        zero = (0.0, 0.0, 0.0)
        base = LeaderTrajectory((0.0, 0.0, 2.0), zero, zero, zero, zero)
        return replace(base, **sine), home or Home()
    given = [k for k in SINE_KEYS if getattr(lead, k) is not None]
    if given:
        raise ScenarioError(
            path,
            "leader.plan",
            f"a route and the sine keys ({', '.join(given)}) exclude each other",
        )
    for key in ROUTE_KEYS:
        value = getattr(lead, key)
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise ScenarioError(path, f"leader.{key}", "must be a positive, finite number")
    if not with_files:
        return UnloadedRoute(lead.plan), home or Home()
    plan_path = path.parent / lead.plan
    try:
        text = plan_path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(path, "leader.plan", f"no such file: {plan_path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(plan_path, "", f"cannot read: {exc}") from None
    try:
        plan = parse_plan(text)
        origin = home or plan.home
        points = plan.points_enu_m(origin)
    except PlanError as exc:
        raise ScenarioError(plan_path, exc.field, str(exc).removeprefix(f"{exc.field}: ")) from None
    speed = lead.speed_mps or plan.hover_speed_mps or ROUTE_SPEED_MPS
    accel = lead.accel_max_mps2 or ROUTE_ACCEL_MAX_MPS2
    try:
        route = RouteTrajectory.build(points, speed, accel)
    except RouteError as exc:
        raise ScenarioError(plan_path, plan.points[exc.index].field, str(exc)) from None
    return route, origin


def _formation_gains(g: GainsSpec, path: Path) -> FormationGains:
    base = FormationGains()
    kw: dict[str, Any] = {}
    for name in GainsSpec.__struct_fields__:
        value = getattr(g, name)
        if value is None:
            continue
        field = f"gains.{name}"
        if name in ("vehicle_zone_m", "obstacle_zone_m"):
            _finite(path, field, *value)
            try:
                kw[name.removesuffix("_m")] = Zone(value[0], value[1])
            except ValueError as exc:
                raise ScenarioError(path, field, str(exc)) from None
        elif name == "profile":
            if value not in PROFILES:
                raise ScenarioError(path, field, f"must be one of {', '.join(PROFILES)}")
            kw[name] = value
        elif isinstance(value, bool):
            kw[name] = value
        else:
            _finite(path, field, value)
            if value < 0.0:
                raise ScenarioError(path, field, "must be >= 0")
            kw[name] = float(value)
    return replace(base, **kw)


def _override(base: Any, values: dict[str, Any], path: Path, section: str) -> Any:
    known = {f.name: f for f in fields(base)}
    kw: dict[str, Any] = {}
    for key, value in values.items():
        if key not in known:
            raise ScenarioError(
                path, f"{section}.{key}", f"unknown field (known: {', '.join(known)})"
            )
        current = getattr(base, key)
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise ScenarioError(path, f"{section}.{key}", "must be true or false")
        elif isinstance(current, str):
            if not isinstance(value, str):
                raise ScenarioError(path, f"{section}.{key}", "must be a string")
        else:
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise ScenarioError(path, f"{section}.{key}", "must be a finite number")
            if value <= 0.0:
                raise ScenarioError(path, f"{section}.{key}", "must be > 0")
            value = float(value)
        kw[key] = value
    return replace(base, **kw)


def resolve_mesh_path(mesh: str, scenario_path: Path) -> Path:
    candidate = scenario_path.parent / mesh
    if candidate.exists():
        return candidate
    builtin = MESH_DIR / mesh
    if builtin.exists():
        return builtin
    return candidate


def load_mesh_file(path: Path, field: str = "mesh") -> trimesh.Trimesh:
    """Load one mesh file with trimesh; ScenarioError (file + field) if unusable."""
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ScenarioError(
            path, field, f"unsupported mesh format (use {', '.join(MESH_SUFFIXES)})"
        )
    if not path.exists():
        raise ScenarioError(path, field, "mesh file not found")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many types for broken files
        raise ScenarioError(path, field, f"cannot read mesh: {exc}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ScenarioError(path, field, "file holds no triangles")
    if not np.isfinite(mesh.vertices).all():
        raise ScenarioError(path, field, "mesh has non-finite vertex coordinates")
    return mesh


def _obstacle(o: ObstacleSpec, i: int, path: Path) -> Obstacle:
    field = f"obstacles[{i}]"
    _finite(
        path,
        field,
        *o.position_enu_m,
        *o.scale,
        *o.mesh_offset_m,
        *o.velocity_enu_mps,
        o.yaw_rad,
        o.yaw_rate_radps,
    )
    if min(o.scale) <= 0.0:
        raise ScenarioError(path, f"{field}.scale", "every scale factor must be > 0")
    mesh_path = resolve_mesh_path(o.mesh, path)
    mesh = load_mesh_file(mesh_path, f"{field}.mesh")
    if any(o.mesh_offset_m):
        mesh = mesh.copy()
        mesh.vertices = mesh.vertices * np.asarray(o.scale) + np.asarray(o.mesh_offset_m)
        scale: Triple = (1.0, 1.0, 1.0)
    else:
        scale = o.scale
    motion = ObstacleMotion(o.position_enu_m, o.velocity_enu_mps, o.yaw_rad, o.yaw_rate_radps)
    try:
        return obstacle_from_trimesh(o.name, mesh, motion, scale).prepared()
    except ValueError as exc:
        raise ScenarioError(mesh_path, f"{field}.mesh", str(exc)) from None

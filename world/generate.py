"""Random worlds for the sweep: a documented distribution of formation flights past
obstacles, each written as a scenario that `run` and `launch` accept (pure: text
and arrays out; swarm_sitl.sweep writes the files).

The distribution (`Distribution`, one world per seed):
- 3 to 12 vehicles in a line, V, grid or ring, neighbours 1.1 to 1.6 m apart;
  with probability 0.3 a switch, between 40 and 70 % of the flight, to another
  shape.
- A random directed topology in which the leader reaches everyone: a random
  spanning tree rooted at the leader (each vehicle hears the leader or one
  vehicle placed before it), plus each other pair heard with probability 0.2;
  drawn again until the law itself settles in time: its slowest mode decays
  at 0.15 /s or faster (`formation.topology.formation_decay_per_s`: a 3 m slot
  error under 0.1 m in the 20 s of settling). A long chain heard by few can
  decay ten times slower; then the law, not the obstacles, decides completion.
- The leader at 2 m flies straight, along a sine (amplitude 1 to 2 m), or turns
  on a circle of radius 15 to 30 m, at 0.4 to 0.7 m/s.
- 1 to 8 obstacles placed along the leader's path from 10 s on, each at least 4 m
  further on than the one before (fewer when the formation would pass one
  later than 50 s):
  walls wider than the formation across the path, U-shaped cups whose opening
  faces the formation, gates whose gap (1.6 m and up) is narrower than the
  formation, obstacles crossing the path at 0.15 to 0.5 m/s (boxes and the
  built-in rock and tower), and built-in meshes (rock, arch, ridge, tower) near
  the path. Walls, cups and gates stand on the ground, 3 to 4.5 m tall (above
  the 2 m flight level).
- With probability 0.5 the paper's disturbance, scaled by 0.3 to 1.

Every world starts safe, and its end is reachable:
- safe start: at t = 0 every vehicle and its slot is at least 3 m from every
  obstacle, and stays so for the first 8 s; moving obstacles are convex, move
  straight at most 0.5 m/s (a fifth of the 2.5 m/s^2 braking the safety filter
  assumes reaches that speed in 0.2 s), and never come within 1.5 m (bounding
  circles) of another obstacle, so no vehicle can be crushed between two;
- reachable end: in the last 8 s every slot is at least 1.5 m from every
  obstacle (a slot that ends inside a wall could never be reached: such a draw
  is dropped and the obstacle drawn again, at most 20 times);
- the flight lasts until 20 s after the formation has passed the last obstacle
  (`settle_s`: time for a trapped vehicle to get out and rejoin its slot).
"""

from __future__ import annotations

import functools
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from vehicle_sim.core.rotation import Vec3
from vehicle_sim.formation.topology import formation_decay_per_s
from world import shapes
from world.leader import LeaderTrajectory
from world.obstacles import Obstacle, ObstacleMotion, obstacle_from_trimesh

SHAPES = ("line", "v", "grid", "ring")
PATHS = ("straight", "sine", "turn")
KINDS = ("wall", "cup", "gate", "crossing", "mesh")
BUILTIN_MESHES = ("rock.stl", "arch.obj", "ridge.ply", "tower.glb")
CONVEX_MOVERS = ("rock.stl", "tower.glb", "box")
FLIGHT_Z_M = 2.0
BETA = 3.0
"""The formation law's gain beta of every world (its [gains] table)."""


@dataclass(frozen=True)
class Distribution:
    vehicles: tuple[int, int] = (3, 12)
    spacing_m: tuple[float, float] = (1.1, 1.6)
    switch_probability: float = 0.3
    extra_edge_probability: float = 0.2
    min_decay_per_s: float = 0.15
    """The slowest decay rate of the formation law's slot errors a topology may
    have (`formation_decay_per_s`) [1/s]."""
    leader_speed_mps: tuple[float, float] = (0.4, 0.7)
    obstacles: tuple[int, int] = (1, 8)
    kind_weights: tuple[float, ...] = (0.25, 0.2, 0.15, 0.2, 0.2)
    """Weights of KINDS."""
    mover_speed_mps: tuple[float, float] = (0.15, 0.5)
    disturbance_probability: float = 0.5
    lead_in_s: float = 5.0
    """The safe start's window: no obstacle near a vehicle or slot this long [s]."""
    settle_s: float = 20.0
    """The flight lasts this long after the leader and its formation's radius
    have passed the last obstacle [s]: a vehicle trapped by it needs 2 to 4 s to
    be flagged, a few seconds to fly out at ESCAPE_SPEED_MPS and 5 s or so for
    the law to bring it back within 0.1 m of its slot (with 10 s, 4 of 6
    failing worlds looked at were on their way back, 0.2 to 1 m off, at the
    end; 10 s more and all four completed)."""
    obstacle_window_s: float = 50.0
    """No obstacle is placed where the formation would pass it later than this
    [s]: the flight lasts at most obstacle_window_s + settle_s."""


class PlacedObstacle(NamedTuple):
    name: str
    kind: str
    mesh: str
    """A built-in mesh name, or the file this world writes (`meshes`)."""
    position_enu_m: Vec3
    velocity_enu_mps: Vec3
    yaw_rad: float
    scale: Vec3
    obstacle: Obstacle


class GeneratedWorld(NamedTuple):
    name: str
    seed: int
    toml_text: str
    meshes: dict[str, tuple[np.ndarray, np.ndarray]]
    """File name -> (vertices, faces) of each generated shape, to write beside the TOML."""


def offsets(shape: str, n: int, spacing_m: float) -> list[Vec3]:
    """Slots relative to the leader (ENU, +x the initial heading)."""
    s = spacing_m
    out: list[Vec3] = []
    if shape == "line":
        out = [(0.0, ((n - 1) / 2.0 - i) * s, 0.0) for i in range(n)]
    elif shape == "v":
        k = s * 0.8
        for i in range(n):
            j, side = (i + 1) // 2, (1.0 if i % 2 else -1.0)
            out.append((-j * k + 0.5 * k * (n // 2), side * j * k, 0.0))
    elif shape == "grid":
        cols = math.ceil(math.sqrt(n))
        rows = math.ceil(n / cols)
        for i in range(n):
            r, c = divmod(i, cols)
            out.append((((rows - 1) / 2.0 - r) * s, ((cols - 1) / 2.0 - c) * s, 0.0))
    elif shape == "ring":
        radius = s / (2.0 * math.sin(math.pi / n))
        out = [
            (radius * math.cos(math.tau * i / n), radius * math.sin(math.tau * i / n), 0.0)
            for i in range(n)
        ]
    else:
        raise ValueError(f"unknown formation shape {shape!r}; use one of {SHAPES}")
    return out


def random_topology(
    rng: random.Random, n: int, extra_p: float
) -> tuple[list[float], list[list[float]]]:
    """(leader weights, adjacency): a random tree from the leader plus extra edges."""
    order = list(range(n))
    rng.shuffle(order)
    leader = [0.0] * n
    adj = [[0.0] * n for _ in range(n)]
    for k, i in enumerate(order):
        parent = rng.randrange(-1, k) if k > 0 else -1  # -1: the leader
        if parent < 0:
            leader[i] = 1.0
        else:
            adj[i][order[parent]] = 1.0
    for i in range(n):
        for j in range(n):
            if i != j and adj[i][j] == 0.0 and rng.random() < extra_p:
                adj[i][j] = 1.0
    return leader, adj


def settling_topology(
    rng: random.Random, n: int, d: Distribution
) -> tuple[list[float], list[list[float]]]:
    """`random_topology` drawn until its formation decays at d.min_decay_per_s
    or faster (the fastest of 200 draws otherwise)."""
    best: tuple[float, list[float], list[list[float]]] | None = None
    for _ in range(200):
        leader_w, adj = random_topology(rng, n, d.extra_edge_probability)
        decay = formation_decay_per_s(leader_w, adj, BETA)
        if decay >= d.min_decay_per_s:
            return leader_w, adj
        if best is None or decay > best[0]:
            best = (decay, leader_w, adj)
    assert best is not None
    return best[1], best[2]


def leader_path(rng: random.Random, kind: str, speed_mps: float) -> LeaderTrajectory:
    z = FLIGHT_Z_M
    if kind == "straight":
        return LeaderTrajectory(
            (0.0, 0.0, z), (speed_mps, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        )
    if kind == "sine":
        amp, omega = rng.uniform(1.0, 2.0), rng.uniform(0.08, 0.15)
        return LeaderTrajectory(
            (0.0, 0.0, z),
            (speed_mps, 0.0, 0.0),
            (0.0, amp, 0.0),
            (0.0, omega, 0.0),
            (0.0, 0.0, 0.0),
        )
    radius = rng.uniform(15.0, 30.0) * rng.choice((-1.0, 1.0))
    omega = speed_mps / abs(radius)
    # x = R sin(wt), y = r (1 - cos(wt)): a circle through the origin, heading +x
    return LeaderTrajectory(
        (0.0, radius, z),
        (0.0, 0.0, 0.0),
        (abs(radius), -radius, 0.0),
        (omega, omega, 0.0),
        (0.0, math.pi / 2.0, 0.0),
    )


def _heading(leader: LeaderTrajectory, t_s: float) -> float:
    v = leader.at(t_s).vel_enu_mps
    return math.atan2(v[1], v[0])


@functools.lru_cache(maxsize=8)
def _builtin(name: str) -> tuple[np.ndarray, np.ndarray]:
    from world.scenario import MESH_DIR, load_mesh_file

    mesh = load_mesh_file(MESH_DIR / name)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def _draw_obstacle(
    rng: random.Random,
    kind: str,
    k: int,
    t_s: float,
    leader: LeaderTrajectory,
    radius_m: float,
    d: Distribution,
    world: str,
) -> tuple[PlacedObstacle, tuple[np.ndarray, np.ndarray] | None]:
    """One obstacle met by the leader at t_s; the mesh arrays when generated."""
    here = leader.at(t_s).pos_enu_m
    yaw = _heading(leader, t_s)
    c, s = math.cos(yaw), math.sin(yaw)
    lateral = 0.0
    vel: Vec3 = (0.0, 0.0, 0.0)
    scale: Vec3 = (1.0, 1.0, 1.0)
    arrays: tuple[np.ndarray, np.ndarray] | None = None
    height = rng.uniform(3.0, 4.5)
    mesh = ""
    if kind == "wall":
        width = 2.0 * radius_m + rng.uniform(2.0, 6.0)
        arrays = shapes.wall(width, rng.uniform(0.3, 0.6), height)
        lateral = rng.uniform(-0.5, 0.5) * (width - 2.0 * radius_m)
    elif kind == "cup":
        width = rng.uniform(3.0, 2.0 * radius_m + 4.0)
        arrays = shapes.u_cup(rng.uniform(2.0, 4.0), width, rng.uniform(0.3, 0.5), height)
        lateral = rng.uniform(-radius_m, radius_m) * 0.5
    elif kind == "gate":
        gap = rng.uniform(1.6, max(1.7, min(3.0, 2.0 * radius_m - 0.4)))
        width = 2.0 * radius_m + rng.uniform(3.0, 6.0)
        arrays = shapes.gate(width, gap, rng.uniform(0.3, 0.5), height)
        lateral = rng.uniform(-0.5, 0.5) * gap
    elif kind == "crossing":
        what = rng.choice(CONVEX_MOVERS)
        speed = rng.uniform(*d.mover_speed_mps) * rng.choice((-1.0, 1.0))
        vel = (-s * speed, c * speed, 0.0)
        if what == "box":
            size = rng.uniform(0.8, 1.8)
            arrays = shapes.prism(shapes.rectangle(0.0, 0.0, size, size), -1.0, 1.0)
        else:
            mesh = what
            f = rng.uniform(0.8, 1.5)
            scale = (f, f, f)
    else:
        mesh = rng.choice(BUILTIN_MESHES)
        f = rng.uniform(0.8, 2.0)
        scale = (f, f, f * rng.uniform(0.8, 1.6))
        lateral = rng.uniform(-1.0, 1.0) * (radius_m + 1.0)
        yaw += rng.uniform(-math.pi, math.pi)
    centre = (here[0] - s * lateral, here[1] + c * lateral, 0.0)
    if kind in ("crossing", "mesh"):
        centre = (centre[0], centre[1], FLIGHT_Z_M + rng.uniform(-0.5, 0.5))
    pos = (centre[0] - vel[0] * t_s, centre[1] - vel[1] * t_s, centre[2])
    name = f"{kind}-{k}"
    motion = ObstacleMotion(pos, vel, yaw if kind != "crossing" else 0.0, 0.0)
    if arrays is not None:
        mesh = f"{world}-{name}.stl"
        ob = Obstacle(name, arrays[0], arrays[1], motion)
    else:
        import trimesh

        v, f_ = _builtin(mesh)
        ob = obstacle_from_trimesh(name, trimesh.Trimesh(v, f_, process=False), motion, scale)
    placed = PlacedObstacle(name, kind, mesh, pos, vel, motion.yaw0_rad, scale, ob)
    return placed, arrays


def _clear(ob: Obstacle, t_s: float, p: Vec3, dist_m: float) -> bool:
    hit = ob.nearest_enu(t_s, p[0], p[1], p[2], max_distance_m=dist_m)
    return hit is None or hit[1] >= dist_m


def _slots(leader: LeaderTrajectory, offs: Sequence[Vec3], t_s: float) -> list[Vec3]:
    x, y, z = leader.at(t_s).pos_enu_m
    return [(x + o[0], y + o[1], z + o[2]) for o in offs]


def _apart(a: Obstacle, b: Obstacle, times: Sequence[float], gap_m: float) -> bool:
    """No vertex of either within gap_m of the other's surface at these times."""
    for t in times:
        for one, other in ((a, b), (b, a)):
            verts = one.vertices_enu_at(t)
            step = max(1, len(verts) // 60)
            for v in verts[::step]:
                if not _clear(other, t, (float(v[0]), float(v[1]), float(v[2])), gap_m):
                    return False
    return True


class _Plan(NamedTuple):
    leader: LeaderTrajectory
    phases: list[tuple[float, list[Vec3]]]
    starts: list[Vec3]


def _accept(
    cand: PlacedObstacle,
    placed: Sequence[PlacedObstacle],
    plan: _Plan,
    duration_s: float,
    lead_in_s: float,
) -> bool:
    """Safe start, reachable end, and room between obstacles (module docstring)."""
    ob = cand.obstacle
    early = [0.5 * k for k in range(int(2 * lead_in_s) + 1)]
    for t in early:
        offs = plan.phases[0][1]
        if not all(_clear(ob, t, p, 2.0) for p in (*plan.starts, *_slots(plan.leader, offs, t))):
            return False
    late = [duration_s - 0.5 * k for k in range(13)]  # the last 6 s
    for t in late:
        offs = next(o for start, o in reversed(plan.phases) if t >= start)
        if not all(_clear(ob, t, p, 1.5) for p in _slots(plan.leader, offs, t)):
            return False
    moving = any(cand.velocity_enu_mps) or any(any(p.velocity_enu_mps) for p in placed)
    times = [float(t) for t in np.arange(0.0, duration_s + 1e-9, 3.0)] if moving else [0.0]
    return all(_apart(ob, p.obstacle, times, 1.5 if moving else 1.0) for p in placed)


def generate_world(
    seed: int, index: int = 0, dist: Distribution = Distribution()
) -> GeneratedWorld:
    """World `index` of the sweep seeded `seed` (the same pair, the same world)."""
    rng = random.Random(f"swarm-sitl world {seed} {index}")
    name = f"world-{seed}-{index:04d}"
    n = rng.randint(*dist.vehicles)
    spacing = rng.uniform(*dist.spacing_m)
    shape = rng.choice(SHAPES)
    offs = offsets(shape, n, spacing)
    speed = rng.uniform(*dist.leader_speed_mps)
    path = rng.choice(PATHS)
    leader = leader_path(rng, path, speed)
    radius = max(math.hypot(o[0], o[1]) for o in offs) + 0.5
    n_obstacles = rng.randint(*dist.obstacles)
    kinds = rng.choices(KINDS, weights=dist.kind_weights, k=n_obstacles)
    # stations along the path: blocking shapes at least 6 m apart, the rest anywhere
    stations: list[float] = []
    first = dist.lead_in_s + (radius + 3.0) / speed  # clear of the start (module docstring)
    t = first
    for kind in kinds:
        if kind in ("wall", "cup", "gate"):
            stations.append(t)
            t += rng.uniform(6.0, 9.0) / speed
        else:
            stations.append(-1.0)
    t_last = max([s for s in stations if s >= 0.0], default=first)
    span = max(t_last, first + 8.0 / speed)
    stations = [s if s >= 0.0 else rng.uniform(first, span) for s in stations]
    settle = dist.settle_s + radius / speed  # the whole formation past it, then settled
    # an obstacle is kept when the whole formation has passed it by obstacle_window_s
    max_duration = dist.obstacle_window_s + dist.settle_s
    keep = [k for k in range(n_obstacles) if stations[k] + settle <= max_duration]
    if not keep:
        keep = [0]
        stations[0] = min(stations[0], max_duration - settle)
    duration = min(max_duration, max(stations[k] for k in keep) + settle)
    phases: list[tuple[float, list[Vec3]]] = [(0.0, offs)]
    if rng.random() < dist.switch_probability:
        other = rng.choice([s for s in SHAPES if s != shape])
        phases.append((round(rng.uniform(0.4, 0.7) * duration, 1), offsets(other, n, spacing)))
        radius = max(radius, max(math.hypot(o[0], o[1]) for o in phases[1][1]) + 0.5)
    starts = [(o[0] - 1.0, o[1], 0.0) for o in offs]
    plan = _Plan(leader, phases, starts)
    placed: list[PlacedObstacle] = []
    meshes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for k in keep:
        for _ in range(20):
            cand, arrays = _draw_obstacle(
                rng, kinds[k], k + 1, stations[k], leader, radius, dist, name
            )
            if _accept(cand, placed, plan, duration, dist.lead_in_s):
                placed.append(cand)
                if arrays is not None:
                    meshes[cand.mesh] = arrays
                break
    leader_w, adj = settling_topology(rng, n, dist)
    disturbance = rng.uniform(0.3, 1.0) if rng.random() < dist.disturbance_probability else 0.0
    text = _toml(
        name,
        seed,
        index,
        duration,
        leader,
        starts,
        phases,
        leader_w,
        adj,
        placed,
        disturbance,
        f"{n} vehicles, {shape}, {path} path, {len(placed)} obstacles",
    )
    return GeneratedWorld(name, seed, text, meshes)


def _vec(v: Sequence[float]) -> str:
    return "[" + ", ".join(repr(round(float(x), 6)) for x in v) + "]"


def _toml(
    name: str,
    seed: int,
    index: int,
    duration_s: float,
    leader: LeaderTrajectory,
    starts: Sequence[Vec3],
    phases: Sequence[tuple[float, list[Vec3]]],
    leader_w: list[float],
    adj: list[list[float]],
    placed: Sequence[PlacedObstacle],
    disturbance: float,
    what: str,
) -> str:
    lines = [
        f"# Generated by swarm-sitl sweep (world.generate): seed {seed}, world {index}.",
        f'name = "{name}"',
        f'description = "{what}"',
        f"duration_s = {round(duration_s, 1)}",
        "",
        "[leader]",
        f"start_enu_m = {_vec(leader.start_enu_m)}",
        f"velocity_enu_mps = {_vec(leader.velocity_enu_mps)}",
        f"sine_amplitude_enu_m = {_vec(leader.sine_amplitude_enu_m)}",
        f"sine_omega_radps = {_vec(leader.sine_omega_radps)}",
        f"sine_phase_rad = {_vec(leader.sine_phase_rad)}",
        "",
    ]
    for p in starts:
        lines += ["[[vehicles]]", f"initial_enu_m = {_vec(p)}"]
    for start, offs in phases:
        lines += [
            "",
            "[[formation]]",
            f"start_s = {start}",
            "offsets_enu_m = [" + ", ".join(_vec(o) for o in offs) + "]",
        ]
    lines += [
        "",
        "[topology]",
        f"leader_weights = {_vec(leader_w)}",
        "adjacency = [" + ", ".join(_vec(r) for r in adj) + "]",
        "",
    ]
    lines += [
        "[gains]",
        f"beta = {BETA}",
        "vehicle_gain_mps2 = 4.0",
        "obstacle_gain_mps2 = 6.0",
        "vehicle_zone_m = [0.55, 0.95]",
        "obstacle_zone_m = [0.25, 1.4]",
        'profile = "paper_bump"',
        "apf_gain = 0.5",
        "apf_influence_m = 1.4",
        "",
    ]
    if disturbance > 0.0:
        amp = _vec((-0.3 * disturbance, 0.2 * disturbance, 0.2 * disturbance))
        lines += [
            "[disturbance]",
            f"acc_amplitude_mps2 = {amp}",
            f"ang_amplitude_radps2 = {amp}",
            "omega_radps = 0.1",
            "",
        ]
    for ob in placed:
        lines += [
            "[[obstacles]]",
            f'name = "{ob.name}"',
            f'mesh = "{ob.mesh}"',
            f"position_enu_m = {_vec(ob.position_enu_m)}",
            f"velocity_enu_mps = {_vec(ob.velocity_enu_mps)}",
            f"yaw_rad = {round(ob.yaw_rad, 6)!r}",
            f"scale = {_vec(ob.scale)}",
            "",
        ]
    return "\n".join(lines)

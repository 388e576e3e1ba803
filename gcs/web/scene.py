"""The 3D scene of the browser view (viser), shared by the live ground station
(gcs/web/view.py) and the replay of a recorded run (swarm_sitl/replay.py).

World frame ENU, z up, metres; quaternions `q_wxyz` body (FLU) to world, the
order viser uses too. One `SceneFrame` (arrays, one row per vehicle) is drawn
per update round with a handful of messages whatever the fleet size: every
vehicle is one instance of one batched mesh (`/fleet/vehicles`), the trails,
the communication graph and the slots are one node each, and the vehicle zones
are two more batched meshes. Obstacles are one mesh node each
(`/obstacles/<name>`) with their zones as children, so moving an obstacle
moves its zones.

Scene nodes (names are part of the interface: the tests read them):
`/ground`, `/fleet/vehicles`, `/fleet/trails`, `/fleet/leader`, `/fleet/slots`,
`/fleet/graph`, `/fleet/zones/prohibited`, `/fleet/zones/avoidance`,
`/obstacles/<name>`, `/obstacles/<name>/prohibited`, `/obstacles/<name>/avoidance`.

Vehicle models are drawn `MODEL_SPAN_M` across (the simulated airframe is
0.12 m across, too small to see in a 60 m scene); the slots are grey dots. A vehicle closer than the
safety distance (0.7 m) to another, or closer than its contact distance
(`body_radius_m`) to an obstacle surface, is drawn red and larger in the same
round its telemetry shows it; inside an obstacle's prohibited zone, orange; held
by its safety filter in a concave trap (FORM_AVD's trapped bit), violet.
Obstacle zones are drawn by pushing each vertex out along its normal: an
approximation of the true offset surface (exact for spheres).
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
import viser

from world.obstacles import MeshDistance

MODEL_SPAN_M = 0.4
ALERT_RGB = (230, 20, 20)
WARN_RGB = (255, 140, 0)
TRAPPED_RGB = (150, 40, 220)
"""A vehicle its safety filter holds in a concave trap (violet)."""
BACKGROUND_RGB = (255, 255, 255)
LEADER_RGB = (230, 170, 0)
SLOT_RGB = (150, 150, 150)
OBSTACLE_RGB = (150, 135, 120)
ALERT_SCALE = 1.6


def vehicle_colours(n: int) -> np.ndarray:
    """(n, 3) uint8: evenly spaced hues, red left out (red means alert)."""
    out = np.zeros((n, 3), dtype=np.uint8)
    for i in range(n):
        hue = 0.08 + 0.8 * ((i * 0.618034) % 1.0)  # golden-ratio steps over 0.08..0.88
        r, g, b = colorsys.hsv_to_rgb(hue, 0.85, 0.85)
        out[i] = (round(r * 255), round(g * 255), round(b * 255))
    return out


def hex_colour(rgb: Sequence[int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(int(c) for c in rgb))


def yaw_wxyz(yaw_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0))


def _box(
    centre: Sequence[float], size: Sequence[float], yaw_rad: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    m = trimesh.creation.box(extents=size)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(m.vertices) @ rot.T + np.asarray(centre), np.asarray(m.faces)


def _disc(
    centre: Sequence[float], radius_m: float, height_m: float
) -> tuple[np.ndarray, np.ndarray]:
    m = trimesh.creation.cylinder(radius=radius_m, height=height_m, sections=10)
    return np.asarray(m.vertices) + np.asarray(centre), np.asarray(m.faces)


def quadrotor_mesh(span_m: float = MODEL_SPAN_M) -> tuple[np.ndarray, np.ndarray]:
    """A low-poly "X" quadrotor in body FLU (x forward), `span_m` rotor tip to tip:
    two arms, a body, four rotor discs and a nose pointing along +x."""
    arm = span_m * 0.72
    rotor_r = span_m * 0.14
    tip = (arm / 2.0) / math.sqrt(2.0)
    parts = [
        _box((0, 0, 0), (arm, span_m * 0.06, span_m * 0.03), math.pi / 4),
        _box((0, 0, 0), (arm, span_m * 0.06, span_m * 0.03), -math.pi / 4),
        _box((0, 0, 0), (span_m * 0.22, span_m * 0.16, span_m * 0.08)),
        _box((span_m * 0.16, 0, 0), (span_m * 0.14, span_m * 0.05, span_m * 0.05)),
    ]
    parts += [
        _disc((sx * tip, sy * tip, span_m * 0.03), rotor_r, span_m * 0.015)
        for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1))
    ]
    verts, faces, base = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + base)
        base += len(v)
    return np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.uint32)


def sphere_mesh(radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    m = trimesh.creation.icosphere(subdivisions=2, radius=radius_m)
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.uint32)


def offset_mesh(vertices_m: np.ndarray, faces: np.ndarray, offset_m: float) -> np.ndarray:
    """Vertices pushed out by offset_m along the vertex normals (an approximate
    offset surface, for drawing zones)."""
    mesh = trimesh.Trimesh(vertices_m, faces, process=False)
    return np.asarray(vertices_m + offset_m * mesh.vertex_normals, dtype=np.float32)


@dataclass(frozen=True)
class SceneObstacle:
    name: str
    vertices_m: np.ndarray
    """Body frame, metres (placed by the pose: position ENU, yaw about +z)."""
    faces: np.ndarray
    moving: bool


@dataclass(frozen=True)
class SceneFrame:
    """What one update round draws. N vehicles, M obstacles, K trail points."""

    t_s: float
    pos_enu_m: np.ndarray
    """(N, 3); a NaN row: nothing received from that vehicle yet (not drawn)."""
    q_wxyz: np.ndarray
    """(N, 4) body FLU to world ENU."""
    leader_enu_m: np.ndarray
    """(3,) virtual leader."""
    slot_enu_m: np.ndarray
    """(N, 3) formation slots x0 + l_i."""
    obstacle_pos_enu_m: np.ndarray
    """(M, 3)."""
    obstacle_yaw_rad: np.ndarray
    """(M,)."""
    alert: np.ndarray
    """(N,) int: 0 fine, 1 inside an obstacle's prohibited zone, 2 separation
    below the safety distance or obstacle contact, 3 trapped (and none of those)."""
    trail_enu_m: np.ndarray
    """(N, K, 3) oldest first, newest last (NaN: no point yet)."""


class ObstacleProbe:
    """Signed distance from vehicle centres to every obstacle surface, with the
    bounding-sphere test first (most queries never reach the mesh)."""

    def __init__(self, obstacles: Sequence[SceneObstacle]) -> None:
        self.queries = [MeshDistance(o.vertices_m, o.faces) for o in obstacles]
        self.radii_m = [float(np.linalg.norm(o.vertices_m, axis=1).max()) for o in obstacles]

    def clearance_m(
        self,
        pos_enu_m: np.ndarray,
        obs_pos_enu_m: np.ndarray,
        obs_yaw_rad: np.ndarray,
        reach_m: float,
    ) -> np.ndarray:
        """(N,) smallest signed distance to any obstacle; inf when every surface is
        provably farther than reach_m."""
        out = np.full(len(pos_enu_m), np.inf)
        for k, query in enumerate(self.queries):
            rel = pos_enu_m - obs_pos_enu_m[k]
            near = np.einsum("ij,ij->i", rel, rel) <= (self.radii_m[k] + reach_m) ** 2
            if not near.any():
                continue
            c, s = math.cos(obs_yaw_rad[k]), math.sin(obs_yaw_rad[k])
            for i in np.flatnonzero(near):
                dx, dy, dz = rel[i]
                _, d = query.nearest(c * dx + s * dy, c * dy - s * dx, dz)
                out[i] = min(out[i], d)
        return out


def separation_m(pos_enu_m: np.ndarray) -> np.ndarray:
    """(N,) distance from each vehicle to its nearest other vehicle (inf if none;
    NaN rows never count)."""
    n = len(pos_enu_m)
    if n < 2:
        return np.full(n, np.inf)
    d = np.linalg.norm(pos_enu_m[:, None, :] - pos_enu_m[None, :, :], axis=2)
    d[np.isnan(d)] = np.inf
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def alert_levels(
    nearest_vehicle_m: np.ndarray,
    clearance_m: np.ndarray,
    safety_m: float,
    contact_m: float,
    obstacle_prohibited_m: float,
) -> np.ndarray:
    level = np.zeros(len(nearest_vehicle_m), dtype=np.int64)
    level[clearance_m < obstacle_prohibited_m] = 1
    level[(nearest_vehicle_m < safety_m) | (clearance_m < contact_m)] = 2
    return level


class TrailBuffer:
    """The last `points` positions of each vehicle, one every `period_s` of
    mission time (a time that goes back, as after a replay seek, clears it)."""

    def __init__(self, n: int, points: int = 50, period_s: float = 0.2) -> None:
        self.buf = np.full((n, points, 3), np.nan)
        self.period_s = period_s
        self.last_t_s = -math.inf

    def add(self, t_s: float, pos_enu_m: np.ndarray) -> None:
        if t_s < self.last_t_s:
            self.buf[:] = np.nan
            self.last_t_s = -math.inf
        if t_s - self.last_t_s >= self.period_s:  # a fixed point once a period
            self.buf[:, :-2] = self.buf[:, 1:-1]
            self.buf[:, -2] = pos_enu_m
            self.last_t_s = t_s
        self.buf[:, -1] = pos_enu_m  # the newest point follows the vehicle

    @property
    def points(self) -> np.ndarray:
        return self.buf


def _trail_segments(trail: np.ndarray) -> np.ndarray:
    """(N*(K-1), 2, 3) float32; missing older points collapse onto the oldest known."""
    t = trail.copy()
    n, k, _ = t.shape
    for j in range(k - 2, -1, -1):  # fill each missing point with the next newer one
        miss = np.isnan(t[:, j, 0])
        t[miss, j] = t[miss, j + 1]
    t[np.isnan(t)] = 0.0
    seg = np.stack([t[:, :-1], t[:, 1:]], axis=2)  # (N, K-1, 2, 3)
    return seg.reshape(n * (k - 1), 2, 3).astype(np.float32)


def _trail_colours(colours: np.ndarray, k: int) -> np.ndarray:
    """(N*(K-1), 2, 3) uint8: from the background (oldest) to the vehicle colour."""
    w = np.linspace(0.0, 1.0, k)[None, :, None]  # (1, K, 1)
    bg = np.asarray(BACKGROUND_RGB, dtype=float)
    c = bg + (colours[:, None, :].astype(float) - bg) * w  # (N, K, 3)
    seg = np.stack([c[:, :-1], c[:, 1:]], axis=2)
    return seg.reshape(-1, 2, 3).astype(np.uint8)


class FleetScene:
    """The scene nodes of one fleet and their update (`show`)."""

    def __init__(
        self,
        server: viser.ViserServer,
        n_vehicles: int,
        obstacles: Sequence[SceneObstacle],
        *,
        neighbour_edges: Sequence[tuple[int, int]] = (),
        leader_links: Sequence[int] = (),
        vehicle_zone_m: tuple[float, float] | None = None,
        obstacle_zone_m: tuple[float, float] | None = None,
        trail_points: int = 50,
    ) -> None:
        """neighbour_edges: (j, i) 0-based, vehicle i hears vehicle j; leader_links:
        vehicles that hear the leader; zones: (prohibited r, avoidance R) in metres."""
        self.server = server
        self.n = n_vehicles
        self.colours = vehicle_colours(n_vehicles)
        self.edges = list(neighbour_edges)
        self.leader_links = list(leader_links)
        self.obstacles = list(obstacles)
        sc = server.scene
        sc.set_up_direction("+z")
        sc.world_axes.visible = True
        sc.add_grid(
            "/ground", 200.0, 200.0, plane="xy", cell_size=1.0, section_size=5.0, infinite_grid=True
        )
        self._add_fleet(sc, trail_points)
        self.graph = self._add_graph(sc)
        self.zone_nodes: list[Any] = []  # mesh handles of both kinds
        self.vehicle_zones = self._add_vehicle_zones(sc, vehicle_zone_m)
        self.obstacle_nodes = self._add_obstacles(sc, obstacle_zone_m)
        self.set_zones_visible(False)
        self._obstacles_placed = False
        self.follow = True
        """Keep every browser's camera centred on the leader (orbit and zoom kept)."""
        self.camera_offset_m = np.array([-6.0, -8.0, 7.0])
        self._placed_clients: set[int] = set()

    # --- the scene's nodes, added once ---------------------------------------
    def _add_fleet(self, sc: Any, trail_points: int) -> None:
        """The vehicles (one batched mesh), their trails, the leader and the slots."""
        n = self.n
        verts, faces = quadrotor_mesh()
        self._zero = np.zeros((n, 3), dtype=np.float32)
        self._ident = np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (n, 1))
        self.vehicles = sc.add_batched_meshes_simple(
            "/fleet/vehicles",
            verts,
            faces,
            batched_wxyzs=self._ident,
            batched_positions=self._zero,
            batched_scales=np.zeros(n, dtype=np.float32),
            batched_colors=self.colours,
            lod="off",
        )
        self._shown_colours = self.colours.copy()
        self._shown_scales = np.zeros(n, dtype=np.float32)
        k = trail_points
        self.trails = sc.add_line_segments(
            "/fleet/trails",
            np.zeros((n * (k - 1), 2, 3), dtype=np.float32),
            _trail_colours(self.colours, k),
            thickness=2.0,
            thickness_units="screen",
        )
        self.leader = sc.add_icosphere("/fleet/leader", 0.12, LEADER_RGB, subdivisions=2)
        self.slots = sc.add_point_cloud(
            "/fleet/slots", self._zero, SLOT_RGB, point_size=0.05, point_shape="circle"
        )

    def _add_graph(self, sc: Any) -> Any:
        """The communication graph: one segment per link, light at the sender."""
        n_links = max(len(self.edges) + len(self.leader_links), 1)
        link_rgb = np.zeros((n_links, 2, 3), dtype=np.uint8)
        link_rgb[:, 0] = (170, 200, 255)  # sender end light, receiver end dark
        link_rgb[:, 1] = (20, 60, 160)
        link_rgb[len(self.edges) : len(self.edges) + len(self.leader_links), 0] = LEADER_RGB
        return sc.add_line_segments(
            "/fleet/graph",
            np.zeros((n_links, 2, 3), dtype=np.float32),
            link_rgb,
            thickness=2.5,
            thickness_units="screen",
        )

    def _add_vehicle_zones(
        self, sc: Any, zone_m: tuple[float, float] | None
    ) -> list[viser.BatchedMeshHandle]:
        """A prohibited and an avoidance sphere around every vehicle."""
        zones: list[viser.BatchedMeshHandle] = []
        if zone_m is None:
            return zones
        for label, r, rgb, alpha in (
            ("prohibited", zone_m[0], (230, 60, 60), 0.18),
            ("avoidance", zone_m[1], (240, 200, 40), 0.08),
        ):
            sv, sf = sphere_mesh(r)
            zh = sc.add_batched_meshes_simple(
                f"/fleet/zones/{label}",
                sv,
                sf,
                batched_wxyzs=self._ident,
                batched_positions=self._zero,
                batched_colors=rgb,
                opacity=alpha,
                cast_shadow=False,
                receive_shadow=False,
                lod="off",
            )
            zones.append(zh)
            self.zone_nodes.append(zh)
        return zones

    def _add_obstacles(self, sc: Any, zone_m: tuple[float, float] | None) -> list[Any]:
        """Each obstacle's mesh and, with zone_m, its offset prohibited and avoidance shells."""
        nodes = []
        for ob in self.obstacles:
            nodes.append(
                sc.add_mesh_simple(
                    f"/obstacles/{ob.name}",
                    ob.vertices_m.astype(np.float32),
                    ob.faces.astype(np.uint32),
                    color=OBSTACLE_RGB,
                    flat_shading=True,
                )
            )
            if zone_m is None:
                continue
            for label, r, rgb, alpha in (
                ("prohibited", zone_m[0], (230, 60, 60), 0.15),
                ("avoidance", zone_m[1], (240, 200, 40), 0.07),
            ):
                z = sc.add_mesh_simple(
                    f"/obstacles/{ob.name}/{label}",
                    offset_mesh(ob.vertices_m, ob.faces, r),
                    ob.faces.astype(np.uint32),
                    color=rgb,
                    opacity=alpha,
                    side="double",
                    cast_shadow=False,
                    receive_shadow=False,
                )
                self.zone_nodes.append(z)
        return nodes

    def centre_camera(self, target_enu_m: np.ndarray) -> None:
        """Point new browsers at target; with `follow`, move the open ones along."""
        target = np.asarray(target_enu_m, dtype=np.float64)
        cam = self.server.initial_camera
        cam.look_at = target
        cam.position = target + self.camera_offset_m
        if not self.follow:
            return
        for cid, client in self.server.get_clients().items():
            c = client.camera
            offset = np.asarray(c.position) - np.asarray(c.look_at)
            if cid not in self._placed_clients:  # a new browser: the default view first
                offset = self.camera_offset_m
                self._placed_clients.add(cid)
            c.position = target + offset  # position first, then look_at (viser's order)
            c.look_at = target

    # --- toggles --------------------------------------------------------------
    def set_zones_visible(self, visible: bool) -> None:
        for h in self.zone_nodes:
            h.visible = visible
        self.zones_visible = visible

    def set_graph_visible(self, visible: bool) -> None:
        self.graph.visible = visible

    # --- one update round -----------------------------------------------------
    def show(self, f: SceneFrame) -> None:
        """Draw one frame; every property set here goes out in one batch."""
        have = ~np.isnan(f.pos_enu_m[:, 0])
        pos = np.where(have[:, None], f.pos_enu_m, 0.0).astype(np.float32)
        q = np.where(have[:, None] & ~np.isnan(f.q_wxyz[:, :1]), f.q_wxyz, (1.0, 0, 0, 0))
        colours = self.colours.copy()
        colours[f.alert == 1] = WARN_RGB
        colours[f.alert == 3] = TRAPPED_RGB
        colours[f.alert == 2] = ALERT_RGB
        scales = np.where(have, np.where(f.alert == 2, ALERT_SCALE, 1.0), 0.0).astype(np.float32)
        with self.server.atomic():
            self.vehicles.batched_positions = pos
            self.vehicles.batched_wxyzs = q.astype(np.float32)
            if not np.array_equal(colours, self._shown_colours):
                self.vehicles.batched_colors = colours
                self._shown_colours = colours
            if not np.array_equal(scales, self._shown_scales):
                self.vehicles.batched_scales = scales
                self._shown_scales = scales
            self.trails.points = _trail_segments(f.trail_enu_m)
            self.leader.position = np.asarray(f.leader_enu_m, dtype=np.float64)
            self.slots.points = f.slot_enu_m.astype(np.float32)
            if self.graph.visible:
                self.graph.points = self._graph_points(pos, f.leader_enu_m)
            if self.zones_visible:
                for h in self.vehicle_zones:
                    h.batched_positions = pos
            for k, (ob, node) in enumerate(zip(self.obstacles, self.obstacle_nodes, strict=True)):
                if ob.moving or not self._obstacles_placed:
                    node.position = np.asarray(f.obstacle_pos_enu_m[k], dtype=np.float64)
                    node.wxyz = yaw_wxyz(float(f.obstacle_yaw_rad[k]))
            self._obstacles_placed = True

    def _graph_points(self, pos: np.ndarray, leader: np.ndarray) -> np.ndarray:
        pts = [(pos[j], pos[i]) for j, i in self.edges]
        pts += [(leader, pos[i]) for i in self.leader_links]
        if not pts:
            return np.zeros((1, 2, 3), dtype=np.float32)
        return np.asarray(pts, dtype=np.float32)

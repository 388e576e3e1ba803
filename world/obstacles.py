"""Obstacle geometry: signed distance and nearest surface point on triangle meshes.

Frames. The world frame is ENU (x east, y north, z up), metres. Each obstacle has a
body frame: the mesh frame, rotated by ``yaw_rad`` about +z and then translated to
``pos_enu_m``, so ``p_enu = Rz(yaw) @ p_body + pos_enu_m``. Obstacles only yaw;
there is no roll or pitch.

Sign convention. Signed distance is positive outside the closed mesh, negative
inside and zero on the surface. The mesh must therefore be watertight and
consistently wound; inconsistent winding and inside-out meshes are repaired,
open meshes raise ``ValueError``. Self-intersections are not checked.

Why python-fcl. Measured on this machine (shared notes, performance section 4),
one nearest-point query costs 300-9,000 us with ``trimesh.proximity.closest_point``
(it rebuilds a KD-tree per call), 130-760 us with a cached KD-tree plus rtree, and
8-21 us with an fcl ``BVHModel`` (OBBRSS) against a zero-radius sphere, with exact
results. fcl sees the mesh as a triangle soup, so it gives the unsigned distance
and the nearest triangle (``DistanceResult.b1``). The sign comes from the
angle-weighted pseudo-normal of the closest feature (Baerentzen and Aanaes 2005):
the closest face, edge or vertex of that triangle is classified from the query
point with Ericson's Voronoi-region test, which also gives the exact closest point.

Meshes of at most ``world.triangles.SCAN_MAX_FACES`` faces (the generated walls,
cups, gates and boxes) skip fcl: a compiled scan of every face finds the nearest one
several times faster than python-fcl's call overhead (`swarm-sitl bench core`).

fcl quirks handled here: ``DistanceResult`` keeps the minimum over all calls made
with it, so it is reset before every call; ``nearest_points`` are in each object's
local frame (the sphere side is its centre, hence ``[0, 0, 0]``); when the query
point lies exactly on the surface fcl reports a contact and returns uninitialised
memory as the nearest point and distance (``b1`` stays valid), which is one more
reason to compute the point ourselves from ``b1``.

This module is pure: no file I/O, no sockets, no clock.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import fcl
import numpy as np
import trimesh

from world.nearest import nearest_enu
from world.triangles import SCAN_MAX_FACES, closest_on_face, nearest_scan

Vec3 = tuple[float, float, float]

_FLT_MAX = sys.float_info.max
CONVEX_TOLERANCE_M = 0.02
"""A mesh whose hull lies within this of its surface counts as convex [m]."""


def _validated_mesh(vertices_m: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    """Return a merged, watertight, consistently and outward wound copy, or raise."""
    v = np.asarray(vertices_m, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
        raise ValueError(f"vertices_m must have shape (V>=4, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) < 4 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be an integer array of shape (F>=4, 3), got {f.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("vertices_m contains non-finite values")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError("faces index outside vertices_m")
    # process=True merges duplicated vertices (STL files are triangle soups).
    mesh = trimesh.Trimesh(vertices=v.copy(), faces=f.astype(np.int64), process=True)
    if not mesh.is_watertight:
        raise ValueError(
            "mesh is not watertight: every edge must be shared by exactly two faces for the "
            "signed distance (inside/outside) to be defined; close the holes first "
            "(e.g. trimesh.repair.fill_holes) or use a closed mesh"
        )
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        if not mesh.is_winding_consistent:
            raise ValueError("mesh winding is inconsistent and trimesh could not repair it")
    if mesh.volume < 0.0:
        mesh.invert()  # inside-out (or mirrored by a negative scale): make normals point out
    double_area = np.linalg.norm(mesh.triangles_cross, axis=1)
    extent_m = float(np.max(mesh.extents))
    if np.any(double_area <= 1e-14 * extent_m**2):
        raise ValueError(
            "mesh has degenerate (zero-area) faces, which have no normal; remove them and "
            "re-close the mesh before using it as an obstacle"
        )
    return mesh


def _face_table(mesh: trimesh.Trimesh) -> np.ndarray:
    """Per face: a, ab, ac, ab.ab, ab.ac, ac.ac, face normal, edge pseudo-normals
    (ab, bc, ca) and vertex pseudo-normals (a, b, c): shape (F, 33)."""
    tri = mesh.triangles
    a, ab, ac = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    n_face = np.cross(ab, ac)
    n_face /= np.linalg.norm(n_face, axis=1)[:, None]
    # trimesh orders a face's edges (v0, v1), (v1, v2), (v2, v0); a watertight mesh has
    # exactly two faces per edge, so the edge pseudo-normal is the sum of both normals.
    edge_ids = mesh.faces_unique_edges
    n_edge = np.zeros((len(mesh.edges_unique), 3))
    np.add.at(n_edge, edge_ids.ravel(), np.repeat(n_face, 3, axis=0))
    n_vert = np.zeros((len(mesh.vertices), 3))
    weighted = n_face[:, None, :] * mesh.face_angles[:, :, None]
    np.add.at(n_vert, mesh.faces.ravel(), weighted.reshape(-1, 3))
    dots = np.stack(
        [
            np.einsum("ij,ij->i", ab, ab),
            np.einsum("ij,ij->i", ab, ac),
            np.einsum("ij,ij->i", ac, ac),
        ],
        axis=1,
    )
    table = np.hstack([a, ab, ac, dots, n_face, *n_edge[edge_ids].transpose(1, 0, 2)])
    return np.ascontiguousarray(np.hstack([table, *n_vert[mesh.faces].transpose(1, 0, 2)]))


class MeshDistance:
    """Nearest surface point and signed distance to a closed mesh, in its body frame.

    Not thread-safe: the fcl query objects are reused by every call."""

    scans: bool
    """Whether the nearest face is found by a scan of every face (else fcl)."""

    def __init__(
        self, vertices_m: np.ndarray, faces: np.ndarray, scan: bool | None = None
    ) -> None:
        """`scan`: find the nearest face by scanning every face (world.triangles)
        rather than with fcl's tree; None: for meshes of at most SCAN_MAX_FACES."""
        mesh = _validated_mesh(vertices_m, faces)
        self.vertices_m: np.ndarray = np.array(mesh.vertices, dtype=np.float64)
        self.faces: np.ndarray = np.array(mesh.faces, dtype=np.int64)
        self.vertices_m.flags.writeable = False
        self.faces.flags.writeable = False
        self.volume_m3: float = float(mesh.volume)
        cx, cy, cz = (float(c) for c in mesh.center_mass)
        self.centroid_body_m: Vec3 = (cx, cy, cz)
        self._n_faces = len(self.faces)
        self.scans = self._n_faces <= SCAN_MAX_FACES if scan is None else scan
        lo, hi = self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)
        self.box_lo_m: Vec3 = (float(lo[0]), float(lo[1]), float(lo[2]))
        self.box_hi_m: Vec3 = (float(hi[0]), float(hi[1]), float(hi[2]))
        """The mesh's axis-aligned bounding box in the body frame [m]."""
        self._unbuilt: trimesh.Trimesh | None = mesh
        """The mesh, until the first query builds what queries need (`_build`)."""
        self._rows: list[list[float]] = []
        self._pos = np.zeros(3)

    def _build(self) -> None:
        """The face table and, unless the mesh is scanned, fcl's tree: built by the
        first query, so that a mesh that is never queried (most of the world
        generator's rejected candidates are too far from everything) costs only
        its validation."""
        mesh = self._unbuilt
        if mesh is None:
            return
        # per face, the table's row as Python floats: indexing a list costs a
        # fraction of a numpy row's .tolist() in the per-tick query
        self._rows = _face_table(mesh).tolist()
        if not self.scans:
            bvh = fcl.BVHModel()  # python-fcl's BVHModel is BVHModel<OBBRSS>
            bvh.beginModel(len(self.vertices_m), self._n_faces)
            bvh.addSubModel(self.vertices_m, self.faces)
            bvh.endModel()
            # Both objects are reused across calls; the mesh stays at the identity
            # pose so that fcl's body-frame conventions never matter.
            self._mesh_obj = fcl.CollisionObject(bvh, fcl.Transform())
            self._point_obj = fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform())
            self._request = fcl.DistanceRequest(enable_nearest_points=False)
            self._result = fcl.DistanceResult()
        self._unbuilt = None

    @property
    def n_faces(self) -> int:
        return self._n_faces

    def concavity_depth_m(self, enough_m: float = math.inf) -> float:
        """How far the convex hull's surface reaches away from the mesh [m]: the
        largest distance from the mesh of the hull's face centres and edge
        midpoints (0 for a convex mesh; the depth of a cup's hollow). The hull's
        vertices are mesh vertices, at distance 0, so they are not queried.

        With `enough_m`, the first depth above it is returned (the largest hull
        faces are tried first): enough to tell a concave mesh from a convex one."""
        hull = trimesh.Trimesh(self.vertices_m, self.faces, process=False).convex_hull
        centres = hull.triangles_center[np.argsort(-hull.area_faces, kind="stable")]
        edges = hull.vertices[hull.edges_unique].mean(axis=1)
        depth_m = 0.0
        for p in np.vstack([centres, edges]).tolist():
            depth_m = max(depth_m, abs(self.nearest(p[0], p[1], p[2])[1]))
            if depth_m > enough_m:
                break
        return depth_m

    def nearest_face(self, x: float, y: float, z: float) -> int:
        """Index of a face holding a nearest surface point to body-frame (x, y, z):
        a scan of every face for a small mesh (world.triangles), fcl's tree else."""
        if self._unbuilt is not None:
            self._build()
        if self.scans:
            face = nearest_scan(self._rows, x, y, z)[0]
        else:
            pos = self._pos
            pos[0] = x
            pos[1] = y
            pos[2] = z
            self._point_obj.setTranslation(pos)
            result = self._result
            result.min_distance = _FLT_MAX  # fcl only overwrites a smaller minimum
            result.b1 = -1
            fcl.distance(self._mesh_obj, self._point_obj, self._request, result)
            face = result.b1
        if not 0 <= face < self._n_faces:
            raise RuntimeError(f"no valid nearest triangle to ({x}, {y}, {z}) (face {face})")
        return face

    def nearest(self, x: float, y: float, z: float) -> tuple[Vec3, float]:
        """(nearest surface point, signed distance in m) for body-frame (x, y, z) in m."""
        if self._unbuilt is not None:
            self._build()
        if self.scans:  # the scan has the point already
            face, qx, qy, qz, signed_m = nearest_scan(self._rows, x, y, z)
            if face >= 0:
                return (qx, qy, qz), signed_m
        return self.closest_on_face(self.nearest_face(x, y, z), x, y, z)

    def closest_on_face(self, face: int, x: float, y: float, z: float) -> tuple[Vec3, float]:
        """(closest point of triangle `face`, distance in m, signed by that
        triangle's pseudo-normals) for body-frame (x, y, z). The sign tells inside
        from outside only when `face` holds a nearest point of the whole mesh."""
        if self._unbuilt is not None:
            self._build()
        qx, qy, qz, signed_m = closest_on_face(self._rows[face], x, y, z)
        return (qx, qy, qz), signed_m


def brute_force_nearest(
    vertices_m: np.ndarray, faces: np.ndarray, point_m: np.ndarray
) -> tuple[np.ndarray, float]:
    """Reference for tests: closest point over every triangle (trimesh's vectorised
    Ericson) and sign from the generalized winding number (Van Oosterom and Strackee
    solid angles; about 1 inside, 0 outside). No fcl, no pseudo-normals. Slow."""
    tri = np.asarray(vertices_m, dtype=np.float64)[np.asarray(faces)]
    p = np.asarray(point_m, dtype=np.float64).reshape(3)
    closest = trimesh.triangles.closest_point(tri, np.broadcast_to(p, (len(tri), 3)))
    d2 = np.einsum("ij,ij->i", closest - p, closest - p)
    best = int(np.argmin(d2))
    rel = tri - p
    lengths = np.linalg.norm(rel, axis=2)
    a, b, c = rel[:, 0], rel[:, 1], rel[:, 2]
    la, lb, lc = lengths[:, 0], lengths[:, 1], lengths[:, 2]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    denom = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", b, c) * la
        + np.einsum("ij,ij->i", c, a) * lb
    )
    winding = float(np.sum(np.arctan2(det, denom)) / (2.0 * np.pi))
    dist = float(math.sqrt(d2[best]))
    return closest[best].copy(), (-dist if winding > 0.5 else dist)


@dataclass(frozen=True)
class ObstacleMotion:
    """Constant-velocity translation plus constant yaw rate about +z."""

    pos0_enu_m: Vec3
    vel_enu_mps: Vec3 = (0.0, 0.0, 0.0)
    yaw0_rad: float = 0.0
    yaw_rate_radps: float = 0.0

    still_pose: tuple[Vec3, float] | None = field(
        init=False, default=None, repr=False, compare=False
    )
    """A standing obstacle's one pose (None: it moves)."""

    def __post_init__(self) -> None:
        if not any(self.vel_enu_mps) and self.yaw_rate_radps == 0.0:
            object.__setattr__(self, "still_pose", self.pose_at(0.0))

    def pose_at(self, t_s: float) -> tuple[Vec3, float]:
        """(body origin in ENU m, yaw about +z in rad wrapped to [-pi, pi]) at t_s."""
        if self.still_pose is not None:
            return self.still_pose  # the same as computed: x + 0 * t, remainder(yaw0)
        (x, y, z), (vx, vy, vz) = self.pos0_enu_m, self.vel_enu_mps
        yaw_rad = math.remainder(self.yaw0_rad + self.yaw_rate_radps * t_s, math.tau)
        return (x + vx * t_s, y + vy * t_s, z + vz * t_s), yaw_rad


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A named closed mesh (body frame, m) moving with `motion`.

    After construction `vertices_m` and `faces` hold the validated mesh (duplicate
    vertices merged, winding made consistent and outward), read-only."""

    name: str
    vertices_m: np.ndarray
    faces: np.ndarray
    motion: ObstacleMotion
    distance: MeshDistance = field(init=False, repr=False)
    bounding_radius_m: float = field(init=False)
    centroid_body_m: Vec3 = field(init=False)
    centroid_radius_m: float = field(init=False)
    """Radius of the sphere about the centroid that holds every vertex (APF)."""
    max_surface_speed_mps: float = field(init=False)
    """The fastest any point of the surface moves (translation + yaw) [m/s]."""
    _convex: bool | None = field(init=False, repr=False, default=None)
    """`convex`, once asked (the world generator's candidates never are)."""

    def __post_init__(self) -> None:
        mesh_distance = MeshDistance(self.vertices_m, self.faces)
        radius_m = float(np.max(np.linalg.norm(mesh_distance.vertices_m, axis=1)))
        object.__setattr__(self, "distance", mesh_distance)
        object.__setattr__(self, "vertices_m", mesh_distance.vertices_m)
        object.__setattr__(self, "faces", mesh_distance.faces)
        object.__setattr__(self, "bounding_radius_m", radius_m)
        object.__setattr__(self, "centroid_body_m", mesh_distance.centroid_body_m)
        centred = mesh_distance.vertices_m - np.asarray(mesh_distance.centroid_body_m)
        object.__setattr__(
            self, "centroid_radius_m", float(np.max(np.linalg.norm(centred, axis=1)))
        )
        vx, vy, vz = self.motion.vel_enu_mps
        spin = abs(self.motion.yaw_rate_radps) * radius_m
        object.__setattr__(
            self, "max_surface_speed_mps", math.sqrt(vx * vx + vy * vy + vz * vz) + spin
        )

    @property
    def convex(self) -> bool:
        """Convex within CONVEX_TOLERANCE_M (MeshDistance.concavity_depth_m): its
        nearest point alone bounds it; else the safety filter probes it for more.
        Found on the first call (`prepared`)."""
        convex = self._convex
        if convex is None:
            depth_m = self.distance.concavity_depth_m(enough_m=CONVEX_TOLERANCE_M)
            convex = depth_m <= CONVEX_TOLERANCE_M
            object.__setattr__(self, "_convex", convex)
        return convex

    def prepared(self) -> Obstacle:
        """This obstacle, with what the control tick asks found now (`convex`)."""
        _ = self.convex
        return self

    def pose_at(self, t_s: float) -> tuple[Vec3, float]:
        return self.motion.pose_at(t_s)

    def nearest_enu(
        self, t_s: float, x: float, y: float, z: float, max_distance_m: float = math.inf
    ) -> tuple[Vec3, float] | None:
        """(nearest surface point in ENU m, signed distance in m) for the ENU point
        (x, y, z) at time t_s, or None when the bounding sphere or the body-frame
        bounding box proves the surface is farther than max_distance_m (no fcl call
        then). A result beyond max_distance_m can still be returned when neither
        test can exclude it (world.nearest)."""
        return nearest_enu(
            self.distance, self.motion.pose_at(t_s), self.bounding_radius_m, x, y, z, max_distance_m
        )

    def vertices_enu_at(self, t_s: float) -> np.ndarray:
        """Mesh vertices in ENU m at t_s, shape (V, 3)."""
        (ox, oy, oz), yaw_rad = self.motion.pose_at(t_s)
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return self.vertices_m @ rot.T + np.array([ox, oy, oz])


def obstacle_from_trimesh(
    name: str,
    mesh: trimesh.Trimesh,
    motion: ObstacleMotion,
    scale_xyz: Vec3 = (1.0, 1.0, 1.0),
) -> Obstacle:
    """Obstacle from a trimesh mesh, scaled per body axis (a negative factor mirrors)."""
    scale = np.asarray(scale_xyz, dtype=np.float64)
    if scale.shape != (3,) or not np.all(np.isfinite(scale)) or np.any(scale == 0.0):
        raise ValueError(f"scale_xyz must be three finite non-zero factors, got {scale_xyz}")
    vertices_m = np.asarray(mesh.vertices, dtype=np.float64) * scale
    return Obstacle(name, vertices_m, np.asarray(mesh.faces), motion)

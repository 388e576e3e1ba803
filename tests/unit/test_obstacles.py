"""Tests for world.obstacles: fcl nearest point and signed distance against an
independent brute-force reference (trimesh closest point + winding number), motion
frames, bounding-sphere pruning, mesh validation, and the shipped meshes."""

from __future__ import annotations

import importlib.util
import math
import types
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_sitl.bench.obstacles import bench_scan_vs_tree, generated_shapes
from world import obstacles
from world.obstacles import (
    MeshDistance,
    ObstacleMotion,
    brute_force_nearest,
    obstacle_from_trimesh,
)

REPO = Path(__file__).resolve().parents[2]
MESH_DIR = REPO / "world" / "meshes"
SHIPPED = ["rock.stl", "arch.obj", "ridge.ply", "tower.glb"]
TOL_M = 1e-6


def _load_generator() -> types.ModuleType:
    spec = importlib.util.spec_from_file_location("make_meshes", REPO / "tools" / "make_meshes.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _load(path: Path) -> trimesh.Trimesh:
    mesh = trimesh.load(path, force="mesh")
    assert isinstance(mesh, trimesh.Trimesh)
    return mesh


def _dented_blob(seed: int) -> trimesh.Trimesh:
    """Star-shaped lumpy sphere with one deep dent: non-convex, no self-intersection."""
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=3)
    dirs = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1)[:, None]
    dent = rng.normal(size=3)
    dent /= np.linalg.norm(dent)
    radius = 1.0 - 0.6 * np.exp(-np.sum((dirs - dent) ** 2, axis=1) / 0.25)
    radius *= np.exp(0.1 * np.sin(dirs @ rng.normal(size=(3, 5)) * 3.0).sum(axis=1))
    return trimesh.Trimesh(dirs * radius[:, None] * rng.uniform(0.6, 1.4, 3), sphere.faces)


def _l_prism() -> trimesh.Trimesh:
    """Extruded L (sharp convex and reflex edges), origin inside the corner square."""
    outline = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    tris = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
    mesh = trimesh.creation.extrude_triangulation(outline, tris, height=0.7)
    mesh.apply_translation([-0.5, -0.5, -0.35])
    return mesh


def _spiky_star() -> trimesh.Trimesh:
    """Icosphere with a sharp spike on every face: acute edges and vertices, where a
    face normal alone gives the wrong sign and the pseudo-normals are needed."""
    base = trimesh.creation.icosphere(subdivisions=1)
    tips = base.triangles_center * 2.2 * np.linspace(0.8, 1.2, len(base.faces))[:, None]
    tip_ids = len(base.vertices) + np.arange(len(base.faces))
    a, b, c = base.faces.T
    faces = np.vstack([np.stack(e, 1) for e in ((a, b, tip_ids), (b, c, tip_ids), (c, a, tip_ids))])
    # rotate each face's vertex order so the tips appear as a, b and c alike
    faces = np.array([np.roll(f, i % 3) for i, f in enumerate(faces)])
    return trimesh.Trimesh(np.vstack([base.vertices, tips]), faces, process=False)


def _warped_torus() -> trimesh.Trimesh:
    """Genus-one mesh: the winding number and pseudo-normals must handle the hole."""
    mesh = trimesh.creation.torus(0.8, 0.3, major_sections=40, minor_sections=16)
    v = mesh.vertices * (1.0 + 0.15 * np.sin(3.0 * mesh.vertices[:, :1]))
    return trimesh.Trimesh(v, mesh.faces)


def _query_points(mesh: trimesh.Trimesh, rng: np.random.Generator) -> np.ndarray:
    """Inside/outside box points, far points, points just off faces, vertices and
    edges (both sides), and exact surface points."""
    lo, hi = mesh.bounds
    box = rng.uniform(lo - 0.3, hi + 0.3, size=(60, 3))
    far = rng.normal(size=(10, 3)) * 20.0
    on_surface, face_ids = trimesh.sample.sample_surface(mesh, 30, seed=int(rng.integers(1 << 30)))
    eps = rng.choice([-1.0, 1.0], (30, 1)) * 10 ** rng.uniform(-4, -2, (30, 1))
    near_face = on_surface + eps * mesh.face_normals[face_ids]
    vid = rng.integers(0, len(mesh.vertices), 20)
    offset = rng.normal(size=(20, 3)) * rng.choice([1e-3, 3e-2], (20, 1))
    near_vertex = mesh.vertices[vid] + offset
    edges = mesh.vertices[mesh.edges_unique[rng.integers(0, len(mesh.edges_unique), 20)]]
    near_edge = edges.mean(axis=1) + rng.normal(size=(20, 3)) * 1e-2
    return np.vstack([box, far, near_face, near_vertex, near_edge, on_surface[:10]])


def _check(distance: MeshDistance, vertices: np.ndarray, faces: np.ndarray, p: np.ndarray) -> float:
    """Assert fcl and brute force agree at p; return the reference signed distance."""
    point, signed = distance.nearest(*(float(c) for c in p))
    ref_point, ref_signed = brute_force_nearest(vertices, faces, p)
    assert abs(signed - ref_signed) <= TOL_M, (p, signed, ref_signed)
    gap = float(np.linalg.norm(np.asarray(point) - ref_point))
    if gap > TOL_M:  # only acceptable if p is equidistant from two surface points
        assert abs(np.linalg.norm(np.asarray(point) - p) - abs(ref_signed)) <= 1e-9, p
        assert abs(brute_force_nearest(vertices, faces, np.asarray(point))[1]) <= 1e-9, p
    return ref_signed


def _check_many(mesh: trimesh.Trimesh, seed: int) -> None:
    for scan in (False, True):  # fcl's tree, and the scan of every face
        distance = MeshDistance(mesh.vertices, mesh.faces, scan=scan)
        assert distance.scans is scan
        refs = [
            _check(distance, mesh.vertices, mesh.faces, p)
            for p in _query_points(mesh, np.random.default_rng(seed))
        ]
        assert sum(r < -1e-3 for r in refs) >= 5 and sum(r > 1e-3 for r in refs) >= 5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nearest_matches_brute_force_on_dented_blobs(seed: int) -> None:
    mesh = _dented_blob(seed)
    assert mesh.is_watertight and not mesh.is_convex
    _check_many(mesh, seed)


@pytest.mark.parametrize("make", [_l_prism, _spiky_star, _warped_torus])
def test_nearest_matches_brute_force_on_sharp_and_holed_meshes(make) -> None:
    mesh = make()
    assert mesh.is_watertight and not mesh.is_convex
    _check_many(mesh, 7)


@pytest.mark.parametrize("file_name", SHIPPED)
def test_nearest_matches_brute_force_on_shipped_meshes(file_name: str) -> None:
    _check_many(_load(MESH_DIR / file_name), 11)


_SHARP = [
    (m, MeshDistance(m.vertices, m.faces, scan=scan))
    for m in (_l_prism(), _spiky_star())
    for scan in (False, True)
]


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from(_SHARP),
    st.tuples(*[st.floats(-2.75, 2.75, allow_nan=False, width=32) for _ in range(3)]),
)
def test_sharp_meshes_property_any_point(
    mesh_and_distance: tuple[trimesh.Trimesh, MeshDistance], p: tuple[float, float, float]
) -> None:
    # width=32 floats include exact corner, edge and face coordinates (ties, contacts)
    mesh, distance = mesh_and_distance
    _check(distance, mesh.vertices, mesh.faces, np.array(p, dtype=float))


@pytest.mark.parametrize("scan", [False, True])
def test_points_exactly_on_the_surface_give_zero(scan: bool) -> None:
    # fcl reports a contact there and returns garbage points; b1 must still be used.
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    distance = MeshDistance(box.vertices, box.faces, scan=scan)
    for p in [(1.0, 0.3, 0.2), (1.0, 1.0, 1.0), (-1.0, 0.0, 1.0), (0.0, 0.0, -1.0)]:
        point, signed = distance.nearest(*p)
        assert signed == pytest.approx(0.0, abs=1e-12)
        assert point == pytest.approx(p, abs=1e-12)
    assert distance.nearest(0.0, 0.0, 0.5) == ((0.0, 0.0, 1.0), pytest.approx(-0.5))


def test_fcl_result_is_not_stale_after_a_closer_query() -> None:
    # python-fcl keeps the smallest distance ever seen in a reused DistanceResult.
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    distance = MeshDistance(box.vertices, box.faces, scan=False)
    assert distance.nearest(1.1, 0.0, 0.0)[1] == pytest.approx(0.1)
    point, signed = distance.nearest(0.0, -7.0, 0.0)
    assert signed == pytest.approx(6.0)
    assert point == pytest.approx((0.0, -1.0, 0.0))


def test_winding_and_orientation_are_repaired() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2)
    inside_out = sphere.faces[:, ::-1]
    mixed = sphere.faces.copy()
    mixed[::3] = mixed[::3, ::-1]
    for faces in (inside_out, mixed):
        distance = MeshDistance(sphere.vertices, faces)
        assert distance.nearest(0.0, 0.0, 0.0)[1] == pytest.approx(-1.0, abs=0.05)
        assert distance.nearest(0.0, 0.0, 3.0)[1] == pytest.approx(2.0, abs=0.05)


def test_open_mesh_raises_clear_value_error() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2)
    with pytest.raises(ValueError, match="not watertight"):
        MeshDistance(sphere.vertices, sphere.faces[1:])
    with pytest.raises(ValueError, match="not watertight"):
        obstacle_from_trimesh("open", trimesh.Trimesh(sphere.vertices, sphere.faces[5:]), _STILL)
    with pytest.raises(ValueError, match="shape"):
        MeshDistance(sphere.vertices[:, :2], sphere.faces)


_STILL = ObstacleMotion(pos0_enu_m=(0.0, 0.0, 0.0))


def test_pose_at_is_linear_motion_with_wrapped_yaw() -> None:
    motion = ObstacleMotion((1.0, 2.0, 3.0), (0.5, -0.25, 0.1), yaw0_rad=3.0, yaw_rate_radps=0.5)
    pos, yaw = motion.pose_at(4.0)
    assert pos == pytest.approx((3.0, 1.0, 3.4))
    assert yaw == pytest.approx(5.0 - 2.0 * math.pi)
    assert _STILL.pose_at(100.0) == ((0.0, 0.0, 0.0), 0.0)


def test_yaw_rotates_body_x_towards_north() -> None:
    mesh = trimesh.creation.box(extents=(2.0, 0.2, 0.2))  # long along body x
    obstacle = obstacle_from_trimesh(
        "bar", mesh, ObstacleMotion((10.0, 0.0, 0.0), yaw0_rad=math.pi / 2)
    )
    result = obstacle.nearest_enu(0.0, 10.0, 3.0, 0.0)
    assert result is not None
    point, signed = result
    assert signed == pytest.approx(2.0)  # end of the bar is now at north 1 m
    assert point == pytest.approx((10.0, 1.0, 0.0), abs=1e-9)
    assert np.allclose(obstacle.vertices_enu_at(0.0)[:, 1].max(), 1.0)


def test_moving_obstacle_matches_brute_force_at_several_times() -> None:
    mesh = _dented_blob(5)
    motion = ObstacleMotion((17.0, 1.0, 5.0), (-0.5, 0.2, 0.05), yaw0_rad=0.3, yaw_rate_radps=0.4)
    obstacle = obstacle_from_trimesh("o1", mesh, motion, scale_xyz=(2.0, 1.0, 1.5))
    rng = np.random.default_rng(3)
    signs = []
    for t_s in (0.0, 1.7, 5.0, 12.3):
        (ox, oy, oz), yaw = motion.pose_at(t_s)
        c, s = math.cos(yaw), math.sin(yaw)
        # independent of Obstacle.vertices_enu_at: rotate the scaled mesh by hand
        body = mesh.vertices * np.array([2.0, 1.0, 1.5])
        expected = np.stack(
            [c * body[:, 0] - s * body[:, 1], s * body[:, 0] + c * body[:, 1], body[:, 2]], 1
        )
        expected += np.array([ox, oy, oz])
        assert np.allclose(obstacle.vertices_enu_at(t_s), expected, atol=1e-12)
        for p in rng.uniform(-2.5, 2.5, size=(25, 3)) + np.array([ox, oy, oz]):
            result = obstacle.nearest_enu(t_s, *p)
            assert result is not None
            ref_point, ref_signed = brute_force_nearest(expected, obstacle.faces, p)
            assert result[1] == pytest.approx(ref_signed, abs=TOL_M)
            assert np.allclose(result[0], ref_point, atol=TOL_M)
            signs.append(ref_signed < 0.0)
    assert 5 <= sum(signs) <= len(signs) - 5


def test_nearest_enu_prunes_only_points_out_of_range(monkeypatch: pytest.MonkeyPatch) -> None:
    obstacle = obstacle_from_trimesh(
        "rock", _dented_blob(8), ObstacleMotion((3.0, -2.0, 1.0), (1.0, 0, 0))
    )
    rng = np.random.default_rng(4)
    pruned = kept_far = 0
    for _ in range(300):
        t_s = float(rng.uniform(0, 3))
        (ox, oy, oz), _ = obstacle.pose_at(t_s)
        p = np.array([ox, oy, oz]) + rng.normal(size=3) * 2.5
        max_distance_m = float(rng.uniform(0.0, 2.0))
        result = obstacle.nearest_enu(t_s, p[0], p[1], p[2], max_distance_m=max_distance_m)
        true_m = brute_force_nearest(obstacle.vertices_enu_at(t_s), obstacle.faces, p)[1]
        if result is None:
            pruned += 1
            assert true_m > max_distance_m
        else:
            assert result[1] == pytest.approx(true_m, abs=TOL_M)
            kept_far += true_m > max_distance_m
    assert pruned >= 30 and kept_far >= 1  # both branches exercised

    def no_fcl(*_: float) -> None:
        raise AssertionError("a pruned query must not reach fcl")

    monkeypatch.setattr(obstacle.distance, "nearest", no_fcl)
    assert obstacle.nearest_enu(0.0, 50.0, 0.0, 0.0, max_distance_m=5.0) is None


def test_obstacle_derived_fields() -> None:
    mesh = trimesh.creation.box(extents=(2.0, 4.0, 6.0))
    mesh.apply_translation((0.5, 0.0, 0.0))
    obstacle = obstacle_from_trimesh("box", mesh, _STILL, scale_xyz=(-1.0, 1.0, 1.0))
    assert obstacle.bounding_radius_m == pytest.approx(math.sqrt(1.5**2 + 2**2 + 3**2))
    assert obstacle.centroid_body_m == pytest.approx((-0.5, 0.0, 0.0))
    result = obstacle.nearest_enu(0.0, -0.5, 0.0, 0.0)
    assert result is not None and result[1] == pytest.approx(-1.0)  # mirrored, still inside
    assert not obstacle.vertices_m.flags.writeable
    with pytest.raises(ValueError, match="scale_xyz"):
        obstacle_from_trimesh("flat", mesh, _STILL, scale_xyz=(1.0, 0.0, 1.0))


def test_geometry_module_is_pure() -> None:
    modules = {v.__name__ for v in vars(obstacles).values() if isinstance(v, types.ModuleType)}
    assert modules <= {"math", "sys", "fcl", "numpy", "trimesh"}, modules


def test_generator_is_deterministic_and_matches_shipped_files() -> None:
    generator = _load_generator()
    first, second = generator.build_meshes(), generator.build_meshes()
    assert set(first) == {"rock", "arch", "ridge", "tower"}
    for name, mesh in first.items():
        assert np.array_equal(mesh.vertices, second[name].vertices)
        assert np.array_equal(mesh.faces, second[name].faces)
        shipped = _load(MESH_DIR / generator.FILE_NAMES[name])
        assert len(shipped.faces) == len(mesh.faces)
        assert shipped.volume == pytest.approx(mesh.volume, rel=1e-5)
        assert np.allclose(shipped.bounds, mesh.bounds, atol=1e-5)


@pytest.mark.parametrize("file_name", SHIPPED)
def test_shipped_mesh_is_closed_unit_sized_and_small(file_name: str) -> None:
    path = MESH_DIR / file_name
    mesh = _load(path)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert 300 <= len(mesh.faces) <= 3000
    assert path.stat().st_size < 300_000
    assert np.all(np.abs(mesh.bounds) <= 1.05)
    assert MeshDistance(mesh.vertices, mesh.faces).nearest(0.0, 0.0, 0.0)[1] < -0.05


def test_at_least_two_shipped_meshes_are_clearly_non_convex() -> None:
    ratios = []
    for file_name in SHIPPED:
        mesh = _load(MESH_DIR / file_name)
        ratios.append(mesh.volume / mesh.convex_hull.volume)
    assert sum(r < 0.7 for r in ratios) >= 2, ratios


def test_bench_nearest_query_reports_positive_costs() -> None:
    from swarm_sitl.bench.obstacles import bench_nearest_query

    (row,) = bench_nearest_query(n_faces_list=(300,), n_queries=40)
    assert 250 <= row["n_faces"] <= 350
    for key in ("nearest_median_us", "nearest_p99_us", "trimesh_median_us", "band_median_us"):
        assert 0.0 < row[key] < 1e6
    assert row["nearest_p99_us"] >= row["nearest_median_us"]


_SCANNED = [
    (MeshDistance(v, f), MeshDistance(v, f, scan=False)) for v, f in generated_shapes().values()
]


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(_SCANNED),
    # width=16 floats land exactly on faces, edges and corners (ties between faces)
    st.tuples(*[st.floats(-4.0, 4.0, allow_nan=False, width=16) for _ in range(3)]),
)
def test_the_scan_agrees_with_fcl_on_the_generated_shapes(
    pair: tuple[MeshDistance, MeshDistance], p: tuple[float, float, float]
) -> None:
    scanned, tree = pair
    assert scanned.scans and not tree.scans  # the generated shapes are scanned by default
    point, signed = scanned.nearest(*p)
    tree_point, tree_signed = tree.nearest(*p)
    assert signed == pytest.approx(tree_signed, abs=1e-12)
    # either the same point, or another one as near (p equidistant from two faces)
    assert math.dist(point, p) == pytest.approx(abs(tree_signed), abs=1e-12)
    if math.dist(point, tree_point) > 1e-9:
        assert abs(scanned.nearest(*point)[1]) <= 1e-12


def test_large_meshes_keep_fcl() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2)  # 320 faces
    assert not MeshDistance(sphere.vertices, sphere.faces).scans
    assert MeshDistance(sphere.vertices, sphere.faces, scan=True).scans


def test_bench_scan_vs_tree_reports_every_generated_shape() -> None:
    rows = bench_scan_vs_tree(n_queries=30, rounds=1)
    assert [r["shape"] for r in rows] == list(generated_shapes())
    for r in rows:
        assert r["n_faces"] <= obstacles.SCAN_MAX_FACES
        assert 0.0 < r["scan_us"] < 1e6 and 0.0 < r["fcl_us"] < 1e6

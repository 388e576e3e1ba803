"""Micro-benchmark: cost of one nearest-surface-point query on obstacle meshes.

Compares `world.obstacles.MeshDistance.nearest` (python-fcl BVH plus the
pseudo-normal sign) with `trimesh.proximity.closest_point` for one point per call,
on warped tori (non-convex, watertight) of about the requested face counts. Box
queries are uniform in the mesh's bounding box grown by 0.5 m on every side, so
they mix inside, near-surface and far points; band queries lie between 0.1 m
inside and 0.5 m outside the surface, the range where avoidance needs the answer
(farther points are pruned by `Obstacle.nearest_enu`'s bounding-sphere test).

    python -m swarm_sitl.bench.obstacles
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import trimesh

from world.obstacles import MeshDistance


def warped_torus(n_faces: int, seed: int = 0) -> trimesh.Trimesh:
    """Non-convex closed test mesh with about n_faces faces (2 * major * minor)."""
    minor = max(3, round(np.sqrt(n_faces / 2.0 / 2.5)))
    major = max(3, round(n_faces / 2.0 / minor))
    mesh = trimesh.creation.torus(0.7, 0.3, major_sections=major, minor_sections=minor)
    rng = np.random.default_rng(seed)
    v = mesh.vertices.copy()
    k = rng.normal(size=(3, 4)) * 2.0
    v *= 1.0 + 0.08 * np.sin(v @ k + rng.uniform(0, 2 * np.pi, 4)).sum(axis=1, keepdims=True)
    return trimesh.Trimesh(v * np.array([1.0, 0.8, 1.2]), mesh.faces, process=True)


def _stats_us(samples_s: list[float]) -> tuple[float, float]:
    us = np.asarray(samples_s) * 1e6
    return float(np.median(us)), float(np.percentile(us, 99))


def bench_nearest_query(
    n_faces_list: Sequence[int] = (500, 5000, 50000), n_queries: int = 2000, seed: int = 0
) -> list[dict[str, float]]:
    """Per mesh size: median and p99 microseconds per query for MeshDistance.nearest
    on n_queries box points (`nearest_*`) and n_queries band points (`band_*`), and
    for trimesh.proximity.closest_point on n_queries // 20 (>= 20) box points."""
    rows: list[dict[str, float]] = []
    rng = np.random.default_rng(seed)
    for n_faces in n_faces_list:
        mesh = warped_torus(n_faces, seed)
        t0 = time.perf_counter()
        distance = MeshDistance(mesh.vertices, mesh.faces)
        distance.nearest(0.0, 0.0, 0.0)  # the tree is built by the first query
        build_s = time.perf_counter() - t0
        lo, hi = mesh.bounds
        points = rng.uniform(lo - 0.5, hi + 0.5, size=(n_queries, 3)).tolist()
        for x, y, z in points[:50]:  # warm-up
            distance.nearest(x, y, z)
        fcl_s = []
        inside = 0
        for x, y, z in points:
            t0 = time.perf_counter()
            _, signed_m = distance.nearest(x, y, z)
            fcl_s.append(time.perf_counter() - t0)
            inside += signed_m < 0.0
        on_surface, face_ids = trimesh.sample.sample_surface(mesh, n_queries, seed=seed)
        offsets_m = rng.uniform(-0.1, 0.5, size=(n_queries, 1))
        band = (on_surface + offsets_m * mesh.face_normals[face_ids]).tolist()
        band_s = []
        for x, y, z in band:
            t0 = time.perf_counter()
            distance.nearest(x, y, z)
            band_s.append(time.perf_counter() - t0)
        n_trimesh = min(n_queries, max(20, n_queries // 20))
        trimesh.proximity.closest_point(mesh, np.array(points[:1]))  # warm caches
        trimesh_s = []
        for point in points[:n_trimesh]:
            query = np.array([point])
            t0 = time.perf_counter()
            trimesh.proximity.closest_point(mesh, query)
            trimesh_s.append(time.perf_counter() - t0)
        fcl_med, fcl_p99 = _stats_us(fcl_s)
        band_med, band_p99 = _stats_us(band_s)
        tm_med, tm_p99 = _stats_us(trimesh_s)
        rows.append(
            {
                "n_faces": float(len(mesh.faces)),
                "build_ms": build_s * 1e3,
                "inside_fraction": inside / n_queries,
                "nearest_median_us": fcl_med,
                "nearest_p99_us": fcl_p99,
                "band_median_us": band_med,
                "band_p99_us": band_p99,
                "n_queries": float(n_queries),
                "trimesh_median_us": tm_med,
                "trimesh_p99_us": tm_p99,
                "n_trimesh_queries": float(n_trimesh),
            }
        )
    return rows


def generated_shapes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The sweep's generated obstacle shapes (world.shapes), at typical sizes."""
    from world import shapes

    return {
        "wall": shapes.wall(4.0, 0.4, 3.0),
        "cup": shapes.u_cup(3.0, 4.0, 0.4, 3.0),
        "gate": shapes.gate(5.0, 1.6, 0.4, 3.0),
        "box": shapes.prism(shapes.rectangle(0.0, 0.0, 1.0, 1.0), -1.0, 1.0),
    }


def bench_scan_vs_tree(
    n_queries: int = 5000, rounds: int = 3, seed: int = 0
) -> list[dict[str, Any]]:
    """Per generated shape: microseconds per MeshDistance.nearest with the scan of
    every face (world.triangles, the default for these) and with fcl's tree, on
    points within 1 m of the bounding box; the fastest of `rounds` interleaved."""
    rng = np.random.default_rng(seed)
    rows: list[dict[str, Any]] = []
    for name, (vertices, faces) in generated_shapes().items():
        scan = MeshDistance(vertices, faces, scan=True)
        tree = MeshDistance(vertices, faces, scan=False)
        lo, hi = scan.box_lo_m, scan.box_hi_m
        points = rng.uniform(np.array(lo) - 1.0, np.array(hi) + 1.0, (n_queries, 3)).tolist()
        best = {"scan": np.inf, "fcl": np.inf}
        for _ in range(rounds):
            for label, md in (("scan", scan), ("fcl", tree)):
                t0 = time.perf_counter()
                for x, y, z in points:
                    md.nearest(x, y, z)
                best[label] = min(best[label], (time.perf_counter() - t0) / n_queries)
        rows.append(
            {
                "shape": name,
                "n_faces": float(scan.n_faces),
                "scan_us": best["scan"] * 1e6,
                "fcl_us": best["fcl"] * 1e6,
            }
        )
    return rows


if __name__ == "__main__":
    for row in bench_nearest_query():
        print(
            f"faces={row['n_faces']:6.0f} build={row['build_ms']:7.1f} ms "
            f"inside={row['inside_fraction']:.2f} | MeshDistance.nearest median="
            f"{row['nearest_median_us']:5.1f} us p99={row['nearest_p99_us']:5.1f} us "
            f"(band: {row['band_median_us']:5.1f} / {row['band_p99_us']:5.1f} us) | "
            f"trimesh closest_point median={row['trimesh_median_us']:8.1f} us "
            f"p99={row['trimesh_p99_us']:8.1f} us"
        )

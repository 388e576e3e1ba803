"""Generated obstacle shapes: closed prisms of simple polygons (walls, U-shaped cups,
gates), as vertex and face arrays in the body frame (pure).

A polygon in the xy plane is extruded from z0 to z1; its caps are triangulated by
ear clipping (trimesh's own extrusion needs an optional triangulation engine), and
every face is wound outward, so the mesh is watertight and its signed distance
(world.obstacles) is defined.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Point2 = tuple[float, float]


def _cross(o: Point2, a: Point2, b: Point2) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def signed_area2(poly: Sequence[Point2]) -> float:
    """Twice the signed area (positive: counter-clockwise)."""
    return sum(
        poly[i][0] * poly[(i + 1) % len(poly)][1] - poly[(i + 1) % len(poly)][0] * poly[i][1]
        for i in range(len(poly))
    )


def ear_clip(poly: Sequence[Point2]) -> list[tuple[int, int, int]]:
    """Counter-clockwise triangles (vertex indices) of a simple CCW polygon."""
    idx = list(range(len(poly)))
    tris: list[tuple[int, int, int]] = []
    while len(idx) > 3:
        n = len(idx)
        for k in range(n):
            i0, i1, i2 = idx[(k - 1) % n], idx[k], idx[(k + 1) % n]
            a, b, c = poly[i0], poly[i1], poly[i2]
            if _cross(a, b, c) <= 1e-12:
                continue  # reflex or flat corner: not an ear
            inside = any(
                _cross(a, b, poly[j]) >= 0
                and _cross(b, c, poly[j]) >= 0
                and _cross(c, a, poly[j]) >= 0
                for j in idx
                if j not in (i0, i1, i2)
            )
            if not inside:
                tris.append((i0, i1, i2))
                idx.pop(k)
                break
        else:
            raise ValueError("the polygon is not simple: no ear left to clip")
    tris.append((idx[0], idx[1], idx[2]))
    return tris


def prism(poly: Sequence[Point2], z0_m: float, z1_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (2n, 3), faces) of the polygon extruded from z0 to z1, wound outward."""
    pts = [(float(x), float(y)) for x, y in poly]
    if signed_area2(pts) < 0.0:
        pts.reverse()
    n = len(pts)
    vertices = np.array([(x, y, z0_m) for x, y in pts] + [(x, y, z1_m) for x, y in pts])
    faces: list[tuple[int, int, int]] = []
    for a, b, c in ear_clip(pts):
        faces.append((c, b, a))  # bottom cap faces -z
        faces.append((a + n, b + n, c + n))
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, j + n), (i, j + n, i + n)]
    return vertices, np.asarray(faces, dtype=np.int64)


def merge(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Several closed meshes as one (disjoint pieces, e.g. a gate's two posts)."""
    verts, faces, base = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + base)
        base += len(v)
    return np.vstack(verts), np.vstack(faces)


def rectangle(cx: float, cy: float, size_x: float, size_y: float) -> list[Point2]:
    hx, hy = size_x / 2.0, size_y / 2.0
    return [(cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy)]


def cup(depth_m: float, width_m: float, thickness_m: float) -> list[Point2]:
    """A U whose opening faces -x: arms from x = -depth/2 to depth/2, the bottom
    wall at +x, centred on the origin."""
    w, d, t = width_m / 2.0, depth_m / 2.0, thickness_m
    return [
        (-d, -w),
        (d, -w),
        (d, w),
        (-d, w),
        (-d, w - t),
        (d - t, w - t),
        (d - t, -w + t),
        (-d, -w + t),
    ]


def wall(width_m: float, thickness_m: float, height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A wall across x (its width along y), standing on the ground."""
    return prism(rectangle(0.0, 0.0, thickness_m, width_m), 0.0, height_m)


def gate(
    width_m: float, gap_m: float, thickness_m: float, height_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Two wall pieces along y with a gap of `gap_m` between them, centred."""
    side = (width_m - gap_m) / 2.0
    off = (gap_m + side) / 2.0
    return merge(
        prism(rectangle(0.0, -off, thickness_m, side), 0.0, height_m),
        prism(rectangle(0.0, off, thickness_m, side), 0.0, height_m),
    )


def u_cup(
    depth_m: float, width_m: float, thickness_m: float, height_m: float
) -> tuple[np.ndarray, np.ndarray]:
    return prism(cup(depth_m, width_m, thickness_m), 0.0, height_m)

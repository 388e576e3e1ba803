"""Closest point of a triangle and, for small meshes, the nearest face by scanning
them all (pure floats, compiled with the control tick: setup.py).

A face is one row of `world.obstacles`' face table: a, ab = b - a, ac = c - a,
ab.ab, ab.ac, ac.ac, the unit face normal, the edge pseudo-normals (ab, bc, ca)
and the vertex pseudo-normals (a, b, c), 33 numbers in the mesh's body frame [m].

Why a scan. The generated shapes of the sweep's worlds (walls, cups, gates,
boxes) have 12 to 28 faces. For them a compiled scan, which skips each face
whose plane is already farther than the best face so far, answers in a fraction
of python-fcl's call overhead (`swarm-sitl bench core`: 3 to 5 times faster);
meshes with more faces than `SCAN_MAX_FACES` keep fcl's bounding-volume tree.
Interpreted (an editable install) the scan is about half as fast as fcl, and
still used: both builds then fly the same numbers, float for float.
"""

from __future__ import annotations

import math

SCAN_MAX_FACES = 64
"""Meshes with at most this many faces are scanned; larger ones use fcl [faces]."""


def closest_on_face(
    row: list[float], x: float, y: float, z: float
) -> tuple[float, float, float, float]:
    """(closest point of the triangle `row` to (x, y, z), its distance in m signed
    by the triangle's pseudo-normals). The sign tells inside from outside only when
    the triangle holds a nearest point of the whole mesh."""
    ax, ay, az = row[0], row[1], row[2]
    abx, aby, abz = row[3], row[4], row[5]
    acx, acy, acz = row[6], row[7], row[8]
    ab_ab, ab_ac, ac_ac = row[9], row[10], row[11]
    # Ericson, Real-Time Collision Detection 5.1.5, with d3..d6 rewritten from d1,
    # d2 and the precomputed dot products.
    px, py, pz = x - ax, y - ay, z - az
    d1 = abx * px + aby * py + abz * pz
    d2 = acx * px + acy * py + acz * pz
    d3, d4, d5, d6 = d1 - ab_ab, d2 - ab_ac, d1 - ab_ac, d2 - ac_ac
    # k: offset of the feature's pseudo-normal after the corner's 12 numbers (face 0,
    # edges ab 3, bc 6, ca 9, vertices a 12, b 15, c 18); (u, v): closest point
    # a + u * ab + v * ac; s: the feature's vertex used as origin (0 a, 1 b, 2 c).
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    if d1 <= 0.0 and d2 <= 0.0:
        k, u, v, s = 12, 0.0, 0.0, 0
    elif d3 >= 0.0 and d4 <= d3:
        k, u, v, s = 15, 1.0, 0.0, 1
    elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        k, u, v, s = 3, d1 / (d1 - d3), 0.0, 0
    elif d6 >= 0.0 and d5 <= d6:
        k, u, v, s = 18, 0.0, 1.0, 2
    elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        k, u, v, s = 9, 0.0, d2 / (d2 - d6), 0
    elif va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        k, u, v, s = 6, 1.0 - t, t, 1
    else:
        inv = 1.0 / (va + vb + vc)
        k, u, v, s = 0, vb * inv, vc * inv, 0
    qx = ax + u * abx + v * acx
    qy = ay + u * aby + v * acy
    qz = az + u * abz + v * acz
    ex, ey, ez = x - qx, y - qy, z - qz
    dist = math.sqrt(ex * ex + ey * ey + ez * ez)
    # The pseudo-normal is orthogonal to its edge (or sits on its vertex), so any
    # point of the feature works as origin: a, b or c.
    if s == 1:
        px, py, pz = px - abx, py - aby, pz - abz
    elif s == 2:
        px, py, pz = px - acx, py - acy, pz - acz
    k += 12  # the pseudo-normals follow the 12 numbers of the corner
    side = px * row[k] + py * row[k + 1] + pz * row[k + 2]
    return qx, qy, qz, (dist if side >= 0.0 else -dist)


def nearest_scan(
    rows: list[list[float]], x: float, y: float, z: float
) -> tuple[int, float, float, float, float]:
    """(face, closest point, signed distance in m) of a nearest surface point to
    (x, y, z): the first face of least distance over every face, and its
    `closest_on_face` (face -1 when no distance compares, a NaN point). A face
    whose plane alone is farther than the best distance so far is skipped: the
    distance to a triangle is at least the distance to its plane."""
    best = -1
    best_sq = math.inf
    bx = by = bz = bs = math.nan
    for i in range(len(rows)):
        row = rows[i]
        plane = (x - row[0]) * row[12] + (y - row[1]) * row[13] + (z - row[2]) * row[14]
        if plane * plane > best_sq:
            continue
        qx, qy, qz, signed_m = closest_on_face(row, x, y, z)
        ex, ey, ez = x - qx, y - qy, z - qz
        d_sq = ex * ex + ey * ey + ez * ez
        if d_sq < best_sq:
            best, best_sq = i, d_sq
            bx, by, bz, bs = qx, qy, qz, signed_m
    return best, bx, by, bz, bs

"""The safety filter's small QP in R^3, in pure Python (compiled with the flight core).

    minimise |u - u_hat|^2  subject to  a_k . u <= b_k (k = 1..m),  |u| <= u_max

that is, the Euclidean projection of u_hat onto a polytope cut by a ball. In R^3
the solution has at most three active half-spaces (two with the ball), so it is
found exactly by enumeration: for every candidate active set T the projection of
u_hat onto the affine set {a_t . u = b_t, t in T} (and, with the ball active, the
point of that set's intersection with the sphere nearest u_hat) is a candidate;
the feasible candidate nearest u_hat is the projection (KKT: u_hat - u* lies in
the cone of the active normals, so u* is the projection onto their affine set).

Enumeration runs only over a working set: the constraints u_hat violates, plus
those the current solution violates, until none is violated. The solution of a
relaxation that is feasible for every constraint solves the full problem, and
most ticks have zero or one constraint in the working set.

Why not a library or numpy: on 3-vectors every numpy call costs more than the
whole scalar computation (measured: one half-space projection 10.8 us with
numpy, 1.9 us in plain Python; a 3-variable quadprog call is ~19 us before
Python overhead), and a QP library would be one more compiled dependency for a
problem this small.

Rows are tuples (ax, ay, az, b). `project` returns None when the constraints and
the ball have no common point (the caller brakes and reports it).
"""

from __future__ import annotations

import math

Row = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

FEAS_TOL = 1e-9
"""A constraint counts as met when a . u <= b + FEAS_TOL (1 + |b|) [m/s^2]."""


def _affine_projection(px: float, py: float, pz: float, rows: list[Row]) -> Vec3 | None:
    """Projection of p onto {a_t . u = b_t for every row}; None if degenerate."""
    n = len(rows)
    if n == 0:
        return (px, py, pz)
    if n == 1:
        ax, ay, az, b = rows[0]
        aa = ax * ax + ay * ay + az * az
        if aa <= 0.0:
            return None
        s = (ax * px + ay * py + az * pz - b) / aa
        return (px - s * ax, py - s * ay, pz - s * az)
    if n == 2:
        ax, ay, az, b1 = rows[0]
        cx, cy, cz, b2 = rows[1]
        g11 = ax * ax + ay * ay + az * az
        g12 = ax * cx + ay * cy + az * cz
        g22 = cx * cx + cy * cy + cz * cz
        det = g11 * g22 - g12 * g12
        if det <= 1e-12 * g11 * g22:
            return None  # parallel planes
        r1 = ax * px + ay * py + az * pz - b1
        r2 = cx * px + cy * py + cz * pz - b2
        l1 = (g22 * r1 - g12 * r2) / det
        l2 = (g11 * r2 - g12 * r1) / det
        return (px - l1 * ax - l2 * cx, py - l1 * ay - l2 * cy, pz - l1 * az - l2 * cz)
    a1, a2, a3, b1 = rows[0]
    c1, c2, c3, b2 = rows[1]
    e1, e2, e3, b3 = rows[2]
    m1 = c2 * e3 - c3 * e2
    m2 = c1 * e3 - c3 * e1
    m3 = c1 * e2 - c2 * e1
    det = a1 * m1 - a2 * m2 + a3 * m3
    scale = math.sqrt(
        (a1 * a1 + a2 * a2 + a3 * a3)
        * (c1 * c1 + c2 * c2 + c3 * c3)
        * (e1 * e1 + e2 * e2 + e3 * e3)
    )
    if abs(det) <= 1e-9 * scale:
        return None
    x = (b1 * m1 - a2 * (b2 * e3 - c3 * b3) + a3 * (b2 * e2 - c2 * b3)) / det
    y = (a1 * (b2 * e3 - c3 * b3) - b1 * m2 + a3 * (c1 * b3 - b2 * e1)) / det
    z = (a1 * (c2 * b3 - b2 * e2) - a2 * (c1 * b3 - b2 * e1) + b1 * m3) / det
    return (x, y, z)


def _feasible(x: float, y: float, z: float, rows: list[Row], u_max2: float) -> bool:
    if x * x + y * y + z * z > u_max2 * (1.0 + 1e-9) + 1e-12:
        return False
    for ax, ay, az, b in rows:  # noqa: SIM110 (a loop: no generator per call, compiled or not)
        if ax * x + ay * y + az * z > b + FEAS_TOL * (1.0 + abs(b)):
            return False
    return True


def _subsets(n: int) -> list[list[int]]:
    """Index sets of size 1..3 of range(n), smallest first."""
    out: list[list[int]] = []
    for i in range(n):
        out.append([i])
    for i in range(n):
        for j in range(i + 1, n):
            out.append([i, j])
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                out.append([i, j, k])
    return out


def _solve_working_set(u_hat: Vec3, rows: list[Row], u_max: float) -> Vec3 | None:
    """Exact projection onto the rows' polytope cut by the ball (enumeration)."""
    ux, uy, uz = u_hat
    u_max2 = u_max * u_max
    best: Vec3 | None = None
    best_d2 = math.inf
    # the ball alone (no half-space active)
    n2 = ux * ux + uy * uy + uz * uz
    if n2 > 0.0:
        s = u_max / math.sqrt(n2)
        if s < 1.0 and _feasible(ux * s, uy * s, uz * s, rows, u_max2):
            best = (ux * s, uy * s, uz * s)
            best_d2 = (1.0 - s) * (1.0 - s) * n2
    for subset in _subsets(len(rows)):
        active = [rows[i] for i in subset]
        p = _affine_projection(ux, uy, uz, active)
        if p is None:
            continue
        px, py, pz = p
        d2 = (px - ux) ** 2 + (py - uy) ** 2 + (pz - uz) ** 2
        if d2 < best_d2 and _feasible(px, py, pz, rows, u_max2):
            best, best_d2 = p, d2
        if len(active) == 3:
            continue
        c = _affine_projection(0.0, 0.0, 0.0, active)  # centre of the circle / chord
        if c is None:
            continue
        cx, cy, cz = c
        rho2 = u_max2 - (cx * cx + cy * cy + cz * cz)
        dx, dy, dz = px - cx, py - cy, pz - cz
        nd = math.sqrt(dx * dx + dy * dy + dz * dz)
        if rho2 < 0.0 or nd <= 1e-12:
            continue
        s = math.sqrt(rho2) / nd
        qx, qy, qz = cx + s * dx, cy + s * dy, cz + s * dz
        d2 = (qx - ux) ** 2 + (qy - uy) ** 2 + (qz - uz) ** 2
        if d2 < best_d2 and _feasible(qx, qy, qz, rows, u_max2):
            best, best_d2 = (qx, qy, qz), d2
    return best


def _violated(x: float, y: float, z: float, rows: list[Row], tol: float) -> list[Row]:
    return [r for r in rows if r[0] * x + r[1] * y + r[2] * z > r[3] + tol * (1.0 + abs(r[3]))]


def project(u_hat: Vec3, rows: list[Row], u_max: float) -> Vec3 | None:
    """The u nearest u_hat with a_k . u <= b_k for every row and |u| <= u_max;
    None when no such u exists."""
    ux, uy, uz = u_hat
    start: Vec3 = (ux, uy, uz)
    working = _violated(ux, uy, uz, rows, 0.0)
    n2 = ux * ux + uy * uy + uz * uz
    if not working and n2 <= u_max * u_max * (1.0 + 1e-12):  # a law saturated to u_max
        return start
    if not working:  # outside the ball only: its radial projection, if that is feasible
        s = u_max / math.sqrt(n2)
        if not _violated(ux * s, uy * s, uz * s, rows, FEAS_TOL):
            return (ux * s, uy * s, uz * s)
        working = _violated(ux * s, uy * s, uz * s, rows, FEAS_TOL)
    if len(working) == 1:  # the common case, in closed form
        ax, ay, az, b = working[0]
        aa = ax * ax + ay * ay + az * az
        if aa > 0.0:
            k = (ax * ux + ay * uy + az * uz - b) / aa
            px, py, pz = ux - k * ax, uy - k * ay, uz - k * az
            if px * px + py * py + pz * pz <= u_max * u_max and not _violated(
                px, py, pz, rows, FEAS_TOL
            ):
                return (px, py, pz)
    while True:
        u = _solve_working_set(start, working, u_max)
        if u is None:
            return None
        more = [r for r in _violated(u[0], u[1], u[2], rows, FEAS_TOL) if r not in working]
        if not more:
            return u
        working = working + more

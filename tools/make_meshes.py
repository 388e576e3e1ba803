"""Generate the obstacle meshes shipped in world/meshes/ (deterministic).

Every mesh is irregular, watertight and outward wound, roughly unit sized (within
about 1 m of its body origin, which lies inside the material), so a scenario sizes
it with a per-axis scale. Shapes are built without booleans or marching cubes: the
rock is an icosphere displaced radially by smooth noise (star-shaped, hence no
self-intersection), the others are tubes swept along a path with a lumpy cross
section and rounded caps, closed by construction.

    python tools/make_meshes.py            # writes world/meshes/*
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

SEED = 20240611
MESH_DIR = Path(__file__).resolve().parents[1] / "world" / "meshes"
FILE_NAMES = {"rock": "rock.stl", "arch": "arch.obj", "ridge": "ridge.ply", "tower": "tower.glb"}


def _finish(vertices: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
    if mesh.volume < 0.0:
        mesh.invert()
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.contains([[0, 0, 0]])[0]):
        raise RuntimeError("generated mesh is not closed, or its origin is outside it")
    return mesh


def _rock(rng: np.random.Generator) -> trimesh.Trimesh:
    """Boulder: radius of an icosphere modulated by random smooth bumps and dents."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    dirs = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1)[:, None]
    centres = rng.normal(size=(14, 3))
    centres /= np.linalg.norm(centres, axis=1)[:, None]
    amplitudes = rng.uniform(-0.25, 0.25, size=14)
    widths = rng.uniform(0.15, 0.6, size=14)
    gap2 = np.sum((dirs[:, None, :] - centres[None]) ** 2, axis=2)
    log_radius = np.sum(amplitudes * np.exp(-gap2 / widths), axis=1)
    log_radius += 0.03 * np.sin(dirs @ rng.normal(size=(3, 6)) * 5.0).sum(axis=1)
    radius = 0.85 * np.exp(log_radius - log_radius.mean())
    return _finish(dirs * radius[:, None] * np.array([1.0, 0.8, 0.65]), sphere.faces)


def _resample(polyline: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n points evenly spaced by arc length along a dense polyline, and their s in [0, 1]."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    s_dense = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    s = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(s, s_dense, polyline[:, k]) for k in range(3)], axis=1), s


def _tube(
    rng: np.random.Generator,
    path: np.ndarray,
    radius: np.ndarray,
    s: np.ndarray,
    n_sides: int,
    aspect: float = 1.0,
    lumpiness: float = 0.12,
    cap_length: float = 1.0,
    cap_rings: int = 3,
) -> trimesh.Trimesh:
    """Closed tube along `path` (N, 3) with per-station `radius` (N,), a smooth random
    cross-section `aspect`-stretched along the first normal, and rounded end caps."""
    theta = np.linspace(0.0, 2.0 * np.pi, n_sides, endpoint=False)
    log_r = np.zeros((len(s), n_sides))
    for _ in range(8):  # smooth noise: low angular and axial harmonics
        m, k = rng.integers(1, 5), rng.integers(0, 6)
        phase_t, phase_s = rng.uniform(0, 2 * np.pi, 2)
        amp = lumpiness * rng.uniform(0.3, 1.0) / m
        log_r += amp * np.cos(m * theta + phase_t)[None] * np.cos(np.pi * k * s + phase_s)[:, None]
    r = radius[:, None] * np.exp(log_r)
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1)[:, None]
    normals = np.empty_like(path)  # parallel transport: no twist along the tube
    seed = np.cross(tangent[0], [0.0, 0.0, 1.0] if abs(tangent[0, 2]) < 0.9 else [1.0, 0, 0])
    normals[0] = seed / np.linalg.norm(seed)
    for i in range(1, len(path)):
        v = normals[i - 1] - tangent[i] * (normals[i - 1] @ tangent[i])
        normals[i] = v / np.linalg.norm(v)
    binormals = np.cross(tangent, normals)

    def ring(i: int, scale: float, shift: float) -> np.ndarray:
        offsets = (aspect * np.cos(theta))[:, None] * normals[i] + np.sin(theta)[
            :, None
        ] * binormals[i]
        return path[i] + shift * tangent[i] + scale * r[i][:, None] * offsets

    rings = [ring(i, 1.0, 0.0) for i in range(len(path))]
    # No fold on the inner side of a bend: every ring point must stay short of the
    # centre of curvature, i.e. offset . (dT/ds) < 1, with a margin.
    ds = np.linalg.norm(np.gradient(path, axis=0), axis=1)
    curvature = np.gradient(tangent, axis=0) / ds[:, None]
    reach = max(float(np.max((rings[i] - path[i]) @ curvature[i])) for i in range(len(path)))
    if reach > 0.8:
        raise RuntimeError(f"tube folds on itself at a bend (reach {reach:.2f} >= 0.8)")
    phis = np.linspace(0.0, np.pi / 2, cap_rings + 2)[1:-1]
    r0, r1 = radius[0] * cap_length, radius[-1] * cap_length
    start = [ring(0, np.cos(p), -r0 * np.sin(p)) for p in phis[::-1]]
    end = [ring(len(path) - 1, np.cos(p), r1 * np.sin(p)) for p in phis]
    all_rings = np.concatenate(start + rings + end)
    tips = np.array([path[0] - r0 * tangent[0], path[-1] + r1 * tangent[-1]])
    n_rings = len(all_rings) // n_sides
    j = np.arange(n_sides)
    jn = (j + 1) % n_sides
    faces = []
    for i in range(n_rings - 1):
        a, b, c, d = (
            i * n_sides + j,
            i * n_sides + jn,
            (i + 1) * n_sides + j,
            (i + 1) * n_sides + jn,
        )
        faces += [np.stack([a, b, d], 1), np.stack([a, d, c], 1)]
    tip0, tip1 = n_rings * n_sides, n_rings * n_sides + 1
    faces.append(np.stack([np.full(n_sides, tip0), jn, j], 1))
    last = (n_rings - 1) * n_sides
    faces.append(np.stack([np.full(n_sides, tip1), last + j, last + jn], 1))
    return _finish(np.vstack([all_rings, tips]), np.vstack(faces))


def _arch(rng: np.random.Generator) -> trimesh.Trimesh:
    """Inverted U gate in the x-z plane; the origin is inside the lintel."""
    corner = np.linspace(0.0, np.pi / 2, 20)
    left_leg = np.stack([np.full(10, -0.62), np.zeros(10), np.linspace(-0.8, -0.3, 10)], 1)
    left_turn = np.stack([-0.32 - 0.3 * np.cos(corner), 0 * corner, -0.3 + 0.3 * np.sin(corner)], 1)
    lintel = np.stack([np.linspace(-0.32, 0.32, 10), np.zeros(10), np.zeros(10)], 1)
    right = left_turn[::-1] * np.array([-1.0, 1.0, 1.0]), left_leg[::-1] * np.array([-1, 1, 1])
    polyline = np.vstack([left_leg, left_turn[1:], lintel[1:-1], right[0], right[1][1:]])
    path, s = _resample(polyline, 52)
    radius = 0.17 * (1.0 + 0.25 * np.abs(np.cos(np.pi * s)))  # feet wider than the lintel
    path[:, 1] += 0.04 * np.sin(3.0 * np.pi * s)
    return _tube(rng, path, radius, s, n_sides=24, aspect=1.0, cap_length=0.4)


def _chaikin(points: np.ndarray, iterations: int) -> np.ndarray:
    """Corner-cutting smoothing of an open polyline (keeps both end points)."""
    for _ in range(iterations):
        q = 0.75 * points[:-1] + 0.25 * points[1:]
        r = 0.25 * points[:-1] + 0.75 * points[1:]
        points = np.vstack([points[:1], np.stack([q, r], 1).reshape(-1, 3), points[-1:]])
    return points


def _ridge(rng: np.random.Generator) -> trimesh.Trimesh:
    """Crooked zigzag ridge along x, taller than wide, through the origin."""
    ctrl = np.stack(
        [
            np.linspace(-0.8, 0.8, 5),
            0.3 * np.array([-1.0, 1.0, -1.0, 1.0, -1.0]) * rng.uniform(0.6, 1.0, 5),
            rng.uniform(-0.1, 0.1, 5),
        ],
        1,
    )
    ctrl[2] = 0.0  # the middle control point is the body origin
    path, s = _resample(_chaikin(ctrl, 5), 48)
    radius = 0.22 * (1.0 - 0.35 * (2.0 * s - 1.0) ** 2) + 0.03 * np.sin(7.0 * s)
    return _tube(rng, path, radius, s, n_sides=24, aspect=0.7, lumpiness=0.15, cap_length=0.8)


def _tower(rng: np.random.Generator) -> trimesh.Trimesh:
    """Tall irregular column along z, slightly leaning, centred on the origin."""
    z = np.linspace(-0.9, 0.9, 100)
    polyline = np.stack([0.06 * np.sin(2.0 * z + 0.4) - 0.06 * np.sin(0.4), 0.04 * z, z], 1)
    path, s = _resample(polyline, 30)
    radius = 0.3 - 0.08 * s + 0.02 * np.sin(9.0 * s)  # wider at the foot
    return _tube(rng, path, radius, s, n_sides=28, lumpiness=0.1, cap_length=0.25, cap_rings=2)


def build_meshes(seed: int = SEED) -> dict[str, trimesh.Trimesh]:
    """All shipped meshes by name, built in memory from one seed."""
    rng = np.random.default_rng(seed)
    return {"rock": _rock(rng), "arch": _arch(rng), "ridge": _ridge(rng), "tower": _tower(rng)}


def write_meshes(out_dir: Path = MESH_DIR) -> dict[str, Path]:
    """Write every mesh in its format (by extension) to out_dir; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, mesh in build_meshes().items():
        path = out_dir / FILE_NAMES[name]
        if path.suffix == ".obj":
            mesh.export(path, include_normals=False, include_texture=False)
        else:
            mesh.export(path)
        paths[name] = path
    return paths


if __name__ == "__main__":
    for path in write_meshes().values():
        back = trimesh.load(path, force="mesh")
        assert isinstance(back, trimesh.Trimesh)
        print(
            f"{path.name:10s} faces={len(back.faces):5d} bytes={path.stat().st_size:7d} "
            f"watertight={back.is_watertight} winding_consistent={back.is_winding_consistent} "
            f"convex={back.is_convex} extents_m={np.round(back.extents, 2).tolist()}"
        )

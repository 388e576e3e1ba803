"""What every plot of a run shares: the run as the plots read it (`_Run`,
samples with non-finite values skipped), its obstacles' footprints, geometry
and decimation helpers, colours, and figure helpers (headless: Figure and
FigureCanvasAgg, never pyplot)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from results.trajectory import Trajectory

DPI = 110
MAX_POINTS_PER_SERIES = 5000
# Obstacle-to-vehicle distance is searched on at most this many time samples; the
# closest-approach instant only picks which footprint is drawn solid.
MAX_APPROACH_SAMPLES = 2000
MAX_FACES_3D_PER_OBSTACLE = 1500
TOP_VIEW_WIDTH_IN = 14.0
TOP_VIEW_AXES_WIDTH_IN = 10.0
FORMATION_SNAPSHOT_PERIOD_S = 10.0
MAX_FORMATION_SNAPSHOTS = 12
SNAPSHOT_SPACING_DIAMETERS = 1.3
FAINT_FOOTPRINTS_PER_MOVING_OBSTACLE = 4
# A pose whose peak-to-peak change stays below these is treated as static.
STATIC_POS_TOL_M = 1e-6
STATIC_YAW_TOL_RAD = 1e-9

# Muted fills, chosen to stay distinct from the saturated vehicle colours.
_OBSTACLE_COLOURS: tuple[str, ...] = (
    "#9e9e9e",
    "#bc9f77",
    "#8fa3ad",
    "#b5a0b8",
    "#a8b59a",
    "#c2a88f",
)
_AVOID_SHADE = "#ffb347"
_SWITCH_COLOUR = "#7b3294"
_SAFETY_COLOUR = "#d62728"


@dataclass(frozen=True)
class _Obstacle:
    """One obstacle: body-frame mesh and its world pose over time."""

    name: str
    vertices_body_m: np.ndarray  # [V, 3]
    faces: np.ndarray  # [F, 3] int
    pos_enu_m: np.ndarray  # [T, 3]
    yaw_rad: np.ndarray  # [T]
    footprint_body_m: np.ndarray  # [H, 2] convex hull of the x-y projection, CCW

    @property
    def moving(self) -> bool:
        if len(self.yaw_rad) == 0:
            return False
        return bool(
            np.ptp(self.pos_enu_m, axis=0).max() > STATIC_POS_TOL_M
            or np.ptp(self.yaw_rad) > STATIC_YAW_TOL_RAD
        )

    def footprint_enu_m(self, i: int) -> np.ndarray:
        """World x-y footprint polygon [H, 2] at time index ``i``."""
        return _rotate_xy(self.footprint_body_m, float(self.yaw_rad[i])) + self.pos_enu_m[i, :2]

    def vertices_enu_m(self, i: int) -> np.ndarray:
        """World vertices [V, 3] at time index ``i``."""
        c, s = math.cos(float(self.yaw_rad[i])), math.sin(float(self.yaw_rad[i]))
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return self.vertices_body_m @ rz.T + self.pos_enu_m[i]


@dataclass(frozen=True)
class _Run:
    """The trajectory mapping, validated. T samples, N vehicles, M obstacles."""

    t_s: np.ndarray  # [T]
    pos_enu_m: np.ndarray  # [T, N, 3]
    vel_enu_mps: np.ndarray  # [T, N, 3]
    slot_enu_m: np.ndarray  # [T, N, 3]
    leader_pos_enu_m: np.ndarray  # [T, 3]
    avoiding: np.ndarray  # [T, N] bool
    dist_true_mps2: np.ndarray  # [T, N, 3]
    dist_hat_mps2: np.ndarray  # [T, N, 3]
    vehicle_ids: np.ndarray  # [N] int
    formation_switch_times_s: np.ndarray  # [K]
    safety_distance_m: float
    obstacles: tuple[_Obstacle, ...]

    @property
    def n_vehicles(self) -> int:
        return int(self.pos_enu_m.shape[1])

    @staticmethod
    def from_trajectory(traj: Trajectory) -> _Run:
        """The plots' view of a run: samples with a non-finite time, position,
        velocity, slot or leader skipped (the rest of the run is still drawn;
        estimates may be NaN where none arrived, which matplotlib leaves as
        gaps), and each obstacle's footprint."""
        keep = (
            np.isfinite(traj.t)
            & np.isfinite(traj.pos_enu_m).all(axis=(1, 2))
            & np.isfinite(traj.vel_enu_mps).all(axis=(1, 2))
            & np.isfinite(traj.slot_enu_m).all(axis=(1, 2))
            & np.isfinite(traj.leader_pos_enu_m).all(axis=1)
        )
        tr = traj.select(keep)
        obstacles = tuple(
            _Obstacle(
                name=ob.name,
                vertices_body_m=ob.vertices_m,
                faces=ob.faces,
                pos_enu_m=tr.obstacle_pos_enu_m[:, k, :],
                yaw_rad=tr.obstacle_yaw_rad[:, k],
                footprint_body_m=_convex_hull_2d(ob.vertices_m[:, :2]),
            )
            for k, ob in enumerate(tr.obstacles)
        )
        return _Run(
            t_s=tr.t,
            pos_enu_m=tr.pos_enu_m,
            vel_enu_mps=tr.vel_enu_mps,
            slot_enu_m=tr.slot_enu_m,
            leader_pos_enu_m=tr.leader_pos_enu_m,
            avoiding=tr.avoiding,
            dist_true_mps2=tr.dist_true_mps2,
            dist_hat_mps2=tr.dist_hat_mps2,
            vehicle_ids=tr.vehicle_ids,
            formation_switch_times_s=tr.formation_switch_times_s,
            safety_distance_m=tr.safety_distance_m,
            obstacles=obstacles,
        )


# --------------------------------------------------------------------------- geometry


def _rotate_xy(points_xy: np.ndarray, yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return points_xy @ np.array([[c, s], [-s, c]])


def _convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Convex hull [H, 2] of 2D points, counter-clockwise (Andrew's monotone chain)."""
    pts = np.unique(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    if len(pts) <= 2:
        return pts

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    def half(seq: np.ndarray) -> list[np.ndarray]:
        chain: list[np.ndarray] = []
        for p in seq:
            while len(chain) >= 2 and cross(chain[-2], chain[-1], p) <= 0.0:
                chain.pop()
            chain.append(p)
        return chain

    lower = half(pts)  # np.unique sorts lexicographically: by x, then y
    upper = half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _distance_to_polygons_xy(points_xy: np.ndarray, polygons_xy: np.ndarray) -> np.ndarray:
    """Distance from points to convex CCW polygons, 0 inside.

    points_xy [S, N, 2], polygons_xy [S, H, 2] -> [S, N].
    """
    a = polygons_xy[:, None, :, :]  # [S, 1, H, 2]
    b = np.roll(polygons_xy, -1, axis=1)[:, None, :, :]
    p = points_xy[:, :, None, :]  # [S, N, 1, 2]
    ab = b - a
    denom = np.maximum((ab**2).sum(-1), 1e-12)
    u = np.clip(((p - a) * ab).sum(-1) / denom, 0.0, 1.0)
    d_edge = np.linalg.norm(p - (a + u[..., None] * ab), axis=-1).min(axis=-1)
    if polygons_xy.shape[1] < 3:
        return d_edge
    # Inside a CCW convex polygon every edge sees the point on its left.
    side = ab[..., 0] * (p - a)[..., 1] - ab[..., 1] * (p - a)[..., 0]
    inside = (side >= 0.0).all(axis=-1)
    return np.where(inside, 0.0, d_edge)


def _closest_approach_index(run: _Run, obstacle: _Obstacle) -> int:
    """Time index at which the obstacle footprint is nearest to any vehicle (x-y)."""
    if not obstacle.moving or len(obstacle.footprint_body_m) == 0:
        return 0
    idx = _stride_indices(len(run.t_s), MAX_APPROACH_SAMPLES)
    yaw = obstacle.yaw_rad[idx]
    c, s = np.cos(yaw), np.sin(yaw)
    fp = obstacle.footprint_body_m
    poly = (
        np.stack(
            [
                c[:, None] * fp[None, :, 0] - s[:, None] * fp[None, :, 1],
                s[:, None] * fp[None, :, 0] + c[:, None] * fp[None, :, 1],
            ],
            axis=-1,
        )
        + obstacle.pos_enu_m[idx, None, :2]
    )
    d = _distance_to_polygons_xy(run.pos_enu_m[idx, :, :2], poly)  # [S, N]
    return int(idx[int(np.argmin(d.min(axis=1)))])


# --------------------------------------------------------------------------- helpers


def _stride_indices(n: int, max_points: int) -> np.ndarray:
    """Evenly strided indices into ``n`` samples, at most ~max_points, keeping the last."""
    if n <= max_points:
        return np.arange(n)
    stride = math.ceil(n / max_points)
    idx = np.arange(0, n, stride)
    if idx[-1] != n - 1:
        idx = np.append(idx[:-1], n - 1)
    return idx


def _decimate_envelope(
    t_s: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS_PER_SERIES
) -> tuple[np.ndarray, np.ndarray]:
    """Reduce a series to at most ``max_points`` samples keeping each bucket's min and max.

    Plain striding would hide short peaks (a separation dip, a speed spike), which are
    exactly what these plots are read for.
    """
    n = len(t_s)
    if n <= max_points:
        return t_s, y
    n_buckets = max_points // 2
    size = math.ceil(n / n_buckets)
    n_buckets = math.ceil(n / size)
    # Pad the tail with its last value so every bucket has ``size`` samples.
    padded = np.concatenate([y, np.full(n_buckets * size - n, y[-1])]).reshape(n_buckets, size)
    starts = np.arange(n_buckets) * size
    i_lo = np.minimum(starts + np.argmin(padded, axis=1), n - 1)
    i_hi = np.minimum(starts + np.argmax(padded, axis=1), n - 1)
    # Each bucket contributes (min, max) in the order they occur in time.
    order = np.stack([np.minimum(i_lo, i_hi), np.maximum(i_lo, i_hi)], axis=1).reshape(-1)
    return t_s[order], y[order]


def _pairwise_distances_m(pos_m: np.ndarray) -> np.ndarray:
    """Distances [T, P] between all P = N (N - 1) / 2 vehicle pairs; pos_m is [T, N, D]."""
    iu, ju = np.triu_indices(pos_m.shape[1], k=1)
    return np.linalg.norm(pos_m[:, iu, :] - pos_m[:, ju, :], axis=-1)


def _min_pairwise_distance_m(pos_enu_m: np.ndarray) -> np.ndarray:
    """Minimum distance over all vehicle pairs at each sample, [T]; needs N >= 2."""
    return _pairwise_distances_m(pos_enu_m).min(axis=1)


def _max_pairwise_distance_m(pos_enu_m: np.ndarray) -> np.ndarray:
    """Maximum distance over all vehicle pairs at each sample, [T]; needs N >= 2."""
    return _pairwise_distances_m(pos_enu_m).max(axis=1)


def _vehicle_colours(n: int) -> list[tuple[float, float, float, float]]:
    cmap = colormaps["tab10"] if n <= 10 else colormaps["turbo"]
    if n <= 10:
        return [cmap(i) for i in range(n)]
    return [cmap(x) for x in np.linspace(0.05, 0.95, n)]


def _vehicle_label(run: _Run, i: int) -> str:
    return f"vehicle {int(run.vehicle_ids[i])}"


def _full_title(title: str, what: str) -> str:
    return f"{title} — {what}" if title else what


def _new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, facecolor="white")
    return path


def _avoid_spans_s(t_s: np.ndarray, avoiding_any: np.ndarray) -> list[tuple[float, float]]:
    """Contiguous [start, end) time spans where ``avoiding_any`` is true."""
    if not avoiding_any.any():
        return []
    padded = np.concatenate([[False], avoiding_any, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    starts, stops = edges[0::2], edges[1::2]  # stop is exclusive
    dt = float(np.median(np.diff(t_s))) if len(t_s) > 1 else 0.0
    spans = []
    for a, b in zip(starts, stops, strict=True):
        end = t_s[b] if b < len(t_s) else t_s[-1] + dt
        spans.append((float(t_s[a]), float(end)))
    return spans


def _decorate_time_axis(ax: Axes, run: _Run) -> list[object]:
    """Shade avoidance spans, draw formation-switch lines; return legend handles."""
    handles: list[object] = []
    spans = _avoid_spans_s(run.t_s, np.asarray(run.avoiding.any(axis=1)))
    if spans:
        # One collection regardless of how often avoidance toggles.
        ax.broken_barh(
            [(a, b - a) for a, b in spans],
            (0.0, 1.0),
            transform=ax.get_xaxis_transform(),
            facecolor=_AVOID_SHADE,
            alpha=0.25,
            edgecolor="none",
            zorder=0,
        )
        handles.append(Patch(facecolor=_AVOID_SHADE, alpha=0.4, label="avoiding (any vehicle)"))
    for k, ts in enumerate(run.formation_switch_times_s):
        ax.axvline(float(ts), color=_SWITCH_COLOUR, lw=1.3, ls="-.", zorder=1)
        if k == 0:
            handles.append(
                Line2D([], [], color=_SWITCH_COLOUR, lw=1.3, ls="-.", label="formation switch")
            )
    if len(run.t_s):
        ax.set_xlim(float(run.t_s[0]), float(run.t_s[-1]))
    ax.set_xlabel("time t (s)")
    ax.grid(True, alpha=0.3)
    return handles


def _outside_legend(fig: Figure, handles: Sequence[object]) -> None:
    if handles:
        fig.legend(handles=list(handles), loc="outside right upper", fontsize=9)


def _formation_snapshot_times_s(run: _Run) -> list[float]:
    """Instants at which to draw the formation: every 10 s, fewer if they would overlap.

    Consecutive snapshots are kept at least ``SNAPSHOT_SPACING_DIAMETERS`` formation
    diameters apart along the leader's path, otherwise the outlines cross each other.
    """
    t_s = run.t_s
    if len(t_s) < 2:
        return []
    t0, t1 = float(t_s[0]), float(t_s[-1])
    duration = t1 - t0
    if duration <= 0.0:
        return []
    period = (
        FORMATION_SNAPSHOT_PERIOD_S
        if duration >= 3 * FORMATION_SNAPSHOT_PERIOD_S
        else (duration / 4.0)
    )
    idx = _stride_indices(len(t_s), MAX_APPROACH_SAMPLES)
    if run.n_vehicles >= 2:
        diameter_m = float(_max_pairwise_distance_m(run.pos_enu_m[idx, :, :2]).max())
        step_m = np.linalg.norm(np.diff(run.leader_pos_enu_m[idx, :2], axis=0), axis=1)
        leader_speed_mps = float(step_m.sum()) / duration
        if leader_speed_mps > 1e-6:
            period = max(period, SNAPSHOT_SPACING_DIAMETERS * diameter_m / leader_speed_mps)
    while duration / period > MAX_FORMATION_SNAPSHOTS:
        period += FORMATION_SNAPSHOT_PERIOD_S
    return [float(x) for x in np.arange(t0 + period, t1 + 1e-9, period)]



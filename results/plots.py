"""Static PNG plots of one recorded formation-flight run.

``write_plots`` turns the contents of a ``trajectory.npz`` (a mapping of numpy arrays,
see :class:`_Run` for the keys and shapes) into six figures: a top view, a 3D view, and
time series of speed, slot-tracking error, minimum pairwise separation and the
disturbance estimate.

Frames and units: positions are ENU in metres, velocities m/s, disturbances m/s²,
time s. An obstacle's pose maps body to world as ``world = Rz(yaw_rad) @ body + pos``.

Headless and thread-safe by construction: figures are ``matplotlib.figure.Figure``
objects rendered with ``FigureCanvasAgg`` directly. Nothing here imports
``matplotlib.pyplot``, selects a backend or mutates ``rcParams``, so other users of
matplotlib in the same process (a GUI, another thread writing plots) are unaffected.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from results.trajectory import Trajectory

__all__ = ["PLOT_FILE_NAMES", "write_plots"]

PLOT_FILE_NAMES: tuple[str, ...] = (
    "top_view.png",
    "view_3d.png",
    "speed.png",
    "tracking_error.png",
    "separation.png",
    "disturbance.png",
)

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


# --------------------------------------------------------------------------- plots


TOP_VIEW_MARGIN_M = 3.0


def _plot_top_view(run: _Run, path: Path, title: str) -> Path:
    fig = _new_figure(TOP_VIEW_WIDTH_IN, 6.0)
    ax = fig.add_subplot()
    colours = _vehicle_colours(run.n_vehicles)
    idx = _stride_indices(len(run.t_s), MAX_POINTS_PER_SERIES)
    handles: list[object] = []

    for k, obs in enumerate(run.obstacles):
        colour = _OBSTACLE_COLOURS[k % len(_OBSTACLE_COLOURS)]
        if len(obs.footprint_body_m) < 3:
            continue
        i_near = _closest_approach_index(run, obs)
        if obs.moving:
            others = np.linspace(0, len(run.t_s) - 1, FAINT_FOOTPRINTS_PER_MOVING_OBSTACLE + 2)
            for i in np.unique(others.astype(int)):
                if abs(int(i) - i_near) < max(1, len(run.t_s) // 50):
                    continue
                ax.add_patch(
                    Polygon(
                        obs.footprint_enu_m(int(i)),
                        closed=True,
                        facecolor=colour,
                        edgecolor=colour,
                        alpha=0.3,
                        zorder=1,
                    )
                )
            ax.plot(
                obs.pos_enu_m[idx, 0], obs.pos_enu_m[idx, 1], color="0.35", lw=0.8, ls=":", zorder=1
            )
        fp = obs.footprint_enu_m(i_near)
        ax.add_patch(
            Polygon(fp, closed=True, facecolor=colour, edgecolor="0.2", lw=1.0, alpha=0.9, zorder=2)
        )
        label = obs.name
        if obs.moving:
            label += f" (at t = {run.t_s[i_near]:.1f} s, closest approach)"
        handles.append(Patch(facecolor=colour, edgecolor="0.2", label=label))
        centre = fp.mean(axis=0)
        ax.annotate(
            obs.name,
            (float(centre[0]), float(fp[:, 1].max())),
            xytext=(0, 3),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=8,
            zorder=6,
            color="0.1",
        )
    if any(o.moving for o in run.obstacles):
        handles.append(Line2D([], [], color="0.35", lw=0.8, ls=":", label="obstacle centre track"))
        handles.append(Patch(facecolor="0.6", alpha=0.25, label="moving obstacle, other times"))

    ax.plot(
        run.leader_pos_enu_m[idx, 0],
        run.leader_pos_enu_m[idx, 1],
        color="k",
        ls="--",
        lw=1.2,
        zorder=3,
        label="virtual leader",
    )
    for i in range(run.n_vehicles):
        ax.plot(
            run.pos_enu_m[idx, i, 0],
            run.pos_enu_m[idx, i, 1],
            color=colours[i],
            lw=1.4,
            zorder=4,
            label=_vehicle_label(run, i),
        )
    lines = ax.get_lines()
    handles = [ln for ln in lines if not str(ln.get_label()).startswith("_")] + handles

    if len(run.t_s):
        ax.scatter(
            run.pos_enu_m[0, :, 0],
            run.pos_enu_m[0, :, 1],
            c=colours,
            marker="^",
            s=60,
            edgecolors="k",
            linewidths=0.8,
            zorder=6,
        )
        handles.append(
            Line2D(
                [],
                [],
                color="0.5",
                marker="^",
                ls="none",
                markeredgecolor="k",
                markersize=8,
                label="start",
            )
        )

    snapshots = _formation_snapshot_times_s(run)
    time_decimals = 0 if all(abs(x - round(x)) < 0.05 for x in snapshots) else 1
    for ts in snapshots:
        i = int(np.searchsorted(run.t_s, ts))
        i = min(i, len(run.t_s) - 1)
        xy = run.pos_enu_m[i, :, :2]
        if run.n_vehicles >= 2:
            # Connect in angular order around the centroid so the outline reads as a shape
            # whatever order the vehicles are stored in.
            centroid = xy.mean(axis=0)
            order = np.argsort(np.arctan2(xy[:, 1] - centroid[1], xy[:, 0] - centroid[0]))
            ring = xy[np.append(order, order[0])] if run.n_vehicles >= 3 else xy[order]
            ax.plot(ring[:, 0], ring[:, 1], color="0.3", lw=0.8, zorder=5)
        ax.scatter(xy[:, 0], xy[:, 1], c=colours, s=18, edgecolors="k", linewidths=0.5, zorder=6)
        ax.annotate(
            f"{run.t_s[i]:.{time_decimals}f} s",
            (float(xy[:, 0].mean()), float(xy[:, 1].max())),
            xytext=(0, 6),
            textcoords="offset points",
            ha="center",
            fontsize=7,
            color="0.3",
        )
    if snapshots:
        handles.append(
            Line2D(
                [],
                [],
                color="0.3",
                lw=0.8,
                marker="o",
                markersize=4,
                markerfacecolor="0.6",
                markeredgecolor="k",
                label="formation snapshots",
            )
        )

    # True scale, with the figure height fitted to the data so a long straight run does
    # not leave most of the image empty. Width left for the axes once the outside legend
    # and labels are placed is about TOP_VIEW_AXES_WIDTH_IN. The view frames the
    # vehicles and the leader (plus a margin); far-off obstacle tracks are clipped.
    xy = np.concatenate([run.pos_enu_m[:, :, :2].reshape(-1, 2), run.leader_pos_enu_m[:, :2]])
    lo_xy, hi_xy = xy.min(axis=0) - TOP_VIEW_MARGIN_M, xy.max(axis=0) + TOP_VIEW_MARGIN_M
    ax.set_xlim(float(lo_xy[0]), float(hi_xy[0]))
    ax.set_ylim(float(lo_xy[1]), float(hi_xy[1]))
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    height_in = TOP_VIEW_AXES_WIDTH_IN * (y1 - y0) / max(x1 - x0, 1e-9) + 1.1
    fig.set_size_inches(TOP_VIEW_WIDTH_IN, min(max(height_in, 4.5), 10.0))
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title(_full_title(title, "top view (x-y, ENU)"))
    _outside_legend(fig, handles)
    return _save(fig, path)


def _plot_view_3d(run: _Run, path: Path, title: str) -> Path:
    fig = _new_figure(12.0, 6.5)
    ax = fig.add_subplot(projection="3d")
    colours = _vehicle_colours(run.n_vehicles)
    idx = _stride_indices(len(run.t_s), MAX_POINTS_PER_SERIES)
    handles: list[object] = []
    points: list[np.ndarray] = [run.pos_enu_m[idx].reshape(-1, 3), run.leader_pos_enu_m[idx]]

    for k, obs in enumerate(run.obstacles):
        if len(obs.faces) == 0:
            continue
        colour = _OBSTACLE_COLOURS[k % len(_OBSTACLE_COLOURS)]
        i_near = _closest_approach_index(run, obs)
        verts = obs.vertices_enu_m(i_near)
        faces = obs.faces
        if len(faces) > MAX_FACES_3D_PER_OBSTACLE:
            faces = faces[:: math.ceil(len(faces) / MAX_FACES_3D_PER_OBSTACLE)]
        ax.add_collection3d(
            Poly3DCollection(
                verts[faces], facecolor=colour, edgecolor="0.3", linewidths=0.2, alpha=0.55
            )
        )
        points.append(verts)
        if obs.moving:
            points.append(obs.pos_enu_m[idx])
        label = obs.name + (f" (t = {run.t_s[i_near]:.1f} s)" if obs.moving else "")
        handles.append(Patch(facecolor=colour, edgecolor="0.3", label=label))
        if obs.moving:
            ax.plot(
                obs.pos_enu_m[idx, 0],
                obs.pos_enu_m[idx, 1],
                obs.pos_enu_m[idx, 2],
                color="0.35",
                lw=0.8,
                ls=":",
            )

    ax.plot(
        run.leader_pos_enu_m[idx, 0],
        run.leader_pos_enu_m[idx, 1],
        run.leader_pos_enu_m[idx, 2],
        color="k",
        ls="--",
        lw=1.2,
        label="virtual leader",
    )
    for i in range(run.n_vehicles):
        p = run.pos_enu_m[idx, i]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=colours[i], lw=1.4, label=_vehicle_label(run, i))
        ax.scatter(
            [p[0, 0]],
            [p[0, 1]],
            [p[0, 2]],
            color=colours[i],
            marker="^",
            s=40,
            edgecolors="k",
            linewidths=0.6,
        )
    handles = [ln for ln in ax.get_lines() if not str(ln.get_label()).startswith("_")] + handles
    if any(o.moving for o in run.obstacles):
        handles.append(Line2D([], [], color="0.35", lw=0.8, ls=":", label="obstacle centre track"))
    handles.append(
        Line2D([], [], color="0.5", marker="^", ls="none", markeredgecolor="k", label="start")
    )

    # Equal-ish aspect: true scale, except that no axis is squashed below 1/5 of the
    # longest (a 60 m straight run would otherwise flatten y and z into a line).
    allp = np.concatenate([p for p in points if len(p)], axis=0)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = np.maximum(hi - lo, 1e-3)
    pad = np.maximum(0.05 * span, 0.3)
    lo, hi = lo - pad, hi + pad
    span = hi - lo
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(np.maximum(span, span.max() / 3.0)), zoom=1.15)
    ax.view_init(elev=28.0, azim=-65.0)
    ax.set_xlabel("x east (m)", labelpad=10)
    ax.set_ylabel("y north (m)", labelpad=8)
    ax.set_zlabel("z up (m)", labelpad=6)
    ax.set_title(_full_title(title, "3D view (ENU)"))
    _outside_legend(fig, handles)
    return _save(fig, path)


def _plot_per_vehicle_series(
    run: _Run, values: np.ndarray, ylabel: str, what: str, path: Path, title: str
) -> Path:
    """Plot ``values`` [T, N] against time, one line per vehicle."""
    fig = _new_figure(12.0, 5.0)
    ax = fig.add_subplot()
    colours = _vehicle_colours(run.n_vehicles)
    for i in range(run.n_vehicles):
        t_d, y_d = _decimate_envelope(run.t_s, values[:, i])
        ax.plot(t_d, y_d, color=colours[i], lw=1.2, label=_vehicle_label(run, i), zorder=3)
    handles = list(ax.get_lines()) + _decorate_time_axis(ax, run)
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel(ylabel)
    ax.set_title(_full_title(title, what))
    _outside_legend(fig, handles)
    return _save(fig, path)


def _plot_separation(run: _Run, path: Path, title: str) -> Path:
    fig = _new_figure(12.0, 5.0)
    ax = fig.add_subplot()
    handles: list[object] = []
    safety = run.safety_distance_m
    if run.n_vehicles >= 2 and len(run.t_s):
        d_min = _min_pairwise_distance_m(run.pos_enu_m)
        t_d, y_d = _decimate_envelope(run.t_s, d_min)
        (line,) = ax.plot(
            t_d, y_d, color="tab:blue", lw=1.3, zorder=3, label="min pairwise distance"
        )
        handles.append(line)
        i_min = int(np.argmin(d_min))
        ax.plot([run.t_s[i_min]], [d_min[i_min]], "o", color="tab:blue", ms=5, zorder=4)
        ax.annotate(
            f"min {d_min[i_min]:.2f} m at {run.t_s[i_min]:.1f} s",
            (float(run.t_s[i_min]), float(d_min[i_min])),
            xytext=(8, -14),
            textcoords="offset points",
            fontsize=8,
        )
        ax.set_ylim(0.0, max(float(d_min.max()), safety) * 1.1)
    else:
        ax.text(
            0.5,
            0.8,
            f"{run.n_vehicles} vehicle(s): no vehicle pairs, separation undefined",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=12,
            color="0.3",
            bbox={"facecolor": "white", "edgecolor": "0.7", "boxstyle": "round,pad=0.4"},
        )
        ax.set_ylim(0.0, max(2.0 * safety, 1.0))
    ax.axhline(safety, color=_SAFETY_COLOUR, lw=1.5, zorder=2)
    handles.append(Line2D([], [], color=_SAFETY_COLOUR, lw=1.5, label=f"{safety:g} m safety"))
    handles += _decorate_time_axis(ax, run)
    ax.set_ylabel("min pairwise distance (m)")
    ax.set_title(_full_title(title, "minimum vehicle separation"))
    _outside_legend(fig, handles)
    return _save(fig, path)


def _plot_disturbance(run: _Run, path: Path, title: str) -> Path:
    fig = _new_figure(12.0, 8.0)
    axes = fig.subplots(3, 1, sharex=True)
    colours = _vehicle_colours(run.n_vehicles)
    # The paper's disturbance is common to all vehicles; draw one true line if so.
    shared_truth = run.n_vehicles <= 1 or bool(
        np.allclose(run.dist_true_mps2, run.dist_true_mps2[:, :1, :], atol=1e-9)
    )
    handles: list[object] = []
    for axis_k, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        for i in range(run.n_vehicles):
            t_d, y_d = _decimate_envelope(run.t_s, run.dist_hat_mps2[:, i, axis_k])
            (ln,) = ax.plot(
                t_d,
                y_d,
                color=colours[i],
                lw=1.0,
                alpha=0.9,
                label=f"estimate, {_vehicle_label(run, i)}",
                zorder=3,
            )
            if axis_k == 0:
                handles.append(ln)
        truth_vehicles = range(1) if shared_truth else range(run.n_vehicles)
        for n_drawn, i in enumerate(truth_vehicles):
            t_d, y_d = _decimate_envelope(run.t_s, run.dist_true_mps2[:, i, axis_k])
            label = "true" if shared_truth else "true (each vehicle)"
            (ln,) = ax.plot(t_d, y_d, color="k", lw=1.3, label=label, zorder=4)
            if axis_k == 0 and n_drawn == 0 and run.n_vehicles:
                handles.insert(0, ln)
        extra = _decorate_time_axis(ax, run)
        if axis_k == 0:
            handles += extra
        if axis_k < 2:
            ax.set_xlabel("")
        ax.set_ylabel(f"d_{name} (m/s²)")
    fig.suptitle(_full_title(title, "translational disturbance: true vs estimated"))
    _outside_legend(fig, handles)
    return _save(fig, path)


# --------------------------------------------------------------------------- public


def write_plots(
    traj: Trajectory | Mapping[str, np.ndarray], out_dir: Path, title: str = ""
) -> tuple[list[Path], dict[str, str]]:
    """Write the six PNG plots of one run into ``out_dir``.

    ``traj`` is a Trajectory (or the arrays of a ``trajectory.npz``, read as
    one); it is not modified. ``title`` (e.g. "scenario 1, proposed") prefixes every plot
    title. Returns the paths written, in :data:`PLOT_FILE_NAMES` order, and the
    plots that failed ({file name: why}): a plot that raises is left out and
    named, the others are still drawn. Samples with non-finite values are
    skipped. A trajectory that is not one (missing or misshaped arrays) raises.
    """
    run = _Run.from_trajectory(
        traj if isinstance(traj, Trajectory) else Trajectory.from_mapping(traj)
    )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    speed_mps = np.linalg.norm(run.vel_enu_mps, axis=-1)
    tracking_error_m = np.linalg.norm(run.pos_enu_m - run.slot_enu_m, axis=-1)
    top, v3d, speed, track, sep, dist = PLOT_FILE_NAMES
    jobs: list[tuple[str, Callable[[Path], Path]]] = [
        (top, lambda path: _plot_top_view(run, path, title)),
        (v3d, lambda path: _plot_view_3d(run, path, title)),
        (
            speed,
            lambda path: _plot_per_vehicle_series(
                run, speed_mps, "speed |v| (m/s)", "vehicle speed", path, title
            ),
        ),
        (
            track,
            lambda path: _plot_per_vehicle_series(
                run,
                tracking_error_m,
                "tracking error |p − slot| (m)",
                "formation tracking error",
                path,
                title,
            ),
        ),
        (sep, lambda path: _plot_separation(run, path, title)),
        (dist, lambda path: _plot_disturbance(run, path, title)),
    ]
    written: list[Path] = []
    failed: dict[str, str] = {}
    for name, draw in jobs:
        if len(run.t_s) == 0:
            failed[name] = "no finite samples to draw"
            continue
        try:
            written.append(draw(out_dir / name))
        except Exception as exc:  # one figure's failure must not lose the others
            failed[name] = f"{type(exc).__name__}: {exc}"
    return written, failed

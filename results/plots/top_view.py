"""The top view of a run: obstacle footprints (the closest approach of a
moving one solid, other times faint), the leader and the vehicles' tracks, the
start, and formation snapshots, at true scale."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon

from results.plots.base import (
    _OBSTACLE_COLOURS,
    FAINT_FOOTPRINTS_PER_MOVING_OBSTACLE,
    MAX_POINTS_PER_SERIES,
    TOP_VIEW_AXES_WIDTH_IN,
    TOP_VIEW_WIDTH_IN,
    _closest_approach_index,
    _formation_snapshot_times_s,
    _full_title,
    _new_figure,
    _outside_legend,
    _Run,
    _save,
    _stride_indices,
    _vehicle_colours,
    _vehicle_label,
)

TOP_VIEW_MARGIN_M = 3.0
Colours = list[tuple[float, float, float, float]]


def _plot_top_view(run: _Run, path: Path, title: str) -> Path:
    fig = _new_figure(TOP_VIEW_WIDTH_IN, 6.0)
    ax = fig.add_subplot()
    colours = _vehicle_colours(run.n_vehicles)
    idx = _stride_indices(len(run.t_s), MAX_POINTS_PER_SERIES)
    obstacle_handles = _draw_obstacles(ax, run, idx)
    _draw_tracks(ax, run, idx, colours)
    handles: list[object] = [
        ln for ln in ax.get_lines() if not str(ln.get_label()).startswith("_")
    ]
    handles += obstacle_handles + _draw_start(ax, run, colours) + _draw_snapshots(ax, run, colours)
    _frame(fig, ax, run)
    ax.set_title(_full_title(title, "top view (x-y, ENU)"))
    _outside_legend(fig, handles)
    return _save(fig, path)


def _draw_obstacles(ax: Axes, run: _Run, idx: np.ndarray) -> list[object]:
    """Each obstacle's footprint at the vehicles' closest approach (a moving
    one also faint at other times, with its centre's track); legend handles."""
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
    return handles


def _draw_tracks(ax: Axes, run: _Run, idx: np.ndarray, colours: Colours) -> None:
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


def _draw_start(ax: Axes, run: _Run, colours: Colours) -> list[object]:
    if not len(run.t_s):
        return []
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
    start = Line2D(
        [], [], color="0.5", marker="^", ls="none", markeredgecolor="k", markersize=8, label="start"
    )
    return [start]


def _draw_snapshots(ax: Axes, run: _Run, colours: Colours) -> list[object]:
    """The formation's outline at a few times, labelled with the time."""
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
    if not snapshots:
        return []
    snap = Line2D(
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
    return [snap]


def _frame(fig: Figure, ax: Axes, run: _Run) -> None:
    """True scale, with the figure height fitted to the data so a long straight run does
    not leave most of the image empty. Width left for the axes once the outside legend
    and labels are placed is about TOP_VIEW_AXES_WIDTH_IN. The view frames the
    vehicles and the leader (plus a margin); far-off obstacle tracks are clipped."""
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

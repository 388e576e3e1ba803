"""The 3D view of a run: the obstacles' meshes at the vehicles' closest
approach, the leader and the vehicles' tracks."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from results.plots.base import (
    _OBSTACLE_COLOURS,
    MAX_FACES_3D_PER_OBSTACLE,
    MAX_POINTS_PER_SERIES,
    _closest_approach_index,
    _full_title,
    _new_figure,
    _outside_legend,
    _Run,
    _save,
    _stride_indices,
    _vehicle_colours,
    _vehicle_label,
)


def _plot_view_3d(run: _Run, path: Path, title: str) -> Path:
    fig = _new_figure(12.0, 6.5)
    ax = fig.add_subplot(projection="3d")
    colours = _vehicle_colours(run.n_vehicles)
    idx = _stride_indices(len(run.t_s), MAX_POINTS_PER_SERIES)
    points: list[np.ndarray] = [run.pos_enu_m[idx].reshape(-1, 3), run.leader_pos_enu_m[idx]]

    handles: list[object] = _draw_obstacles(ax, run, idx, points)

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

    _fit_axes(ax, points)
    ax.view_init(elev=28.0, azim=-65.0)
    ax.set_xlabel("x east (m)", labelpad=10)
    ax.set_ylabel("y north (m)", labelpad=8)
    ax.set_zlabel("z up (m)", labelpad=6)
    ax.set_title(_full_title(title, "3D view (ENU)"))
    _outside_legend(fig, handles)
    return _save(fig, path)


def _draw_obstacles(ax: Any, run: _Run, idx: np.ndarray, points: list[np.ndarray]) -> list[object]:
    """Each obstacle at the vehicles' closest approach (moving ones also their
    centre track); adds what the axes must show to points, returns legend handles."""
    handles: list[object] = []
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
    return handles


def _fit_axes(ax: Any, points: list[np.ndarray]) -> None:
    """Equal-ish aspect: true scale, except that no axis is squashed below 1/3 of
    the longest (a 60 m straight run would otherwise flatten y and z into a line)."""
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

"""The time series of a run: per-vehicle speed and tracking error, the
minimum separation against the safety distance, the disturbance and its
estimate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from results.plots.base import (
    _SAFETY_COLOUR,
    _decimate_envelope,
    _decorate_time_axis,
    _full_title,
    _min_pairwise_distance_m,
    _new_figure,
    _outside_legend,
    _Run,
    _save,
    _vehicle_colours,
    _vehicle_label,
)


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



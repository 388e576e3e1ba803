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

from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from results.plots.base import _Run
from results.plots.series import _plot_disturbance, _plot_per_vehicle_series, _plot_separation
from results.plots.top_view import _plot_top_view
from results.plots.view_3d import _plot_view_3d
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

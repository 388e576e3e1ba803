"""`swarm-sitl replay DIR`: a recorded run in the browser view, with a time
slider and a playback speed.

It reads the run's `trajectory.npz` (written by `swarm-sitl run`, `gcs` and
`launch`: positions, attitudes, slots, leader and obstacle poses at 50 Hz, and
the obstacle meshes) and draws it with the live view's scene
(gcs/web/scene.py). At slider time t it shows the last sample at or before t,
as recorded (no interpolation), and the trail of the samples before it. The
communication graph and the zone radii come from the scenario (`--scenario`, or
the built-in named in metrics.json); without it the graph is left out and the
zones use the default radii.

The tlogs are not read: their timestamps are arrival wall-clock times with no
mission-time anchor in a real-time run, and every quantity drawn is already in
trajectory.npz at the mission time.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser
import viser.uplot as uplot

from gcs.web.panel import X_SECONDS
from gcs.web.scene import (
    FleetScene,
    ObstacleProbe,
    SceneFrame,
    SceneObstacle,
    alert_levels,
    hex_colour,
    separation_m,
)
from results.trajectory import Trajectory, TrajectoryError
from vehicle_sim.formation.law import FormationGains
from world.scenario import (
    SAFETY_DISTANCE_M,
    Scenario,
    ScenarioError,
    builtin_scenarios,
    load_scenario,
)

PERIOD_S = 0.05
TRAIL_POINTS = 50
TRAIL_PERIOD_S = 0.2
CONTACT_M = 0.06  # body_radius_m of the default airframe


class ReplayError(Exception):
    """The folder holds no readable recorded run."""


@dataclass(frozen=True)
class Recording:
    t: np.ndarray
    pos_enu_m: np.ndarray
    q_wxyz: np.ndarray
    vel_enu_mps: np.ndarray
    slot_enu_m: np.ndarray
    leader_enu_m: np.ndarray
    obstacle_pos_enu_m: np.ndarray
    obstacle_yaw_rad: np.ndarray
    obstacles: tuple[SceneObstacle, ...]
    scenario_name: str

    @property
    def n_vehicles(self) -> int:
        return int(self.pos_enu_m.shape[1])

    def index_at(self, t_s: float) -> int:
        """The last sample at or before t_s (the first one before the start)."""
        k = int(np.searchsorted(self.t, t_s + 1e-9, side="right")) - 1
        return min(max(k, 0), len(self.t) - 1)

    def trail_at(self, t_s: float) -> np.ndarray:
        """(N, K, 3): positions at t_s - j TRAIL_PERIOD_S, oldest first."""
        times = t_s - TRAIL_PERIOD_S * np.arange(TRAIL_POINTS - 1, -1, -1)
        idx = np.searchsorted(self.t, times + 1e-9, side="right") - 1
        pts = self.pos_enu_m[np.clip(idx, 0, len(self.t) - 1)]  # (K, N, 3)
        pts = np.where((idx >= 0)[:, None, None], pts, np.nan)
        return np.transpose(pts, (1, 0, 2))


def load_recording(run_dir: Path) -> Recording:
    path = run_dir / "trajectory.npz"
    if not path.is_file():
        raise ReplayError(f"{run_dir}: no trajectory.npz (the folder of a run is expected)")
    try:
        traj = Trajectory.load(path)
    except TrajectoryError as exc:
        raise ReplayError(str(exc)) from None
    t = traj.t
    if len(t) == 0 or np.any(np.diff(t) < 0):
        raise ReplayError(f"{path}: 't' must be a non-empty increasing 1-D array")
    opos, oyaw = traj.obstacle_pos_enu_m, traj.obstacle_yaw_rad
    obstacles = tuple(
        SceneObstacle(
            ob.name,
            ob.vertices_m,
            ob.faces,
            bool(np.ptp(opos[:, k], axis=0).max() > 0 or np.ptp(oyaw[:, k]) > 0),
        )
        for k, ob in enumerate(traj.obstacles)
    )
    scenario_name = ""
    metrics = run_dir / "metrics.json"
    if metrics.is_file():
        with contextlib.suppress(OSError, ValueError, AttributeError):
            scenario_name = str(json.loads(metrics.read_text()).get("scenario", ""))
    return Recording(
        t,
        traj.pos_enu_m,
        traj.q_wxyz,
        traj.vel_enu_mps,
        traj.slot_enu_m,
        traj.leader_pos_enu_m,
        opos,
        oyaw,
        obstacles,
        scenario_name,
    )


def _scenario_for(rec: Recording, name: str | None) -> Scenario | None:
    candidate = name or (rec.scenario_name if rec.scenario_name in builtin_scenarios() else "")
    if not candidate:
        return None
    try:
        scn = load_scenario(candidate)
    except ScenarioError:
        if name:
            raise
        return None
    return scn if scn.n_vehicles == rec.n_vehicles else None


class ReplayView:
    """The replay's server, scene and panel; `step(now_s)` advances and draws."""

    def __init__(
        self,
        rec: Recording,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        speed: float = 1.0,
        scenario: Scenario | None = None,
    ) -> None:
        self.rec = rec
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: we print one line
            self.server = viser.ViserServer(host=host, port=port, verbose=False, label="replay")
        self.host = host
        n = rec.n_vehicles
        g = scenario.formation if scenario is not None else FormationGains()
        edges, links = [], []
        if scenario is not None:
            edges = [(j, i) for i in range(n) for j, _ in scenario.topology.in_neighbours(i)]
            links = [i for i, w in enumerate(scenario.topology.leader_weights) if w > 0.0]
        self.contact_m = (
            scenario.vehicle.airframe.body_radius_m if scenario is not None else CONTACT_M
        )
        self.prohibited_m = g.obstacle_zone.prohibited_m
        self.scene = FleetScene(
            self.server,
            n,
            rec.obstacles,
            neighbour_edges=edges,
            leader_links=links,
            vehicle_zone_m=(g.vehicle_zone.prohibited_m, g.vehicle_zone.avoidance_m),
            obstacle_zone_m=(g.obstacle_zone.prohibited_m, g.obstacle_zone.avoidance_m),
            trail_points=TRAIL_POINTS,
        )
        self.probe = ObstacleProbe(rec.obstacles)
        self.playing = False
        self._build_panel(speed, scenario is not None)
        self.drawn_t_s = math.nan
        self._last_now = math.nan
        self.scene.centre_camera(rec.leader_enu_m[0])

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.server.get_port()}"

    def _build_panel(self, speed: float, have_scenario: bool) -> None:
        gui = self.server.gui
        rec = self.rec
        dt = float(np.median(np.diff(rec.t))) if len(rec.t) > 1 else 0.02
        self.status = gui.add_markdown("")
        self.slider = gui.add_slider(
            "time [s]", float(rec.t[0]), float(rec.t[-1]), dt, float(rec.t[0])
        )
        self.play = gui.add_button("Play")
        self.speed = gui.add_slider("playback speed", 0.1, 10.0, 0.1, speed)

        def toggle(_e: object) -> None:
            self.playing = not self.playing
            self.play.label = "Pause" if self.playing else "Play"

        self.play.on_click(toggle)
        with gui.add_folder("View"):
            graph = gui.add_checkbox(
                "communication graph", have_scenario, disabled=not have_scenario
            )
            graph.on_update(lambda _e: self.scene.set_graph_visible(graph.value))
            zones = gui.add_checkbox("avoidance / prohibited zones", False)
            zones.on_update(lambda _e: self.scene.set_zones_visible(zones.value))
            follow = gui.add_checkbox("camera follows the leader", True)

            def set_follow(_e: object) -> None:
                self.scene.follow = follow.value

            follow.on_update(set_follow)
        self.scene.set_graph_visible(have_scenario)
        with gui.add_folder("Whole run"):
            err = np.linalg.norm(rec.pos_enu_m - rec.slot_enu_m, axis=2)
            speeds = np.linalg.norm(rec.vel_enu_mps, axis=2)
            step = max(1, len(rec.t) // 2000)  # at most ~2000 points per plot
            ts = rec.t[::step]
            sep = np.array([np.min(separation_m(p)) for p in rec.pos_enu_m[::step]])
            x = uplot.Series(label="t [s]")
            per = tuple(
                uplot.Series(label=f"{i + 1}", stroke=hex_colour(c), width=1.5)
                for i, c in enumerate(self.scene.colours)
            )
            gui.add_uplot(
                (ts, *err[::step].T),
                (x, *per),
                title="tracking error [m]",
                scales=X_SECONDS,
                aspect=1.6,
            )
            gui.add_uplot(
                (ts, sep, np.full(len(ts), SAFETY_DISTANCE_M)),
                (
                    x,
                    uplot.Series(label="min separation", stroke="#1f5fbf", width=2),
                    uplot.Series(label="0.7 m", stroke="#e61414", width=1.5, dash=(6, 4)),
                ),
                title="minimum separation [m]",
                scales=X_SECONDS,
                aspect=1.6,
            )
            gui.add_uplot(
                (ts, *speeds[::step].T),
                (x, *per),
                title="speed [m/s]",
                scales=X_SECONDS,
                aspect=1.6,
            )

    def frame_at(self, t_s: float) -> SceneFrame:
        rec = self.rec
        k = rec.index_at(t_s)
        pos = rec.pos_enu_m[k]
        nearest = separation_m(pos)
        clearance = self.probe.clearance_m(
            pos, rec.obstacle_pos_enu_m[k], rec.obstacle_yaw_rad[k], self.prohibited_m
        )
        return SceneFrame(
            float(rec.t[k]),
            pos,
            rec.q_wxyz[k],
            rec.leader_enu_m[k],
            rec.slot_enu_m[k],
            rec.obstacle_pos_enu_m[k],
            rec.obstacle_yaw_rad[k],
            alert_levels(nearest, clearance, SAFETY_DISTANCE_M, self.contact_m, self.prohibited_m),
            rec.trail_at(float(rec.t[k])),
        )

    def step(self, now_s: float) -> None:
        """Advance the playback (if playing) by the wall time since the last call
        times the speed, and draw the slider's time if it changed."""
        rec = self.rec
        if self.playing and math.isfinite(self._last_now):
            t = float(self.slider.value) + (now_s - self._last_now) * float(self.speed.value)
            if t >= rec.t[-1]:
                t = float(rec.t[-1])
                self.playing = False
                self.play.label = "Play"
            self.slider.value = t  # type: ignore[misc]  # (the setter exists)
        self._last_now = now_s
        t = float(self.slider.value)
        if t == self.drawn_t_s:
            return
        f = self.frame_at(t)
        self.scene.show(f)
        self.scene.centre_camera(f.leader_enu_m)
        have = ~np.isnan(f.pos_enu_m[:, 0])
        sep = separation_m(f.pos_enu_m)[have]
        sep_text = f"{sep.min():.2f} m" if len(sep) > 1 else "-"
        self.status.content = (
            f"**t = {f.t_s:.2f} / {rec.t[-1]:.1f} s** · {rec.scenario_name or 'run'} · "
            f"{rec.n_vehicles} vehicles · min separation {sep_text}"
        )
        self.drawn_t_s = t

    def close(self) -> None:
        self.server.stop()


def serve_replay(
    run_dir: Path,
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    speed: float = 1.0,
    scenario: str | None = None,
) -> int:
    """Serve the replay until Ctrl-C or SIGTERM."""
    rec = load_recording(run_dir)
    try:
        scn = _scenario_for(rec, scenario)
    except ScenarioError as exc:
        raise ReplayError(str(exc)) from None
    view = ReplayView(rec, host=host, port=port, speed=speed, scenario=scn)
    note = "" if view.server.get_port() == port else f" (port {port} was busy)"
    print(
        f"replay: {run_dir} ({rec.n_vehicles} vehicles, {rec.t[-1]:.1f} s) at {view.url}{note}"
        " (Ctrl-C to stop)",
        flush=True,
    )
    try:
        while True:
            view.step(time.monotonic())
            time.sleep(PERIOD_S)
    except KeyboardInterrupt:
        return 0
    finally:
        view.close()

"""The ground station's browser view: a viser server owned by the ground station.

What it shows is what the station received: vehicle positions, velocities and
attitudes from LOCAL_POSITION_NED and ATTITUDE_QUATERNION, battery from
SYS_STATUS (or BATTERY_STATUS), armed state, mode and link health from the
heartbeats (MavHub), all taken from the station's MAVLink hook
(`on_mavlink`); the mission time from the station's clock (real time) or from
the latest VehicleState tick it received over zenoh (lockstep). The leader,
slots and obstacle poses are the station's own (it publishes them).

Threads: every method here but the GUI callbacks runs on the station's thread.
`update(now_s)` is called from the station's loops and redraws at most every
`PERIOD_S` (20 Hz): one batch of scene messages (gcs/web/scene.py), and the
panel (gcs/web/panel.py) at 4 Hz, the plots at 2 Hz. Without a browser
connected the history is kept and the scene refreshed once a second only (what
a new browser gets first; the next round brings it up to date). Buttons
enqueue commands that `between_ticks()` executes on the station's thread
(gcs/web/control.py); in lockstep it also holds the clock while paused.
"""

from __future__ import annotations

import contextlib
import io
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from gcs.commands import PendingCommand
from gcs.mav_hub import HEARTBEAT_TIMEOUT_S
from gcs.web.control import LABELS, CommandQueue, execute, next_phase
from gcs.web.panel import FleetRow, LivePanel, PlotHistory
from gcs.web.scene import (
    FleetScene,
    ObstacleProbe,
    SceneFrame,
    SceneObstacle,
    TrailBuffer,
    alert_levels,
    separation_m,
)
from protocol import frames
from protocol.faults import InputFaults
from protocol.mavlink import decode_px4_custom_mode, mavlink2, mode_name
from protocol.named_values import FORM_AVD_NAME, FormAvd
from world.scenario import SAFETY_DISTANCE_M, Scenario

if TYPE_CHECKING:
    from gcs.station import GroundStation

m = mavlink2
PERIOD_S = 0.05
PANEL_PERIOD_S = 0.25
PLOT_PERIOD_S = 0.5
IDLE_PERIOD_S = 1.0  # scene refresh with no browser connected
HISTORY_PERIOD_S = 0.25  # of mission time
TRAPPED_HOLD_S = 0.5
"""A trapped flag counts this long after its sample [s of mission time]."""


def scene_for(server: viser.ViserServer, scn: Scenario, n: int | None = None) -> FleetScene:
    """The fleet scene of a scenario: obstacles, graph and zones from it."""
    n = scn.n_vehicles if n is None else n
    obstacles = [
        SceneObstacle(
            o.name,
            np.asarray(o.vertices_m),
            np.asarray(o.faces),
            moving=any(v != 0.0 for v in o.motion.vel_enu_mps) or o.motion.yaw_rate_radps != 0.0,
        )
        for o in scn.obstacles
    ]
    topo = scn.topology
    edges = [(j, i) for i in range(n) for j, _ in topo.in_neighbours(i)]
    g = scn.formation
    return FleetScene(
        server,
        n,
        obstacles,
        neighbour_edges=edges,
        leader_links=[i for i, w in enumerate(topo.leader_weights) if w > 0.0],
        vehicle_zone_m=(g.vehicle_zone.prohibited_m, g.vehicle_zone.avoidance_m),
        obstacle_zone_m=(g.obstacle_zone.prohibited_m, g.obstacle_zone.avoidance_m),
    )


class WebView:
    """The browser view of one ground station: its scene, live panel and the
    commands typed into it. `WebView.open` starts the viser server; the
    constructor takes one already running."""

    @classmethod
    def open(
        cls,
        station: GroundStation,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        lockstep: bool = False,
        log: Callable[[str], None] = print,
    ) -> WebView:
        """Start a viser server on host:port (the next free port if it is taken)."""
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: we print one line
            server = viser.ViserServer(host=host, port=port, verbose=False, label="swarm-sitl")
        return cls(station, server, host=host, lockstep=lockstep, log=log)

    def __init__(
        self,
        station: GroundStation,
        server: viser.ViserServer,
        *,
        host: str = "127.0.0.1",
        lockstep: bool = False,
        log: Callable[[str], None] = print,
    ) -> None:
        self.station = station
        scn = station.scenario
        self.n = n = scn.n_vehicles
        self.lockstep = lockstep
        self.log = log
        self.dt_s = scn.vehicle.rates.control_dt_s
        self.host = host
        self.server = server
        self.server.gui.configure_theme(control_width="large")
        self.scene = scene_for(self.server, scn)
        self.scene.centre_camera(np.asarray(scn.leader.at(0.0).pos_enu_m))
        self.probe = ObstacleProbe(self.scene.obstacles)
        self.commands = CommandQueue()
        self.faults = InputFaults("gcs web", log, time.monotonic)
        """Browser input and view updates dropped at the view's boundary."""
        self.panel = LivePanel(
            self.server,
            self.scene,
            lockstep=lockstep,
            send=self.commands.put,
            dt_s=self.dt_s,
            faults=self.faults,
        )
        self._step_lock = threading.Lock()
        nan = math.nan
        self.pos = np.full((n, 3), nan)
        self.vel = np.full((n, 3), nan)
        self.q = np.full((n, 4), nan)
        self.sample_t_s = np.full(n, nan)
        self.battery_pct = np.full(n, -1, dtype=np.int64)
        self.battery_v = np.full(n, nan)
        self.trapped_t_s = np.full(n, -math.inf)
        """Mission time of each vehicle's last FORM_AVD with its trapped bit set."""
        self.trail = TrailBuffer(n)
        self.history = PlotHistory(n)
        self._next_round = self._next_panel = self._next_plot = -math.inf
        self._next_idle_draw = -math.inf
        self._last_hist_t = -math.inf
        self._rtf: deque[tuple[float, float]] = deque(maxlen=80)
        self.feedback: tuple[str, list[PendingCommand]] = ("", [])
        self.rounds = 0
        self.last_frame: SceneFrame | None = None
        self.closed = False
        self.contact_m = scn.vehicle.airframe.body_radius_m
        self.obstacle_prohibited_m = scn.formation.obstacle_zone.prohibited_m

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.server.get_port()}"

    # --- MAVLink in (station thread) -----------------------------------------
    def on_mavlink(self, sysid: int, msg: Any) -> None:
        i = sysid - 1
        if not 0 <= i < self.n:
            return
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            self.pos[i] = frames.ned_to_enu((msg.x, msg.y, msg.z))
            self.vel[i] = frames.ned_to_enu((msg.vx, msg.vy, msg.vz))
            self.sample_t_s[i] = (
                msg.time_boot_ms / 1000.0 if self.lockstep else self.mission_time_s()
            )
        elif kind == "ATTITUDE_QUATERNION":
            self.q[i] = frames.q_ned_frd_to_enu_flu((msg.q1, msg.q2, msg.q3, msg.q4))
        elif kind == "SYS_STATUS":
            self.battery_pct[i] = msg.battery_remaining
            if msg.voltage_battery != 0xFFFF:
                self.battery_v[i] = msg.voltage_battery / 1000.0
        elif kind == "NAMED_VALUE_INT" and _mav_name(msg.name) == FORM_AVD_NAME:
            if int(msg.value) & FormAvd.TRAPPED:
                self.trapped_t_s[i] = (
                    msg.time_boot_ms / 1000.0 if self.lockstep else self.mission_time_s()
                )
        elif kind == "BATTERY_STATUS":
            self.battery_pct[i] = msg.battery_remaining
            if msg.voltages[0] != 0xFFFF:
                self.battery_v[i] = msg.voltages[0] / 1000.0

    def trapped_now(self, t_s: float) -> np.ndarray:
        """(N,) bool: flagged trapped within the last TRAPPED_HOLD_S (the flag
        comes with the 25 Hz samples that have one set)."""
        return np.asarray(t_s - self.trapped_t_s <= TRAPPED_HOLD_S)

    def mission_time_s(self) -> float:
        st = self.station
        if st.mission_t0 is not None:
            return st.mission_time_s()
        if self.lockstep:
            ticks = st.states.get(1)
            if ticks:
                return max(ticks) * self.dt_s  # the latest state received over zenoh
        return 0.0

    # --- the station's hooks ------------------------------------------------------
    def update(self, now_s: float) -> None:
        if now_s < self._next_round:
            return
        self._next_round = now_s + PERIOD_S
        try:
            self.round(now_s)
        except Exception as exc:  # a drawing fault must not end the mission
            self.faults.failed("web update", exc)

    def between_ticks(self) -> None:
        self._run_commands()
        self.update(self.station.clock())
        if not self.lockstep:
            return
        while self.panel.paused and not self._take_step() and not self.closed:
            self.station._pause(0.05)  # the links and the view stay live
            self._run_commands()

    def _take_step(self) -> bool:
        with self._step_lock:
            if self.panel.step_ticks > 0:
                self.panel.step_ticks -= 1
                return True
            return False

    def _run_commands(self) -> None:
        for cmd in self.commands.take():
            try:
                label, sent = execute(self.station, cmd, self.mission_time_s(), self.lockstep)
            except Exception as exc:  # the boundary: one command, never the station
                self.faults.failed(f"web {cmd.kind}", exc)
                label, sent = f"{LABELS.get(cmd.kind, cmd.kind)} failed: {exc}", []
            self.feedback = (label, sent)
            self.log(f"gcs: web: {label}")

    def keep_open(self) -> None:
        """After the mission: keep the links and the view alive until interrupted."""
        self.log(f"gcs: mission over; the view stays at {self.url} (Ctrl-C to stop)")
        while not self.closed:
            self.station._pause(0.05)
            self._run_commands()

    def close(self) -> None:
        self.closed = True
        self.server.stop()

    # --- one update round ----------------------------------------------------------
    def round(self, now_s: float) -> None:
        st = self.station
        scn = st.scenario
        t = self.mission_time_s()
        leader = scn.leader.at(t)
        offsets = np.asarray(scn.schedule.offsets_at(t), dtype=float)
        slots = np.asarray(leader.pos_enu_m) + offsets
        poses = [ob.pose_at(t) for ob in scn.obstacles]
        opos = np.asarray([p for p, _ in poses], dtype=float).reshape(-1, 3)
        oyaw = np.asarray([y for _, y in poses], dtype=float)
        pos = self.pos.copy()
        nearest = separation_m(pos)
        clearance = self.probe.clearance_m(pos, opos, oyaw, self.obstacle_prohibited_m)
        alert = alert_levels(
            nearest, clearance, SAFETY_DISTANCE_M, self.contact_m, self.obstacle_prohibited_m
        )
        alert[(alert == 0) & self.trapped_now(t)] = 3  # violet: held in a concave trap
        err = self._tracking_error_m(scn, pos)
        self.trail.add(t, pos)
        frame = SceneFrame(
            t, pos, self.q.copy(), np.asarray(leader.pos_enu_m), slots, opos, oyaw, alert,
            self.trail.points,
        )  # fmt: skip
        self.last_frame = frame
        self._rtf.append((now_s, t))
        have = ~np.isnan(pos[:, 0])
        min_sep = float(nearest[have].min()) if have.sum() > 1 else math.nan
        if t - self._last_hist_t >= HISTORY_PERIOD_S or t < self._last_hist_t:
            self.history.add(t, err, min_sep, np.linalg.norm(self.vel, axis=1))
            self._last_hist_t = t
        self.rounds += 1
        if not self.server.get_clients():
            if now_s < self._next_idle_draw:
                return  # nobody watching: the scene is kept fresh once a second only
            self._next_idle_draw = now_s + IDLE_PERIOD_S
        self.scene.show(frame)
        if now_s >= self._next_panel:
            self._next_panel = now_s + PANEL_PERIOD_S
            self._show_panel(now_s, t, err, min_sep)
        if now_s >= self._next_plot:
            self._next_plot = now_s + PLOT_PERIOD_S
            self.panel.plots.show(self.history)

    def _tracking_error_m(self, scn: Scenario, pos: np.ndarray) -> np.ndarray:
        """|p_i - (x0 + l_i)| at the time of each vehicle's latest position sample."""
        err = np.full(self.n, math.nan)
        for i in np.flatnonzero(np.isfinite(self.sample_t_s) & ~np.isnan(pos[:, 0])):
            ts = float(self.sample_t_s[i])
            x0 = scn.leader.at(ts).pos_enu_m
            off = scn.schedule.offsets_at(ts)[i]
            err[i] = math.dist(pos[i], (x0[0] + off[0], x0[1] + off[1], x0[2] + off[2]))
        return err

    def real_time_factor(self) -> float:
        if len(self._rtf) < 2:
            return math.nan
        (w0, t0), (w1, t1) = self._rtf[0], self._rtf[-1]
        return (t1 - t0) / (w1 - w0) if w1 > w0 else math.nan

    def _show_panel(self, now_s: float, t: float, err: np.ndarray, min_sep: float) -> None:
        st = self.station
        rows = []
        for vid in range(1, self.n + 1):
            link = st.hub.vehicles.get(vid)
            i = vid - 1
            if link is None:
                rows.append(FleetRow(vid, None, "-", "-", "no heartbeat", False, err[i]))
                continue
            age = now_s - link.last_heartbeat_s
            ok = age < HEARTBEAT_TIMEOUT_S
            pct = int(self.battery_pct[i])
            batt = "-" if pct < 0 else f"{pct} %"
            if pct >= 0 and math.isfinite(self.battery_v[i]):
                batt += f" {self.battery_v[i]:.2f} V"
            mode = mode_name(*decode_px4_custom_mode(link.custom_mode))
            if self.trapped_now(t)[i]:
                mode += " · TRAPPED"
            rows.append(
                FleetRow(
                    vid, link.armed, mode, batt, f"{'ok' if ok else 'LOST'} {age:.1f} s", ok, err[i]
                )
            )
        self.panel.show_rows(rows)
        clock = "lockstep" if self.lockstep else f"real-time clock x{st.speed:g}"
        paused = " · **paused**" if self.lockstep and self.panel.paused else ""
        sep = "-" if not math.isfinite(min_sep) else f"{min_sep:.2f} m"
        self.panel.status.content = (
            f"**t = {t:.1f} / {st.scenario.duration_s:.0f} s** · {clock} · "
            f"running x{self.real_time_factor():.2f} · min separation {sep}{paused}"
        )
        self.scene.centre_camera(np.asarray(st.scenario.leader.at(t).pos_enu_m))
        self.panel.switch_button.disabled = next_phase(st, t) is None
        self.panel.feedback.content = _feedback_text(self.feedback, st.hub.tracker.failed)


def _feedback_text(fb: tuple[str, list[PendingCommand]], failed: list[PendingCommand]) -> str:
    label, sent = fb
    if not label or not sent:
        return label
    counts: dict[str, int] = {}
    for c in sent:
        if c.result is not None:
            key = m.enums["MAV_RESULT"][c.result].name.removeprefix("MAV_RESULT_").lower()
        elif any(c is f for f in failed):
            key = "no answer"
        else:
            key = "waiting"
        counts[key] = counts.get(key, 0) + 1
    return f"{label}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))


def start_web(
    station: GroundStation, host: str, port: int, lockstep: bool, log: Callable[[str], None] = print
) -> WebView:
    """Start the view, hook it into the station and print where it is."""
    t0 = time.perf_counter()
    web = WebView.open(station, host=host, port=port, lockstep=lockstep, log=log)
    station.web = web
    note = "" if web.server.get_port() == port else f" (port {port} was busy)"
    log(f"gcs: web view at {web.url}{note} ({time.perf_counter() - t0:.1f} s to start)")
    return web


def _mav_name(raw: Any) -> str:
    """A MAVLink name field as text (bytes or str, NUL padding dropped)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")

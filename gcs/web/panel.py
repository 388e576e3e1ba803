"""The side panel of the live view: status line, command buttons, view toggles,
fleet table and live plots (viser GUI elements).

Plots are viser's uPlot elements (`gui.add_uplot`): they ship with viser, need
no extra package (Plotly would need the `plotly` package and sends a whole
figure as JSON on each update) and take numpy arrays, so a plot update is one
message of float arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot as uplot

from gcs.web.control import LABELS, WebCommand
from gcs.web.scene import FleetScene, hex_colour
from protocol.faults import InputFaults
from world.scenario import SAFETY_DISTANCE_M

X_SECONDS = {"x": uplot.Scale(time=False)}
"""x is mission time in seconds, not a date."""


@dataclass
class FleetRow:
    vid: int
    armed: bool | None
    mode: str
    battery: str
    link: str
    link_ok: bool
    tracking_error_m: float


class PlotHistory:
    """The last `capacity` samples of the plotted quantities (one per plot period)."""

    def __init__(self, n: int, capacity: int = 240) -> None:
        self.t = np.full(capacity, np.nan)
        self.err = np.full((capacity, n), np.nan)
        self.sep = np.full(capacity, np.nan)
        self.speed = np.full((capacity, n), np.nan)
        self.count = 0

    def add(self, t_s: float, err_m: np.ndarray, sep_m: float, speed_mps: np.ndarray) -> None:
        if self.count and t_s < self.t[-1]:  # time went back (replay seek): start again
            self.t[:] = np.nan
            self.count = 0
        for arr in (self.t, self.err, self.sep, self.speed):
            arr[:-1] = arr[1:]
        self.t[-1], self.err[-1], self.sep[-1], self.speed[-1] = t_s, err_m, sep_m, speed_mps
        self.count = min(self.count + 1, len(self.t))

    def window(self) -> slice:
        return slice(len(self.t) - max(self.count, 1), None)


class Plots:
    def __init__(self, gui: viser.GuiApi, colours: np.ndarray) -> None:
        n = len(colours)
        x = uplot.Series(label="t [s]")
        per_vehicle = tuple(
            uplot.Series(label=f"{i + 1}", stroke=hex_colour(colours[i]), width=1.5)
            for i in range(n)
        )
        empty = np.zeros(1)
        nan = np.full(1, np.nan)
        self.err = gui.add_uplot(
            (empty,) + (nan,) * n,
            (x, *per_vehicle),
            title="tracking error [m]",
            scales=X_SECONDS,
            aspect=1.6,
        )
        self.sep = gui.add_uplot(
            (empty, nan, nan),
            (
                x,
                uplot.Series(label="min separation", stroke="#1f5fbf", width=2),
                uplot.Series(label="0.7 m", stroke="#e61414", width=1.5, dash=(6, 4)),
            ),
            title="minimum separation [m]",
            scales=X_SECONDS,
            aspect=1.6,
        )
        self.speed = gui.add_uplot(
            (empty,) + (nan,) * n,
            (x, *per_vehicle),
            title="speed [m/s]",
            scales=X_SECONDS,
            aspect=1.6,
        )

    def show(self, h: PlotHistory) -> None:
        w = h.window()
        t = h.t[w]
        self.err.data = (t, *(h.err[w].T))
        self.sep.data = (t, h.sep[w], np.full(len(t), SAFETY_DISTANCE_M))
        self.speed.data = (t, *(h.speed[w].T))


def fleet_table_html(rows: Sequence[FleetRow], colours: np.ndarray) -> str:
    head = "".join(
        f"<th style='text-align:left;padding:0 4px'>{h}</th>"
        for h in ("id", "armed", "mode", "battery", "link", "err m")
    )
    body = []
    for r in rows:
        sw = hex_colour(colours[r.vid - 1])
        armed = "?" if r.armed is None else ("yes" if r.armed else "no")
        err = "-" if not np.isfinite(r.tracking_error_m) else f"{r.tracking_error_m:.2f}"
        link_style = "" if r.link_ok else "color:#e61414;font-weight:bold"
        body.append(
            f"<tr><td><span style='color:{sw}'>&#9632;</span> {r.vid}</td><td>{armed}</td>"
            f"<td>{r.mode}</td><td>{r.battery}</td><td style='{link_style}'>{r.link}</td>"
            f"<td>{err}</td></tr>"
        )
    return (
        "<table style='font-size:12px;width:100%;border-collapse:collapse'>"
        f"<tr>{head}</tr>{''.join(body)}</table>"
    )


MAX_STEP_S = 10.0
"""The longest lockstep Step the panel takes."""


def _sender(send: Callable[[WebCommand], None], cmd: WebCommand) -> Callable[[object], None]:
    def on_click(_event: object) -> None:
        send(cmd)

    return on_click


def _vehicle_number(text: object) -> int:
    """The vehicle a Land one request names; 0 (no such vehicle, which the
    command reports in the panel) for anything that is not a number, as a
    browser may send anything."""
    try:
        return int(str(text))
    except ValueError:
        return 0


def _step_ticks(step_s: object, dt_s: float) -> int:
    """Ticks of one Step press (a browser may send anything as the number)."""
    value = float(str(step_s))
    if not (math.isfinite(value) and dt_s <= value <= MAX_STEP_S):
        raise ValueError(f"step {step_s!r} s outside {dt_s:g}..{MAX_STEP_S:g} s")
    return max(1, round(value / dt_s))


class LivePanel:
    """Buttons enqueue `WebCommand`s through `send`; pause/step set flags read by
    the station thread (plain attribute writes: atomic under the GIL)."""

    def __init__(
        self,
        server: viser.ViserServer,
        scene: FleetScene,
        *,
        lockstep: bool,
        send: Callable[[WebCommand], None],
        dt_s: float,
        faults: InputFaults,
    ) -> None:
        """Every callback runs inside `faults`' boundary: whatever a browser
        sends, an exception is counted and logged and the view goes on."""
        gui = server.gui
        n = scene.n
        guard = faults.guarded
        self.status = gui.add_markdown("**t = 0.0 s** · waiting for vehicles")
        self.feedback = gui.add_markdown("")
        with gui.add_folder("Commands"):
            for kind in ("arm_all", "takeoff", "start_formation", "switch_formation", "land_all"):
                b = gui.add_button(LABELS[kind], color="red" if kind == "land_all" else None)
                b.on_click(guard(f"web {kind}", _sender(send, WebCommand(kind))))
                if kind == "switch_formation":
                    self.switch_button = b
            self.land_vid = gui.add_dropdown("vehicle", [str(i) for i in range(1, n + 1)])
            land_one = gui.add_button(LABELS["land_one"])
            land_one.on_click(
                guard(
                    "web land_one",
                    lambda _e: send(WebCommand("land_one", _vehicle_number(self.land_vid.value))),
                )
            )
        self.paused = False
        self.step_ticks = 0
        with gui.add_folder("Lockstep clock", visible=lockstep):
            hint = None if lockstep else "real-time clock: the vehicles fly on their own clocks"
            self.pause_button = gui.add_button("Pause", disabled=not lockstep, hint=hint)
            self.step_s = gui.add_number(
                "step [s]", 0.1, min=dt_s, max=10.0, step=dt_s, disabled=not lockstep
            )
            self.step_button = gui.add_button("Step", disabled=True, hint=hint)

            def toggle(_e: object) -> None:
                self.paused = not self.paused
                self.pause_button.label = "Resume" if self.paused else "Pause"
                self.step_button.disabled = not self.paused

            def step(_e: object) -> None:
                self.step_ticks += _step_ticks(self.step_s.value, dt_s)

            self.pause_button.on_click(guard("web pause", toggle))
            self.step_button.on_click(guard("web step", step))
        with gui.add_folder("View"):
            graph = gui.add_checkbox("communication graph", True)
            graph.on_update(guard("web graph", lambda _e: scene.set_graph_visible(graph.value)))
            zones = gui.add_checkbox("avoidance / prohibited zones", False)
            zones.on_update(guard("web zones", lambda _e: scene.set_zones_visible(zones.value)))
            follow = gui.add_checkbox("camera follows the leader", True)

            def set_follow(_e: object) -> None:
                scene.follow = follow.value

            follow.on_update(guard("web follow", set_follow))
        with gui.add_folder("Fleet"):
            self.table = gui.add_html(fleet_table_html([], scene.colours))
        with gui.add_folder("Plots"):
            self.plots = Plots(gui, scene.colours)
        self.colours = scene.colours
        self._table_html = ""

    def show_rows(self, rows: Sequence[FleetRow]) -> None:
        html = fleet_table_html(rows, self.colours)
        if html != self._table_html:
            self.table.content = html
            self._table_html = html

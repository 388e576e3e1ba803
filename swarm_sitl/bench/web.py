"""The browser view's cost on the ground station's thread (part of `bench sitl`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from world.fleets import fleet_scenario_text
from world.scenario import load_scenario


def bench_web(
    n_vehicles: int = 32,
    rounds: int = 200,
    period_s: float = 0.05,
    console: Console | None = None,
) -> dict[str, float]:
    """The browser view's cost on the ground station's thread (gcs/web/view.py): a
    real GroundStation and WebView (viser server on a free port) for a fleet of
    `n_vehicles` with paper-dynamic's three moving obstacles, one websocket
    client reading everything the server sends (standing in for a browser), and
    synthetic LOCAL_POSITION_NED + ATTITUDE_QUATERNION for every vehicle before
    each round. Reports the Python time of one update round (scene, and panel
    and plots when due), the time per MAVLink message of the view's hook, the
    process CPU (viser's sending thread included) and the bytes sent."""
    import tempfile

    con = console or Console()
    with tempfile.TemporaryDirectory() as tmp:  # the station reads the file when it publishes
        gs, web, scn = _station_with_view(n_vehicles, Path(tmp))
        reader = _BrowserStandIn(web.server.get_port())
        try:
            deadline = time.monotonic() + 10.0
            while not web.server.get_clients() and time.monotonic() < deadline:
                time.sleep(0.05)  # connected, backlog sent
            row = _rounds(gs, web, scn, n_vehicles, rounds, period_s, reader)
        finally:
            reader.close()
            web.close()
            gs.close()
    _print_row(con, row, n_vehicles, rounds)
    return row


def _station_with_view(n_vehicles: int, folder: Path) -> tuple[Any, Any, Any]:
    import socket
    import tomllib

    from gcs.station import GroundStation
    from gcs.web.control import toml_dumps
    from gcs.web.view import WebView
    from protocol.ports import PortPlan, free_port_offset
    from world.scenario import SCENARIO_DIR

    obstacles = tomllib.loads((SCENARIO_DIR / "paper-dynamic.toml").read_text())["obstacles"]
    text = fleet_scenario_text(n_vehicles, 600.0) + toml_dumps({"obstacles": obstacles})
    path = folder / f"web-{n_vehicles}.toml"
    path.write_text(text)
    scn = load_scenario(str(path))
    offset = free_port_offset(n_vehicles)
    gs = GroundStation.open(scn, "proposed", PortPlan(offset), f"benchweb{offset}", None)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        web_port = s.getsockname()[1]
    web = WebView.open(gs, port=web_port, lockstep=False)
    gs.web = web
    return gs, web, scn


class _BrowserStandIn:
    """A websocket client that reads everything the view sends, counting bytes."""

    def __init__(self, port: int) -> None:
        import threading

        self.received = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, args=(port,), daemon=True)
        self._thread.start()

    def _read(self, port: int) -> None:
        import msgspec
        import viser
        from websockets.sync.client import connect

        url = f"ws://127.0.0.1:{port}"
        with connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:  # type: ignore[list-item]
            # a browser counts as connected once it reports its camera
            camera = {
                "type": "ViewerCameraMessage",
                "wxyz": (1.0, 0.0, 0.0, 0.0),
                "position": (-5.0, -7.0, 6.0),
                "fov": 1.0,
                "near": 0.01,
                "far": 1000.0,
                "image_height": 850,
                "image_width": 1400,
                "look_at": (0.0, 0.0, 2.0),
                "up_direction": (0.0, 0.0, 1.0),
            }
            ws.send(msgspec.msgpack.encode(camera))
            while not self._stop.is_set():
                try:
                    self.received += len(ws.recv(timeout=0.2))
                except TimeoutError:
                    continue

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)


def _rounds(
    gs: Any, web: Any, scn: Any, n: int, rounds: int, period_s: float, reader: _BrowserStandIn
) -> dict[str, float]:
    """Feed every vehicle's telemetry to the view's hook and time its rounds."""
    import math

    from gcs.mav_hub import VehicleLinkState
    from protocol.mavlink import FORMATION_MODE, px4_custom_mode
    from protocol.mavlink import mavlink2 as mav

    now = gs.clock()
    gs.mission_t0 = now
    mode = px4_custom_mode(*FORMATION_MODE)
    for v in range(1, n + 1):
        gs.hub.vehicles[v] = VehicleLinkState(v, ("127.0.0.1", 1), now, True, mode)
    costs, tap = [], []
    bytes0, cpu0, wall0 = reader.received, time.process_time(), time.perf_counter()
    for k in range(rounds):
        t = k * period_s
        ls = scn.leader.at(t)
        offs = scn.schedule.offsets_at(t)
        t_tap = time.perf_counter()
        for v in range(1, n + 1):
            x, y, z = (ls.pos_enu_m[i] + offs[v - 1][i] + 0.05 * math.sin(t + v) for i in range(3))
            web.on_mavlink(
                v, mav.MAVLink_local_position_ned_message(int(t * 1000), y, x, -z, 0.6, 0.0, 0.0)
            )
            yaw = 0.3 * math.sin(0.5 * t + v)
            q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
            web.on_mavlink(v, mav.MAVLink_attitude_quaternion_message(int(t * 1000), *q, 0, 0, 0))
        tap.append((time.perf_counter() - t_tap) / (2 * n))
        for link in gs.hub.vehicles.values():
            link.last_heartbeat_s = gs.clock()
        t0 = time.perf_counter()
        web.round(gs.clock())
        costs.append(time.perf_counter() - t0)
        time.sleep(max(0.0, period_s - (time.perf_counter() - t_tap)))
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    c = np.asarray(costs) * 1000.0
    return {
        "vehicles": float(n),
        "round_median_ms": float(np.median(c)),
        "round_p99_ms": float(np.percentile(c, 99)),
        "round_mean_ms": float(c.mean()),
        "round_cpu_pct_at_rate": float(100.0 * c.mean() / 1000.0 / period_s),
        "tap_us_per_message": float(np.median(tap) * 1e6),
        "process_cpu_pct": float(100.0 * cpu / wall),
        "sent_kB_per_s": float((reader.received - bytes0) / wall / 1000.0),
        "rate_hz": 1.0 / period_s,
    }


def _print_row(con: Console, row: dict[str, float], n_vehicles: int, rounds: int) -> None:
    table = Table(
        title=f"browser view, {n_vehicles} vehicles, {rounds} rounds at {row['rate_hz']:.0f} Hz"
    )
    for col in (
        "round median ms",
        "p99 ms",
        "mean ms",
        "% core (rounds)",
        "hook us/msg",
        "process CPU %",
        "kB/s sent",
    ):
        table.add_column(col, justify="right")
    table.add_row(
        f"{row['round_median_ms']:.2f}",
        f"{row['round_p99_ms']:.2f}",
        f"{row['round_mean_ms']:.2f}",
        f"{row['round_cpu_pct_at_rate']:.1f}",
        f"{row['tap_us_per_message']:.1f}",
        f"{row['process_cpu_pct']:.1f}",
        f"{row['sent_kB_per_s']:.0f}",
    )
    con.print(table)
    con.print(
        "A round: scene (one batched vehicle mesh, trails, graph, slots, leader, moving "
        "obstacles), the panel at 4 Hz and the plots at 2 Hz. Process CPU includes viser's "
        "sending thread and the reading client."
    )

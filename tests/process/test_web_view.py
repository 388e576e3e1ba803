"""The browser view (gcs/web*.py) and the replay (swarm_sitl/replay.py).

The end-to-end tests run real processes and a real browser: a `swarm-sitl
launch` of paper-dynamic in real time with its web view, opened in headless
Chromium (Debian's `chromium`, driven by Playwright), and `swarm-sitl replay`
of a recorded run. The server's scene is read the way a browser gets it: a
websocket client connects to the viser server, which sends its whole current
scene and GUI state to every new client (ending with ReplayDoneMessage); the
messages are decoded with msgspec and zstandard (viser's own wire format).
Whether the vehicles land is checked over MAVLink by a listener on their API
links (the MAVSDK ports), independent of the ground station.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from websockets.sync.client import connect

from protocol import frames
from protocol.mavlink import decode_px4_custom_mode, mavlink2, new_parser, parse_datagram
from protocol.ports import PortPlan, free_port_offset
from swarm_sitl.replay import Recording, load_recording
from world.scenario import SCENARIO_DIR

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = ROOT / "test-artifacts"  # git-ignored
m = mavlink2


# --- pure parts -------------------------------------------------------------------








# --- helpers for the end-to-end tests ------------------------------------------------
def _decode_frame(raw: bytes) -> list[dict[str, Any]]:
    """One server-to-client websocket frame: zstd-compressed msgpack, then the raw
    arrays, each 8-byte aligned (viser's hybrid format)."""
    n_inner = int.from_bytes(raw[0:8], "little")
    n_packed = int.from_bytes(raw[8:16], "little")
    inner = msgspec.msgpack.decode(
        zstandard.ZstdDecompressor().decompress(raw[16 : 16 + n_packed], max_output_size=n_inner)
    )
    offset = 16 + n_packed
    offset += (-offset) % 8
    buffers = []
    for length in inner["binaryBufferLengths"]:
        buffers.append(raw[offset : offset + length])
        offset += length
        offset += (-offset) % 8

    def fix(v: Any) -> Any:
        if isinstance(v, dict):
            if "__binary_index" in v and "dtype" in v:
                return np.frombuffer(buffers[v["__binary_index"]], dtype=np.dtype(v["dtype"]))
            return {k: fix(x) for k, x in v.items()}
        if isinstance(v, list):
            return [fix(x) for x in v]
        return v

    return [fix(msg) for msg in inner["messages"]]


class ViserState:
    """The scene and GUI state a new client receives from a viser server."""

    def __init__(self, url: str) -> None:
        self.nodes: dict[str, dict[str, Any]] = {}
        self.gui: dict[str, dict[str, Any]] = {}
        ws_url = url.replace("http://", "ws://")
        with connect(ws_url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:  # type: ignore[list-item]
            done = False
            while not done:
                raw = ws.recv(timeout=60)
                assert isinstance(raw, bytes)
                for msg in _decode_frame(raw):
                    done = done or msg["type"] == "ReplayDoneMessage"
                    self._take(msg)

    def _take(self, msg: dict[str, Any]) -> None:
        kind = msg["type"]
        if kind == "RemoveSceneNodeMessage":
            self.nodes.pop(msg["name"], None)
        elif kind == "SceneNodeUpdateMessage":
            self.nodes.setdefault(msg["name"], {"type": "?", "props": {}})["props"].update(
                msg["updates"]
            )
        elif kind in ("SetPositionMessage", "SetOrientationMessage"):
            field = "position" if kind == "SetPositionMessage" else "wxyz"
            self.nodes.setdefault(msg["name"], {"type": "?", "props": {}})["props"][field] = msg[
                field
            ]
        elif "name" in msg and isinstance(msg.get("props"), dict):
            self.nodes[msg["name"]] = {"type": kind, "props": dict(msg["props"])}
        elif kind == "GuiUpdateMessage":
            self.gui.setdefault(msg["uuid"], {}).update(msg["updates"])
        elif kind.startswith("Gui") and "uuid" in msg and isinstance(msg.get("props"), dict):
            self.gui[msg["uuid"]] = {**msg["props"], "value": msg.get("value")}

    def gui_value(self, label: str) -> Any:
        for props in self.gui.values():
            if props.get("label") == label:
                return props["value"]
        raise KeyError(label)

    def vehicle_positions(self) -> tuple[np.ndarray, np.ndarray]:
        props = self.nodes["/fleet/vehicles"]["props"]
        pos = np.asarray(props["batched_positions"], dtype=float).reshape(-1, 3)
        return pos, np.asarray(props["batched_scales"], dtype=float)


class ApiListener:
    """Listens on every vehicle's API link (the MAVSDK port) in a thread: the
    latest position, heartbeat and landed state per vehicle. It answers each
    vehicle's heartbeats with its own (1 Hz), as a ground station does, which
    starts the vehicle's API-link streams."""

    def __init__(self, plan: PortPlan, n: int) -> None:
        self.socks = []
        for i in range(1, n + 1):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("0.0.0.0", plan.vehicle_api_remote(i)[1]))
            s.settimeout(0.05)
            self.socks.append(s)
        self.lock = threading.Lock()
        self.pos: dict[int, tuple[float, float, float]] = {}
        self.beats: dict[int, list[tuple[float, bool, tuple[int, int]]]] = {}
        self.landed: dict[int, list[tuple[float, int]]] = {}
        self.stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        parser = new_parser()
        tx = new_parser(203, 190)
        beat = m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
        last_beat: dict[int, float] = {}
        while not self.stop:
            for i, s in enumerate(self.socks):
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                msgs, _ = parse_datagram(parser, data)
                now = time.monotonic()
                if now - last_beat.get(i, -1e9) >= 1.0:
                    last_beat[i] = now
                    s.sendto(beat.pack(tx), addr)
                with self.lock:
                    for msg in msgs:
                        self._take(msg, now)

    def _take(self, msg: Any, now: float) -> None:
        vid = msg.get_srcSystem()
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            self.pos[vid] = frames.ned_to_enu((msg.x, msg.y, msg.z))
        elif kind == "HEARTBEAT":
            armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = decode_px4_custom_mode(msg.custom_mode)
            self.beats.setdefault(vid, []).append((now, armed, mode))
        elif kind == "EXTENDED_SYS_STATE":
            self.landed.setdefault(vid, []).append((now, msg.landed_state))

    def landed_after(self, vid: int, t0: float) -> bool:
        """Since t0: a heartbeat in Land mode, then disarmed on the ground."""
        with self.lock:
            beats = [b for b in self.beats.get(vid, []) if b[0] > t0]
            ground = [t for t, s in self.landed.get(vid, []) if s == m.MAV_LANDED_STATE_ON_GROUND]
        land_t = next((t for t, _, mode in beats if mode == (4, 6)), None)
        if land_t is None:
            return False
        disarmed = [t for t, armed, _ in beats if not armed and t > land_t]
        return bool(disarmed) and any(t > land_t for t in ground)

    def close(self) -> None:
        self.stop = True
        self.thread.join(5)
        for s in self.socks:
            s.close()


class Lines:
    """A child's stdout read line by line in a thread."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        assert proc.stdout is not None
        out = proc.stdout
        self.thread = threading.Thread(
            target=lambda: self.lines.extend(iter(out.readline, "")), daemon=True
        )
        self.thread.start()

    def wait_for(
        self, prefix: str, contains: str, timeout_s: float, proc: subprocess.Popen[str]
    ) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if line.startswith(prefix) and contains in line:
                    return line
            if proc.poll() is not None:
                break
            time.sleep(0.2)
        raise AssertionError(f"no line '{prefix}...{contains}' in:\n" + "".join(self.lines))


def _url_from(line: str) -> str:
    word = next(w for w in line.split() if w.startswith("http://"))
    return word.rstrip(".,;)")


def _wait_until(cond: Any, timeout_s: float, what: str, step_s: float = 0.5) -> Any:
    deadline = time.monotonic() + timeout_s
    last: Any = None
    while time.monotonic() < deadline:
        last = cond()
        if last:
            return last
        time.sleep(step_s)
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what} (last: {last!r})")


def _browser(p: Any) -> Any:
    assert Path(CHROMIUM).exists(), "Debian's chromium is needed: apt-get install -y chromium"
    return p.chromium.launch(
        executable_path=CHROMIUM,
        args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
    )


def _dismiss_notifications(page: Any) -> None:
    """The 'software WebGL' notice covers a corner of the scene; close it."""
    close = page.locator(".mantine-Notification-closeButton")
    with contextlib.suppress(Exception):  # cosmetic only (playwright's own error types)
        close.first.wait_for(timeout=15_000)
    page.evaluate(
        "() => document.querySelectorAll('.mantine-Notification-closeButton')"
        ".forEach(b => b.click())"
    )


def _canvas_not_blank(page: Any, path: Path) -> int:
    from PIL import Image

    page.locator("canvas").first.screenshot(path=str(path))
    pixels = np.asarray(Image.open(path).convert("RGB")).reshape(-1, 3)
    return len(np.unique(pixels, axis=0))


def _stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


# --- end to end: a live launch ---------------------------------------------------------
@pytest.mark.slow
def test_live_view_in_chromium_shows_the_fleet_and_lands_all(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    text = (SCENARIO_DIR / "paper-dynamic.toml").read_text()
    text = text.replace("duration_s = 100.0", "duration_s = 900.0")  # the click lands them
    scenario = tmp_path / "paper-dynamic-long.toml"
    scenario.write_text(text)
    names = [o["name"] for o in tomllib.loads(text)["obstacles"]]
    n = len(tomllib.loads(text)["vehicles"])
    offset = free_port_offset(n)
    plan = PortPlan(offset, shift_web=True)
    listener = ApiListener(plan, n)
    cmd = [
        sys.executable, "-m", "swarm_sitl.cli", "launch", str(scenario), "--clock", "realtime",
        "--out", str(tmp_path / "run"), "--port-offset", str(offset),
        "--web-port", str(plan.web_port),
    ]  # fmt: skip
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    try:
        out = Lines(proc)
        url = _url_from(out.wait_for("gcs: web view at", "http://", 120, proc))
        out.wait_for("gcs:", "armed in formation mode", 180, proc)

        # the server's scene: one mesh per obstacle, one vehicle instance per vehicle,
        # every one drawn (telemetry received) where MAVLink says it is
        def fleet_drawn() -> ViserState | None:
            st = ViserState(url)
            pos, scales = st.vehicle_positions()
            return st if len(pos) == n and (scales > 0).all() and pos[:, 2].min() > 1.0 else None

        state = _wait_until(fleet_drawn, 120, "every vehicle drawn in the air")
        for name in names:
            assert state.nodes[f"/obstacles/{name}"]["type"] == "MeshMessage"
        obstacle_nodes = [
            k for k in state.nodes if k.count("/") == 2 and k.startswith("/obstacles/")
        ]
        assert sorted(obstacle_nodes) == sorted(f"/obstacles/{x}" for x in names)
        assert state.nodes["/fleet/vehicles"]["type"] == "BatchedMeshesMessage"
        pos, _ = state.vehicle_positions()
        with listener.lock:
            mav = np.array([listener.pos[v] for v in range(1, n + 1)])
        assert np.abs(pos - mav).max() < 0.5, (pos, mav)

        with sync_playwright() as p:
            browser = _browser(p)
            page = browser.new_page(viewport={"width": 1400, "height": 850})
            page.goto(url)
            page.wait_for_selector("canvas", timeout=120_000)
            page.get_by_role("button", name="Land all").wait_for(timeout=120_000)
            time.sleep(4)  # let the software renderer draw a few frames
            _dismiss_notifications(page)
            time.sleep(1)
            ARTIFACTS.mkdir(exist_ok=True)
            assert _canvas_not_blank(page, tmp_path / "canvas.png") > 50
            shot = ARTIFACTS / "web-view.png"
            page.screenshot(path=str(shot))
            if os.environ.get("SWARM_SITL_DOCS_IMG") == "1":
                shutil.copy(shot, ROOT / "docs" / "img" / "web-view.png")
            clicked = time.monotonic()
            page.get_by_role("button", name="Land all").click()
            out.wait_for("gcs: web:", "Land all", 60, proc)
            browser.close()
        _wait_until(
            lambda: all(listener.landed_after(v, clicked) for v in range(1, n + 1)),
            180,
            "every vehicle in Land mode, then on the ground and disarmed (API-link MAVLink)",
        )
        assert proc.poll() is None, (
            "the mission (900 s) must still be running: the click landed them"
        )
    finally:
        listener.close()
        _stop(proc)
    # stopped (SIGTERM) before its 900 s mission completed: not 0 (swarm_sitl/launch.py)
    assert proc.returncode == 128 + signal.SIGTERM, "".join(out.lines)


# --- end to end: replay ------------------------------------------------------------
def _expected_index(rec_t: np.ndarray, t_s: float) -> int:
    return int(np.flatnonzero(rec_t <= t_s + 1e-9).max())


@pytest.mark.slow
def test_replay_slider_shows_the_recorded_positions(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    run = tmp_path / "run"
    subprocess.run(
        [sys.executable, "-m", "swarm_sitl.cli", "run", "paper-dynamic", "--duration", "12",
         "--no-plots", "--quiet", "--out", str(run)],
        cwd=ROOT, check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    with np.load(run / "trajectory.npz") as z:
        t_rec, pos_rec = z["t"], z["pos_enu_m"]
        obs_rec = z["obstacle_pos_enu_m"]
    web_port = PortPlan(free_port_offset(1), shift_web=True).web_port
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarm_sitl.cli", "replay", str(run), "--web-port", str(web_port)],
        cwd=ROOT, env=os.environ | {"PYTHONUNBUFFERED": "1"},
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        out = Lines(proc)
        url = _url_from(out.wait_for("replay:", "http://", 120, proc))
        with sync_playwright() as p:
            browser = _browser(p)
            page = browser.new_page(viewport={"width": 1400, "height": 850})
            page.goto(url)
            page.wait_for_selector("canvas", timeout=120_000)
            root = page.locator(".mantine-Slider-root").first
            root.wait_for(timeout=120_000)

            def click_slider() -> None:
                box = root.bounding_box()
                assert box is not None
                page.mouse.click(box["x"] + 0.6 * box["width"], box["y"] + box["height"] / 2)

            def moved_and_drawn() -> tuple[float, ViserState] | None:
                st = ViserState(url)
                t = float(st.gui_value("time [s]"))
                if t < 2.0:
                    return None  # the click has not reached the server yet
                pos, _ = st.vehicle_positions()
                k = _expected_index(t_rec, t)
                return (t, st) if np.abs(pos - pos_rec[k]).max() < 1e-4 else None

            # a click can be lost on a loaded machine (a CI run once saw the time
            # never move in 60 s after a single click; the page may still have
            # been laying out): click the same spot again until the time moves,
            # within the same minute
            found = None
            deadline = time.monotonic() + 60.0
            while found is None and time.monotonic() < deadline:
                click_slider()
                with contextlib.suppress(AssertionError):
                    found = _wait_until(moved_and_drawn, 10, "the slider's time drawn")
            assert found is not None, "timed out after 60 s waiting for the slider's time drawn"
            t, state = found
            browser.close()
        k = _expected_index(t_rec, t)
        assert 4.0 < t < 10.0  # 60 % of the 12 s run
        pos, scales = state.vehicle_positions()
        assert (scales > 0).all()
        np.testing.assert_allclose(pos, pos_rec[k], atol=1e-4)
        assert np.abs(pos_rec[k] - pos_rec[0]).max() > 1.0  # not the start: the check can fail
        for j, name in enumerate(z_names(run)):
            got = np.asarray(
                state.nodes[f"/obstacles/{name}"]["props"].get("position", (math.nan,) * 3)
            )
            np.testing.assert_allclose(got, obs_rec[k, j], atol=1e-4)
    finally:
        _stop(proc)


def z_names(run: Path) -> list[str]:
    rec: Recording = load_recording(run)
    return [o.name for o in rec.obstacles]


def test_switch_formation_moves_the_next_phase_to_now_and_republishes() -> None:
    from gcs.station import GroundStation
    from gcs.web.control import next_phase, switch_formation
    from world.scenario import load_scenario

    scn = load_scenario("paper-dynamic")  # phases at 0 s and 50 s
    gs = GroundStation.open(scn, "proposed", PortPlan(free_port_offset(scn.n_vehicles)), "switch", None)
    try:
        assert next_phase(gs, 10.0) == 1
        text = switch_formation(gs, 10.0)
        assert "phase 2 of 2" in text
        assert gs.scenario.schedule.switch_times_s() == [10.0]
        assert gs.config_text is not None
        published = tomllib.loads(gs.config_text)["formation"]
        assert [p["start_s"] for p in published] == [0.0, 10.0]
        assert gs.scenario.schedule.offsets_at(10.0) == scn.schedule.offsets_at(50.0)
        assert next_phase(gs, 10.0) is None  # the last phase: nothing to switch to
        assert "no further phase" in switch_formation(gs, 12.0)
    finally:
        gs.close()

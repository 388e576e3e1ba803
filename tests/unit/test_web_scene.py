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
import signal
import socket
import subprocess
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

from gcs.web.control import toml_dumps
from gcs.web.scene import TrailBuffer, alert_levels, separation_m
from protocol import frames
from protocol.mavlink import decode_px4_custom_mode, mavlink2, new_parser, parse_datagram
from protocol.ports import PortPlan
from swarm_sitl.replay import Recording, load_recording
from world.scenario import SCENARIO_DIR, builtin_scenarios

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = ROOT / "test-artifacts"  # git-ignored
m = mavlink2


# --- pure parts -------------------------------------------------------------------
@pytest.mark.parametrize("name", builtin_scenarios())
def test_toml_writer_round_trips_every_builtin_scenario(name: str) -> None:
    data = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())
    assert tomllib.loads(toml_dumps(data)) == data


def test_toml_writer_escapes_strings_and_nests_tables() -> None:
    data = {
        "a": 'quo"te\\ and\nnewline',
        "t": {"x": 1.5, "inner": {"y": [1, 2]}},
        "arr": [{"k": True}],
    }
    assert tomllib.loads(toml_dumps(data)) == data


def test_separation_and_alert_levels() -> None:
    pos = np.array([[0.0, 0.0, 2.0], [0.5, 0.0, 2.0], [5.0, 0.0, 2.0], [np.nan] * 3])
    sep = separation_m(pos)
    assert sep[:3] == pytest.approx([0.5, 0.5, 4.5])
    clearance = np.array([np.inf, np.inf, 0.2, np.inf])
    levels = alert_levels(sep, clearance, 0.7, 0.06, 0.25)
    assert levels.tolist() == [2, 2, 1, 0]  # too close, too close, in a prohibited zone, no data
    assert alert_levels(sep, np.array([0.0, 9, 9, 9]), 0.1, 0.06, 0.25).tolist()[0] == 2


def test_trail_keeps_one_point_per_period_and_clears_when_time_goes_back() -> None:
    tr = TrailBuffer(1, points=4, period_s=1.0)
    for t in (0.0, 0.5, 1.0, 2.0, 2.5):
        tr.add(t, np.array([[t, 0.0, 0.0]]))
    assert tr.points[0, :, 0].tolist() == [0.0, 1.0, 2.0, 2.5]  # newest point follows
    tr.add(1.0, np.array([[9.0, 0.0, 0.0]]))
    assert np.isnan(tr.points[0, :-2, 0]).all()
    assert tr.points[0, -2:, 0].tolist() == [9.0, 9.0]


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


# --- end to end: replay ------------------------------------------------------------
def _expected_index(rec_t: np.ndarray, t_s: float) -> int:
    return int(np.flatnonzero(rec_t <= t_s + 1e-9).max())




def z_names(run: Path) -> list[str]:
    rec: Recording = load_recording(run)
    return [o.name for o in rec.obstacles]




def test_browser_input_is_read_leniently_and_bounded() -> None:
    from gcs.web.panel import MAX_STEP_S, _step_ticks, _vehicle_number

    assert _vehicle_number("3") == 3
    for bad in ("", "x", "1e999", None, "3.5"):
        assert _vehicle_number(bad) == 0  # Land one reports "no vehicle 0"
    assert _step_ticks("0.1", 0.01) == 10 and _step_ticks(0.01, 0.01) == 1
    for bad in ("nan", "inf", "-1", str(MAX_STEP_S * 2), "abc", 0.0):
        with pytest.raises(ValueError):
            _step_ticks(bad, 0.01)


def test_a_guarded_callback_counts_its_failure_and_returns() -> None:
    from protocol.faults import InputFaults

    lines: list[str] = []
    faults = InputFaults("gcs web", lines.append, lambda: 0.0)

    def boom(_event: object) -> None:
        raise OverflowError("cannot convert float infinity to integer")

    assert faults.guarded("web step", boom)(object()) is None
    assert faults.guarded("web ok", lambda x: x + 1)(1) == 2
    assert faults.as_dict() == {"web step: OverflowError": 1}
    assert "infinity" in lines[0]

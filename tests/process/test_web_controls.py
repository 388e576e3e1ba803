"""Every control of the live view pressed in Chromium, each effect checked
over MAVLink or in the scene (issue 14, item 9; gcs/web/panel.py, control.py).

- Real time, `--keep-open` after a completed mission (the fleet is on the
  ground and disarmed, the results written): Arm all (every heartbeat armed),
  Take off (Takeoff, then Hold at MIS_TAKEOFF_ALT 2.5 m), Start formation
  (Formation mode), Switch formation (the scene's slots take the next phase's
  offsets about the leader), Land one (vehicle 1 lands and disarms, the others
  fly on), Land one with a vehicle number the fleet does not have (the panel
  says so; no vehicle changes mode). A launch stopped after its results were
  written exits 0.
- Lockstep: Pause (the vehicles' time_boot_ms and the scene's time stop),
  Step with a step of one tick (time_boot_ms advances by exactly 10 ms), Resume.

Land all and the replay slider are pressed in tests/process/test_web_view.py.
One launch and one browser per test; the scene is read over viser's websocket
(test_web_view.ViserState), MAVLink on the vehicles' API links.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
import test_web_view as tw
import viser
from sitl import Listener
from websockets.sync.client import connect

from protocol.mavlink import FORMATION_MODE, mavlink2
from protocol.ports import PortPlan, free_port_offset
from world.fleets import fleet_scenario_text

m = mavlink2
ROOT = Path(__file__).resolve().parents[2]
TAKEOFF, HOLD, LAND = (4, 2), (4, 3), (4, 6)
STARTUP_S = 180.0
STEP_S = 60.0
PHASE_2_OFFSETS = [[0.0, 0.6, 0.0], [0.0, 0.0, 0.0], [0.0, -0.6, 0.0]]


def _scenario(tmp_path: Path, duration_s: float) -> Path:
    """Three vehicles, no obstacles, a second formation phase at 300 s."""
    text = fleet_scenario_text(3, duration_s)
    text += "[[formation]]\nstart_s = 300.0\noffsets_enu_m = " + repr(PHASE_2_OFFSETS) + "\n"
    path = tmp_path / "fleet-3.toml"
    path.write_text(text)
    assert len(tomllib.loads(text)["formation"]) == 2
    return path


def _launch(scenario: Path, out: Path, offset: int, *args: str) -> subprocess.Popen[str]:
    plan = PortPlan(offset, shift_web=True)
    cmd = [sys.executable, "-m", "swarm_sitl.cli", "launch", str(scenario), "--out", str(out)]
    cmd += ["--port-offset", str(offset), "--web-port", str(plan.web_port), *args]
    env = {**__import__("os").environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _set_gui_value(url: str, label: str, value: str) -> None:
    """What any websocket client may send: a GUI element's new value."""
    uuid = next(u for u, p in tw.ViserState(url).gui.items() if p.get("label") == label)
    message = {"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}}
    ws_url = url.replace("http://", "ws://")
    with connect(ws_url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:  # type: ignore[list-item]
        ws.send(msgspec.msgpack.encode(message))
        time.sleep(0.5)


def _markdown(url: str) -> list[str]:
    return [p["_markdown"] for p in tw.ViserState(url).gui.values() if "_markdown" in p]


def _latest_beats(
    listener: tw.ApiListener, after: float
) -> dict[int, tuple[bool, tuple[int, int]]]:
    with listener.lock:
        return {
            v: (b[-1][1], b[-1][2]) for v, b in listener.beats.items() if b and b[-1][0] > after
        }


def _all(
    listener: tw.ApiListener, vids: list[int], cond: Any, what: str, timeout_s: float = STEP_S
) -> None:
    def check() -> bool:
        now = _latest_beats(listener, time.monotonic() - 1.5)
        return all(v in now and cond(v, *now[v]) for v in vids)

    tw._wait_until(check, timeout_s, what, step_s=0.2)


def _modes_since(listener: tw.ApiListener, vid: int, t0: float) -> list[tuple[int, int]]:
    """The modes of vehicle `vid`'s heartbeats since `t0`, repeats folded."""
    with listener.lock:
        modes = [mode for t, _, mode in listener.beats.get(vid, []) if t > t0]
    return [x for i, x in enumerate(modes) if i == 0 or modes[i - 1] != x]


def _click(page: Any, name: str) -> None:
    """Press a button once it is shown and enabled. The click event is
    dispatched on the button itself rather than at screen coordinates: on two
    busy cores (a lockstep fleet takes them all) the panel's live text moves the
    buttons between frames, and Playwright's wait for a still target can run out."""
    button = page.get_by_role("button", name=name, exact=True)
    button.wait_for(state="visible", timeout=60_000)
    tw._wait_until(button.is_enabled, 30, f"{name} enabled", step_s=0.2)
    button.dispatch_event("click")


def _slot_offsets(url: str) -> np.ndarray:
    """The slots about the leader, as a new browser would get them. A snapshot
    taken while the view is redrawing may hold the leader's node before its
    position (a clean-clone CI run caught one): take another."""
    for _ in range(50):
        nodes = tw.ViserState(url).nodes
        leader = nodes.get("/fleet/leader", {}).get("props", {}).get("position")
        if leader is not None and "/fleet/slots" in nodes:
            slots = np.asarray(nodes["/fleet/slots"]["props"]["points"], dtype=float)
            return slots.reshape(-1, 3) - np.asarray(leader, dtype=float)
        time.sleep(0.1)
    raise AssertionError("no snapshot of the view held the leader's position")


@pytest.mark.slow
def test_every_command_button_acts_on_a_fleet_on_the_ground(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    scn = _scenario(tmp_path, 8.0)
    offset = free_port_offset(3)
    plan = PortPlan(offset, shift_web=True)
    listener = tw.ApiListener(plan, 3)
    vids = [1, 2, 3]
    proc = _launch(scn, tmp_path / "run", offset, "--clock", "realtime", "--keep-open")
    out = tw.Lines(proc)
    try:
        url = tw._url_from(out.wait_for("gcs: web view at", "http://", STARTUP_S, proc))
        out.wait_for("gcs:", "mission over; the view stays", STARTUP_S, proc)
        assert (tmp_path / "run" / "metrics.json").is_file()  # the results are written
        _all(listener, vids, lambda v, armed, mode: not armed, "the fleet disarmed on the ground")
        with sync_playwright() as p:
            browser = tw._browser(p)
            page = browser.new_page(viewport={"width": 1400, "height": 850})
            page.goto(url)
            page.get_by_role("button", name="Arm all").wait_for(timeout=120_000)
            tw._dismiss_notifications(page)

            _click(page, "Arm all")
            _all(listener, vids, lambda v, armed, mode: armed, "every vehicle armed", 20)
            clicked = time.monotonic()
            _click(page, "Take off")  # within COM_DISARM_PRFLT (10 s) of arming
            tw._wait_until(
                lambda: all(TAKEOFF in _modes_since(listener, v, clicked) for v in vids),
                20,
                "every vehicle in Takeoff",
            )

            def hovering() -> bool:
                with listener.lock:
                    heights = [listener.pos[v][2] for v in vids]
                held = all(_modes_since(listener, v, clicked)[-1:] == [HOLD] for v in vids)
                return held and bool(np.allclose(heights, 2.5, atol=0.15))  # MIS_TAKEOFF_ALT

            tw._wait_until(hovering, STEP_S, "Hold at 2.5 m after the takeoff")

            _click(page, "Start formation")
            _all(
                listener, vids, lambda v, armed, mode: mode == FORMATION_MODE, "Formation mode", 20
            )
            first = _slot_offsets(url)
            np.testing.assert_allclose(first[:, 1], [1.2, 0.0, -1.2], atol=1e-3)  # phase 1
            _click(page, "Switch formation")
            out.wait_for("gcs: web:", "Switch formation: phase 2 of 2", 30, proc)
            tw._wait_until(
                lambda: np.allclose(_slot_offsets(url), PHASE_2_OFFSETS, atol=1e-3),
                30,
                "the slots at the second phase's offsets",
            )

            _click(page, "Land one")  # the dropdown's first vehicle, 1
            out.wait_for("gcs: web:", "Land vehicle 1", 30, proc)
            _all(listener, [1], lambda v, armed, mode: mode == LAND, "vehicle 1 landing", 20)
            _all(listener, [1], lambda v, armed, mode: not armed, "vehicle 1 landed and disarmed")
            _all(
                listener,
                [2, 3],
                lambda v, armed, mode: armed and mode == FORMATION_MODE,
                "2 and 3 fly on",
                5,
            )

            # a vehicle number the fleet does not have (any client can send one)
            _set_gui_value(url, "vehicle", "99")
            clicked = time.monotonic()
            _click(page, "Land one")
            out.wait_for("gcs: web:", "Land one: no vehicle 99", 30, proc)
            tw._wait_until(
                lambda: any("Land one: no vehicle 99" in t for t in _markdown(url)),
                20,
                "the panel saying there is no vehicle 99",
            )
            time.sleep(3.0)
            with listener.lock:
                after = {
                    v: [mode for t, _, mode in b if t > clicked] for v, b in listener.beats.items()
                }
            assert after[2] and set(after[2]) == {FORMATION_MODE}, after
            assert after[3] and set(after[3]) == {FORMATION_MODE}, after
            browser.close()
        assert proc.poll() is None
    finally:
        listener.close()
        tw._stop(proc)
    # stopped after its results were written: a completed launch
    assert proc.returncode == 0, "".join(out.lines)


@pytest.mark.slow
def test_pause_and_step_hold_and_advance_the_lockstep_clock(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    scn = tmp_path / "fleet-2.toml"
    scn.write_text(fleet_scenario_text(2, 600.0))
    offset = free_port_offset(2)
    plan = PortPlan(offset, shift_web=True)
    api = Listener(plan.vehicle_api_remote(1)[1], 1)  # answers heartbeats: the streams start
    proc = _launch(scn, tmp_path / "run", offset, "--clock", "lockstep")
    out = tw.Lines(proc)
    try:
        url = tw._url_from(out.wait_for("gcs: web view at", "http://", STARTUP_S, proc))
        out.wait_for("gcs:", "armed in formation mode", STARTUP_S, proc)
        api.wait("HEARTBEAT", lambda h: True, 60)
        # ATTITUDE at every tick (SET_MESSAGE_INTERVAL 10 ms on this link)
        api.send(m.MAVLink_command_long_message(1, 1, 511, 0, 30, 10_000, 0, 0, 0, 0, 0))

        def boot_ms() -> int:
            return int(api.wait("ATTITUDE", lambda a: True, 10).time_boot_ms)

        with sync_playwright() as p:
            browser = tw._browser(p)
            page = browser.new_page(viewport={"width": 1400, "height": 850})
            page.goto(url)
            page.get_by_role("button", name="Pause").wait_for(timeout=120_000)
            tw._dismiss_notifications(page)
            running = boot_ms()
            time.sleep(1.0)
            assert boot_ms() > running  # the clock runs

            _click(page, "Pause")
            page.get_by_role("button", name="Resume").wait_for(timeout=30_000)
            time.sleep(1.0)  # the tick under way ends
            held = boot_ms()
            status = next(t for t in _markdown(url) if t.startswith("**t ="))
            time.sleep(2.0)
            assert boot_ms() == held, "time_boot_ms moved while paused"
            status_later = next(t for t in _markdown(url) if t.startswith("**t ="))
            assert "paused" in status_later
            assert (
                re.match(r"\*\*t = [0-9.]+", status)[0]
                == re.match(r"\*\*t = [0-9.]+", status_later)[0]
            )  # type: ignore[index]

            step = page.get_by_label("step [s]")
            step.fill("0.01")  # one tick
            step.press("Enter")
            time.sleep(1.0)
            _click(page, "Step")
            tw._wait_until(lambda: boot_ms() != held, 20, "a step")
            time.sleep(1.0)
            assert boot_ms() == held + 10, (held, boot_ms())  # exactly one tick of 10 ms

            _click(page, "Resume")
            page.get_by_role("button", name="Pause").wait_for(timeout=30_000)
            tw._wait_until(lambda: boot_ms() > held + 1000, 30, "the clock running again")
            browser.close()
    finally:
        api.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM  # stopped before its 600 s mission completed

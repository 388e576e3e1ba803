"""Untrusted input on real processes (issue 14): structure-aware fuzzing of a
flying vehicle and of a ground station during a mission.

Frames come from protocol.fuzz: every message class of the common dialect,
well-formed with valid CRCs, fields drawn from hostile sets (NaN, +-inf,
+-1e38, integer bounds, random bytes in char arrays), addressed to the target,
sent from a client's own system id and from spoofed ones; mixed with random
bytes, truncated frames and frames with a flipped bit. The seeds are printed
so a failure can be replayed:

    python -m pytest tests/process/test_fuzz.py -s -n 0

prints the figures quoted in the README's failure table.

- A vehicle flying a lockstep formation takes 100,000 frames on its two
  MAVLink ports and garbage on every zenoh key it reads: it keeps heartbeating,
  its memory stays flat, and it flies exactly the in-process run's trajectory
  (lockstep is deterministic, so "keeps flying" is checked to 1e-4 m).
- A ground station in a real-time mission takes 100,000 frames on its MAVLink
  port, many claiming the vehicles' system ids: the mission completes and
  every figure of metrics.json is finite and close to an unfuzzed run's.
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from sitl import pid_of, short_paper_dynamic, start_launch

from protocol import keys
from protocol.fuzz import FrameFuzzer
from protocol.mavlink import FORMATION_MODE as FORMATION
from protocol.mavlink import GCS_COMPID, GCS_SYSID, px4_custom_mode
from protocol.ports import PortPlan, free_port_offset
from protocol.session import client_config, open_session
from swarm_sitl.swarm import simulate
from world.scenario import load_scenario

N_FRAMES = 100_000
VEHICLE_SEED = 2026
GCS_SEED = 14
NAN, INF = math.nan, math.inf
FORMATION_MODE = px4_custom_mode(*FORMATION)


def _frames(seed: int, target: tuple[int, int], senders: list[tuple[int, int]]) -> list[bytes]:
    """N_FRAMES datagrams: 90 % hostile well-formed frames, 10 % damaged ones."""
    fuzzer = FrameFuzzer(seed=seed, target=target, senders=senders)
    rng = random.Random(seed + 1)
    out = []
    for _ in range(N_FRAMES):
        frame = fuzzer.frame()
        pick = rng.random()
        if pick < 0.03:
            frame = rng.randbytes(rng.randint(1, 300))
        elif pick < 0.06:
            frame = frame[: rng.randint(1, len(frame) - 1)]
        elif pick < 0.1:
            b = bytearray(frame)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            frame = bytes(b)
        out.append(frame)
    print(f"fuzz seed {seed}: {len(out)} frames of {len(fuzzer.kinds)} message kinds")
    return out


def _zenoh_garbage(rng: random.Random) -> list[bytes]:
    """Payloads that every reader must refuse."""
    enc = msgspec.msgpack.encode
    return [
        rng.randbytes(rng.randint(0, 200)),
        enc([1, 2, 3]),
        enc({"type": "LeaderState", "schema": 99, "t_s": 0.0}),
        enc(
            {
                "type": "VehicleState",
                "schema": 1,
                "vid": 1,
                "t_s": 0.0,
                "tick": 0,
                "agent_pos_enu_m": [NAN, 0.0, 0.0],
                "agent_vel_enu_mps": [0.0, 0.0, 0.0],
                "pos_enu_m": [0.0, 0.0, 0.0],
                "vel_enu_mps": [0.0, 0.0, 0.0],
                "q_wxyz": [1.0, 0.0, 0.0, 0.0],
                "armed": True,
                "landed": False,
                "mode": "Mission",
            }
        ),
        enc({"type": "ScenarioConfig", "schema": 1, "toml_text": "[[[", "method": "proposed"}),
        enc({"type": "ClockTick", "schema": 1, "tick": -5, "t_s": INF}),
    ]


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def _send(frames: list[bytes], targets: list[tuple[str, int]], per_s: float) -> float:
    """Send every frame, alternating targets, paced at about `per_s`."""
    t0 = time.monotonic()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for k, data in enumerate(frames):
            s.sendto(data, targets[k % len(targets)])
            if k % 500 == 499:
                ahead = (k + 1) / per_s - (time.monotonic() - t0)
                if ahead > 0:
                    time.sleep(ahead)
    return time.monotonic() - t0


def test_a_flying_vehicle_shrugs_off_100k_hostile_frames_and_zenoh_garbage(
    tmp_path: Path,
) -> None:
    scn_path = short_paper_dynamic(tmp_path, 60.0)
    scn = load_scenario(str(scn_path))
    offset = free_port_offset(4)
    plan = PortPlan(offset)
    fleet = f"fleet{offset}"
    out = tmp_path / "out"
    senders = [(201, 190), (245, 190), (255, 0), (250, 190), (2, 1), (77, 1)]
    frames = _frames(VEHICLE_SEED, (1, 1), senders)
    listener = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{plan.vehicle_api_remote(1)[1]}", source_system=201
    )
    launch = start_launch(
        scn_path, out, "--clock", "lockstep", "--port-offset", str(offset), "--no-web"
    )
    report: dict[str, Any] = {}
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            hb = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if hb is not None and hb.custom_mode == FORMATION_MODE and hb.base_mode & 128:
                break
        else:
            raise AssertionError("vehicle 1 never entered formation flight")
        pid = pid_of("vehicle", "--id", "1", "--port-offset", str(offset))
        rss_before_kb = _rss_kb(pid)
        beats: list[float] = []
        stop = threading.Event()

        def listen() -> None:
            while not stop.is_set():
                msg = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
                if msg is not None and msg.get_srcSystem() == 1:
                    beats.append(time.monotonic())

        t_listen = threading.Thread(target=listen, daemon=True)
        t_listen.start()
        session = open_session(client_config([plan.zenoh_endpoint]))
        zkeys = [
            keys.scenario_config(fleet),
            keys.obstacle_poses(fleet),
            keys.clock_tick(fleet),
            keys.leader_state(fleet),
            keys.proximity(fleet),
            *(keys.obstacle_mesh(fleet, ob.name) for ob in scn.obstacles),
            *(keys.vehicle_state(fleet, v) for v in range(1, 5)),
        ]
        garbage = _zenoh_garbage(random.Random(VEHICLE_SEED))
        session.put(keys.obstacle_mesh(fleet, scn.obstacles[0].name), b"\0" * (9 << 20))
        targets = [plan.vehicle_api_local(1), plan.vehicle_gcs_local(1)]
        t0 = time.monotonic()
        warm = frames[: N_FRAMES // 5]
        _send(warm, targets, 25_000.0)  # the warm-up (and the 9 MB mesh)
        rss_warm_kb = _rss_kb(pid)
        for k in range(0, len(frames) - len(warm), 5000):
            _send(frames[len(warm) + k : len(warm) + k + 5000], targets, 25_000.0)
            for key in zkeys:
                session.put(key, garbage[(k // 5000) % len(garbage)])
        fuzz_s = time.monotonic() - t0
        session.close()
        assert launch.poll() is None, "the formation ended before the fuzzing did"
        rss_after_kb = _rss_kb(pid)
        time.sleep(3.0)  # and the heartbeat goes on after it
        t_end = time.monotonic()
        stop.set()
        t_listen.join()
        report.update(
            sent=len(frames),
            fuzz_s=round(fuzz_s, 1),
            rss_kb=(rss_before_kb, rss_warm_kb, rss_after_kb),
            beats=len(beats),
        )
        log, _ = launch.communicate(timeout=300)
    finally:
        if launch.poll() is None:
            launch.terminate()
            launch.wait(timeout=20)
        listener.close()
    v1_log = (out / "logs" / "vehicle-1.log").read_text()
    stopped = next(line for line in v1_log.splitlines() if "stopped at" in line)
    print(report)
    print(stopped)
    assert launch.returncode == 0, log[-3000:]
    assert "Traceback" not in v1_log and "Traceback" not in log
    # the heartbeat went on (1 Hz; MAVSDK gives up after 3 s without one)
    gaps = np.diff([t0, *beats, t_end])
    assert gaps.max() < 3.0, (fuzz_s, beats)
    # memory stayed flat over the last 80,000 frames (the first 20,000 and the
    # oversize mesh may grow the allocator's arenas once)
    _, rss_warm_kb, rss_after_kb = report["rss_kb"]
    assert rss_after_kb - rss_warm_kb < 4_000, report
    # it kept flying exactly as without the fuzzing
    traj = np.load(out / "trajectory.npz")
    ref = simulate(scn, "proposed").trajectory(scn).arrays()
    assert np.array_equal(np.round(traj["t"] * 1000), np.round(ref["t"] * 1000))
    assert np.abs(traj["pos_enu_m"] - ref["pos_enu_m"]).max() < 1e-4
    # the hostile input was counted where it was refused
    assert "PARAM_SET: param_id not 1..16 printable ASCII characters" in stopped, stopped
    for key in ("tick", "config", "mesh", "poses"):  # zenoh keys a lockstep vehicle reads
        assert f"'{key}':" in stopped, stopped
    assert "'leader':" not in stopped, "a lockstep vehicle subscribed to the real-time leader"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["rejected_payloads"] > 0


FIGURES = (
    "max_tracking_error_m",
    "mean_tracking_error_m",
    "min_separation_m",
    "min_obstacle_clearance_m",
    "avoidance_time_s",
    "assembled_time_s",
    "max_avoidance_speed_mps",
)
TOLERANCE = {
    "max_tracking_error_m": 0.15,
    "mean_tracking_error_m": 0.05,
    "min_separation_m": 0.1,
    "min_obstacle_clearance_m": 0.1,
    "avoidance_time_s": 2.0,
    "assembled_time_s": 1.0,
    "max_avoidance_speed_mps": 0.3,
}
"""How far two real-time runs of the same mission may differ (their clocks
are the machine's): a few samples of timing jitter, far below what NaN,
spoofed positions or a lost vehicle would do."""


def _realtime_mission(
    tmp_path: Path, name: str, frames: list[bytes] | None
) -> tuple[dict[str, Any], str]:
    scn_path = short_paper_dynamic(tmp_path, 30.0)
    offset = free_port_offset(4)
    plan = PortPlan(offset)
    out = tmp_path / name
    launch = start_launch(scn_path, out, "--port-offset", str(offset), "--no-web")
    lines: list[str] = []
    started = threading.Event()

    def read() -> None:  # the output is read all along, as a terminal would
        assert launch.stdout is not None
        for line in launch.stdout:
            lines.append(line)
            if "armed in formation mode" in line:
                started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert started.wait(180), "".join(lines)[-3000:]
        if frames is not None:
            sent_s = _send(frames, [(plan.host, plan.gcs_port)], N_FRAMES / 22.0)
            lines.append(f"fuzz: {len(frames)} frames in {sent_s:.1f} s\n")
        launch.wait(timeout=300)
        reader.join(timeout=10)
    finally:
        if launch.poll() is None:
            launch.terminate()
            launch.wait(timeout=20)
    log = "".join(lines)
    assert launch.returncode == 0, log[-3000:]
    assert "Traceback" not in log
    return json.loads((out / "metrics.json").read_text()), log


def _non_finite(x: Any, where: str = "") -> list[str]:
    if isinstance(x, dict):
        return [p for k, v in x.items() for p in _non_finite(v, f"{where}.{k}")]
    if isinstance(x, list):
        return [p for k, v in enumerate(x) for p in _non_finite(v, f"{where}[{k}]")]
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return [where]
    return []


def test_a_ground_station_in_a_mission_shrugs_off_100k_hostile_frames(tmp_path: Path) -> None:
    """Findings 2 of issue 14 (spoofed NaN telemetry with vehicle 1's system
    id spoiled the run's results), at five times its size and every kind."""
    plain, _ = _realtime_mission(tmp_path, "plain", None)
    senders = [(1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (77, 1), (201, 190), (255, 0)]
    frames = _frames(GCS_SEED, (GCS_SYSID, GCS_COMPID), senders)
    fuzzed, log = _realtime_mission(tmp_path, "fuzzed", frames)
    drops = fuzzed["dropped_mavlink"]
    print(next(line for line in log.splitlines() if line.startswith("fuzz:")))
    print("dropped by reason:", json.dumps(_by_reason(drops), indent=1))
    print("figures (plain, fuzzed):")
    for key in FIGURES:
        print(f"  {key:28s} {plain[key]:8.3f} {fuzzed[key]:8.3f}")
    assert _non_finite(plain) == [], _non_finite(plain)
    assert _non_finite(fuzzed) == [], _non_finite(fuzzed)
    assert fuzzed["lost_vehicles"] == {} and fuzzed["landed"] is True
    assert fuzzed["collisions"] == plain["collisions"] == 0
    assert fuzzed["safety_violations"] == plain["safety_violations"]
    for key in FIGURES:
        assert abs(fuzzed[key] - plain[key]) <= TOLERANCE[key], (key, plain[key], fuzzed[key])
    # the spoofed vehicle frames were refused by their address, the rest counted
    spoofed = _by_reason(drops).get("system id claimed from another address", 0)
    assert spoofed > N_FRAMES * 0.3, drops
    assert "vehicle 1 is at" in log  # the warning names both addresses


def _by_reason(drops: dict[str, int]) -> dict[str, int]:
    out: dict[str, int] = {}
    for key, n in drops.items():
        reason = key.split(": ", 1)[1]
        out[reason] = out.get(reason, 0) + n
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def test_the_fuzz_generator_reaches_the_handlers() -> None:
    """The frames are parsed as what they claim to be by a real parser in a
    child interpreter (not only by ours), so the fuzz is not dead at the CRC."""
    code = (
        "import os; os.environ['MAVLINK20']='1'\n"
        "from pymavlink import mavutil\n"
        "from protocol.fuzz import FrameFuzzer\n"
        "mav = mavutil.mavlink.MAVLink(None); mav.robust_parsing = True\n"
        "n = 0\n"
        "for f in FrameFuzzer(seed=5).frames(3000):\n"
        "    n += len(mav.parse_buffer(f) or [])\n"
        "print(n)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True,
        cwd=Path(__file__).resolve().parents[2],
    )  # fmt: skip
    assert int(out.stdout.strip()) == 3000

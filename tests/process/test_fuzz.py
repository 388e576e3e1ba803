"""Bad input never crashes anything: a lockstep formation flight while vehicle
1's two MAVLink ports take over 100,000 random and mutated datagrams and every
zenoh key a vehicle or the ground station reads takes garbage. Lockstep is
deterministic, so "keeps flying with unchanged tracking error" is checked
exactly: the fuzzed run's trajectory equals the in-process run's.

Datagrams: random bytes, truncated frames, frames with a broken CRC, valid
frames with NaN, infinite and out-of-range parameters (commands, parameter
sets, setpoints, message intervals), commands for other systems, and a flood
of one command. None of them may change what the vehicle does.
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
import threading
import time
from pathlib import Path

import msgspec
import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from sitl import pid_of, short_paper_dynamic, start_launch

from protocol import keys
from protocol.mavlink import mavlink2
from protocol.ports import PortPlan, free_port_offset
from protocol.session import client_config, open_session
from swarm_sitl.swarm import simulate
from world.scenario import load_scenario

m = mavlink2
N_DATAGRAMS = 100_000
NAN, INF = math.nan, math.inf


def _valid_but_bad(rng: random.Random, tx: m.MAVLink) -> bytes:
    """A well-formed frame whose content must be refused or ignored."""
    bad = rng.choice([NAN, INF, -INF, 1e30, -1e30])
    pick = rng.randrange(9)
    if pick == 0:  # arm/disarm with a nonsense param1 (must not disarm a flying vehicle)
        msg = m.MAVLink_command_long_message(1, 1, 400, 0, bad, 0, 0, 0, 0, 0, 0)
    elif pick == 1:  # mode change with nonsense modes
        msg = m.MAVLink_command_long_message(1, 1, 176, 0, 1, bad, bad, 0, 0, 0, 0)
    elif pick == 2:  # message interval with nonsense values
        msg = m.MAVLink_command_long_message(1, 1, 511, 0, bad, bad, 0, 0, 0, 0, 0)
    elif pick == 3:  # request a message that does not exist
        msg = m.MAVLink_command_long_message(1, 1, 512, 0, bad, 0, 0, 0, 0, 0, 0)
    elif pick == 4:  # parameter set to a non-finite / out-of-range value
        msg = m.MAVLink_param_set_message(1, 1, b"FORM_BETA", bad, m.MAV_PARAM_TYPE_REAL32)
    elif pick == 5:  # setpoint full of NaN/inf
        msg = m.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0, bad, bad, bad, bad, bad, bad, 0, 0, 0, bad, 0
        )
    elif pick == 6:  # a command that would matter, for other systems
        msg = m.MAVLink_command_long_message(rng.randint(2, 244), 1, 21, 0, 0, 0, 0, 0, 0, 0, 0)
    elif pick == 7:  # for another component of this system
        msg = m.MAVLink_command_long_message(1, rng.randint(2, 255), 21, 0, 0, 0, 0, 0, 0, 0, 0)
    else:  # flood of one unknown command
        msg = m.MAVLink_command_long_message(1, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0)
    return bytes(msg.pack(tx))


def _datagram(rng: random.Random, tx: m.MAVLink) -> bytes:
    kind = rng.randrange(4)
    if kind == 0:
        return rng.randbytes(rng.randint(1, 300))
    frame = bytearray(_valid_but_bad(rng, tx))
    if kind == 1:
        return bytes(frame[: rng.randint(1, len(frame) - 1)])  # truncated
    if kind == 2:
        frame[rng.randrange(10, len(frame))] ^= 1 << rng.randrange(8)  # CRC no longer matches
        return bytes(frame)
    return bytes(frame)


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


def test_a_flying_vehicle_shrugs_off_100k_bad_datagrams_and_zenoh_garbage(tmp_path: Path) -> None:
    scn_path = short_paper_dynamic(tmp_path, 60.0)
    scn = load_scenario(str(scn_path))
    offset = free_port_offset(4)
    plan = PortPlan(offset)
    fleet = f"fleet{offset}"
    out = tmp_path / "out"
    listener = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{plan.vehicle_api_remote(1)[1]}", source_system=201
    )
    launch = start_launch(
        scn_path, out, "--clock", "lockstep", "--port-offset", str(offset), "--no-web"
    )
    report: dict[str, object] = {}
    try:
        # wait until vehicle 1 flies the formation (PX4 AUTO.MISSION)
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            hb = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if hb is not None and hb.custom_mode == (4 << 16 | 11 << 24) and hb.base_mode & 128:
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
        rng = random.Random(2026)
        tx = m.MAVLink(None, srcSystem=66, srcComponent=1)
        pool = [_datagram(rng, tx) for _ in range(3000)]
        targets = [plan.vehicle_api_local(1), plan.vehicle_gcs_local(1)]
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
        garbage = _zenoh_garbage(rng)
        session.put(keys.obstacle_mesh(fleet, scn.obstacles[0].name), b"\0" * (9 << 20))
        sent = 0
        t0 = time.monotonic()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while sent < N_DATAGRAMS:
                data = pool[sent % len(pool)]
                if sent % 7 == 0:  # mutate a little so the pool is not replayed verbatim
                    b = bytearray(data)
                    b[rng.randrange(len(b))] = rng.randrange(256)
                    data = bytes(b)
                s.sendto(data, targets[sent % 2])
                sent += 1
                if sent == N_DATAGRAMS // 5:  # after the warm-up (and the 9 MB mesh)
                    rss_warm_kb = _rss_kb(pid)
                if sent % 500 == 0:
                    for k in zkeys:
                        session.put(k, garbage[(sent // 500) % len(garbage)])
                    time.sleep(0.02)  # about 25,000 a second: most are read, not lost
        fuzz_s = time.monotonic() - t0
        session.close()
        assert launch.poll() is None, "the formation ended before the fuzzing did"
        rss_after_kb = _rss_kb(pid)
        time.sleep(3.0)  # and the heartbeat goes on after it
        t_end = time.monotonic()
        stop.set()
        t_listen.join()
        report.update(
            sent=sent,
            fuzz_s=fuzz_s,
            rss_kb=(rss_before_kb, rss_warm_kb, rss_after_kb),
            beats=len(beats),
        )
        log, _ = launch.communicate(timeout=300)
    finally:
        if launch.poll() is None:
            launch.terminate()
            launch.wait(timeout=20)
        listener.close()
    print(report)
    assert launch.returncode == 0, log[-3000:]
    # the heartbeat went on (1 Hz; MAVSDK gives up after 3 s without one)
    gaps = np.diff([t0, *beats, t_end])
    assert gaps.max() < 3.0, (fuzz_s, beats)
    # memory stayed flat: no growth over the last 80,000 datagrams (the first
    # 20,000 and the oversize mesh may grow the allocator's arenas once)
    _, rss_warm_kb, rss_after_kb = report["rss_kb"]  # type: ignore[misc]
    assert rss_after_kb - rss_warm_kb < 4_000, report
    # it kept flying exactly as without the fuzzing
    traj = np.load(out / "trajectory.npz")
    ref = simulate(scn, "proposed").as_arrays(scn)
    assert np.array_equal(np.round(traj["t"] * 1000), np.round(ref["t"] * 1000))
    assert np.abs(traj["pos_enu_m"] - ref["pos_enu_m"]).max() < 1e-4
    # the zenoh garbage was refused and counted, by the vehicles and the station
    v1_log = (out / "logs" / "vehicle-1.log").read_text()
    assert "Traceback" not in v1_log and "Traceback" not in log
    stopped = next(line for line in v1_log.splitlines() if "stopped at" in line)
    # a lockstep vehicle reads these (the real-time keys: tests/test_fleet_link.py)
    for key in ("tick", "config", "mesh", "poses"):
        assert f"'{key}':" in stopped, stopped
    assert "'leader':" not in stopped, "a lockstep vehicle subscribed to the real-time leader"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["rejected_payloads"] > 0

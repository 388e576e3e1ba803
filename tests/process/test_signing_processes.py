"""MAVLink 2 signing on real processes (issue 6, point 1).

- A vehicle started with `--signing-key` and our own pymavlink clients: an
  unsigned arm, an arm signed with another key and a replayed signed frame get
  no ACK and change nothing; an arm signed with the key (pymavlink's
  `setup_signing`) is ACCEPTED; the vehicle's own telemetry is signed on both
  links (link ids 0 and 1); a STATUSTEXT and the stop line count the rejections.
- MAVProxy with its `signing` module (`signing key PASSPHRASE`, the key file made
  by `swarm-sitl keygen --from-passphrase`): its arm is refused before the key
  is set, ACCEPTED after.
- A lockstep launch with `--signing-key`: the ground station and every vehicle
  sign, the mission completes and writes metrics; a key file readable by
  others, a missing one and one of the wrong length are refused with one line
  and exit status 2.

The mavproxy package is a test dependency (pyproject `test` extra): without it
this module fails at import, it is never skipped.
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import MAVProxy  # noqa: F401  (the client under test must be installed: fail, not skip)
import pytest

os.environ.setdefault("MAVLINK20", "1")
from mavproxy_client import MavProxy
from pymavlink import mavutil
from sitl import CLI, ROOT, Listener, run_launch

from protocol.mavlink import parse_datagram
from protocol.ports import PortPlan, free_port_offset
from protocol.signing import SignedParser, key_from_passphrase, load_key, write_key
from world.fleets import fleet_scenario_text

m = mavutil.mavlink
ARM = m.MAV_CMD_COMPONENT_ARM_DISARM
ARMED = m.MAV_MODE_FLAG_SAFETY_ARMED
STARTUP_S = 90.0  # a vehicle process imports numpy/scipy/trimesh: slow on a loaded VM
REJECTED_RX = re.compile(r"Rejected (\d+) unsigned, (\d+) bad sig, (\d+) replayed")


def _wait_msg(conn: Any, kind: str, timeout_s: float, cond: Any = lambda msg: True) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if msg is not None and cond(msg):
            return msg
    raise AssertionError(f"no {kind} within {timeout_s} s")


def _acks_within(conn: Any, command: int, window_s: float) -> list[Any]:
    """Every COMMAND_ACK for `command` seen in the next `window_s` seconds."""
    acks = []
    end = time.monotonic() + window_s
    while time.monotonic() < end:
        msg = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if msg is not None and msg.command == command:
            acks.append(msg)
    return acks


def _armed_now(conn: Any) -> bool:
    """The armed flag of the next heartbeat (after what is queued)."""
    return bool(_wait_msg(conn, "HEARTBEAT", 5.0).base_mode & ARMED)


def _arm_frame(sender: Any, arm: bool) -> bytes:
    return bytes(
        m.MAVLink_command_long_message(1, 1, ARM, 0, float(arm), 0, 0, 0, 0, 0, 0).pack(sender)
    )


def _stop(proc: subprocess.Popen[str]) -> str:
    """Terminate a child, return its output (its stop line is the last)."""
    if proc.poll() is None:
        proc.terminate()
    try:
        out, _ = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate(timeout=10)
    return out


def _stop_line_rejections(output: str) -> dict[str, int]:
    found = re.search(r"signing rejections (\{[^}]*\})", output)
    assert found, output[-2000:]
    return json.loads(found[1].replace("'", '"'))


def _counts(statustext: Any) -> list[int] | None:
    """The [unsigned, bad signature, replay] totals of a rejection report."""
    found = REJECTED_RX.search(statustext.text)
    return [int(x) for x in found.groups()] if found else None


def _is_signed(frame: bytes, link_id: int) -> bool:
    return frame[0] == 0xFD and bool(frame[2] & 0x01) and frame[-13] == link_id


def test_a_signing_vehicle_takes_only_fresh_commands_signed_with_its_key(tmp_path: Path) -> None:
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    key_file = tmp_path / "swarm.key"
    key = write_key(key_file)
    other_key = bytes(reversed(key))
    # where the vehicle's ground-station link sends (no ground station here)
    gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_sock.bind(plan.vehicle_gcs_remote(1))
    gcs_sock.settimeout(1.0)
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{plan.vehicle_api_remote(1)[1]}", source_system=200, source_component=190
    )
    args = [*CLI, "vehicle", "--id", "1", "--port-offset", str(offset)]
    proc = subprocess.Popen(
        [*args, "--signing-key", str(key_file)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    texts: list[Any] = []  # every STATUSTEXT, whichever wait reads it
    conn.message_hooks.append(
        lambda _, msg: texts.append(msg) if msg.get_type() == "STATUSTEXT" else None
    )
    try:
        # telemetry is signed with the key: link 0 on the API link, 1 on the other
        hb = _wait_msg(conn, "HEARTBEAT", STARTUP_S)
        api_frame = bytes(hb.get_msgbuf())
        assert _is_signed(api_frame, 0)
        assert parse_datagram(SignedParser(key, 0, 0, time.time), api_frame)[0]
        assert parse_datagram(SignedParser(other_key, 0, 0, time.time), api_frame) == ([], True)
        gcs_frame, _ = gcs_sock.recvfrom(65535)
        assert _is_signed(gcs_frame, 1)
        assert parse_datagram(SignedParser(key, 0, 0, time.time), gcs_frame)[0]
        assert parse_datagram(SignedParser(other_key, 0, 0, time.time), gcs_frame) == ([], True)

        # unsigned: no ACK, still disarmed (this client sees every message)
        conn.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert _acks_within(conn, ARM, 3.0) == []
        assert not _armed_now(conn)
        # signed with another key: the same
        conn.write(_arm_frame(SignedParser(other_key, 200, 190, time.time), True))
        assert _acks_within(conn, ARM, 3.0) == []
        assert not _armed_now(conn)

        # signed with the key by pymavlink itself: ACCEPTED
        conn.setup_signing(key, sign_outgoing=True)
        conn.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        (ack,) = _acks_within(conn, ARM, 3.0)
        assert ack.result == m.MAV_RESULT_ACCEPTED and ack.get_signed()
        assert _wait_msg(conn, "HEARTBEAT", 5.0, lambda h: h.base_mode & ARMED)
        # a signed disarm, captured: accepted once
        disarm = _arm_frame(conn.mav, False)
        conn.write(disarm)
        (ack,) = _acks_within(conn, ARM, 3.0)
        assert ack.result == m.MAV_RESULT_ACCEPTED
        assert _wait_msg(conn, "HEARTBEAT", 5.0, lambda h: not h.base_mode & ARMED)
        conn.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert _acks_within(conn, ARM, 2.0)[0].result == m.MAV_RESULT_ACCEPTED
        assert _wait_msg(conn, "HEARTBEAT", 5.0, lambda h: h.base_mode & ARMED)
        # ... and the same bytes again from a raw socket: a replay, ignored (armed
        # on the ground, the vehicle disarms by itself only after 10 s)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.sendto(disarm, plan.vehicle_api_local(1))
        assert _acks_within(conn, ARM, 2.0) == []
        assert _armed_now(conn)

        # the operator is told, in a WARNING STATUSTEXT (at most every 5 s)
        deadline = time.monotonic() + 20.0
        while not any(_counts(t) == [1, 1, 1] for t in texts):
            assert time.monotonic() < deadline, f"no report of all three in {texts}"
            conn.recv_match(blocking=True, timeout=0.5)
        assert all(t.severity == m.MAV_SEVERITY_WARNING for t in texts if _counts(t))
        assert [_counts(t) for t in texts if _counts(t)] == sorted(
            _counts(t) for t in texts if _counts(t)
        )  # totals that only grow
    finally:
        output = _stop(proc)
        conn.close()
        gcs_sock.close()
    assert proc.returncode == 0, output[-2000:]
    assert "signing required" in output
    assert _stop_line_rejections(output) == {"unsigned": 1, "bad_signature": 1, "replay": 1}


def test_mavproxy_arms_a_signing_vehicle_only_with_the_signing_key(tmp_path: Path) -> None:
    passphrase = f"swarm-{os.getpid()}-{time.monotonic_ns()}"
    key_file = tmp_path / "mavproxy.key"
    made = subprocess.run(
        [*CLI, "keygen", str(key_file), "--from-passphrase"],
        cwd=ROOT,
        input=passphrase + "\n",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert made.returncode == 0, made.stderr
    assert "signing key" in made.stdout  # how to use it with MAVProxy
    assert load_key(key_file) == key_from_passphrase(passphrase)
    assert key_file.stat().st_mode & 0o777 == 0o600

    offset = free_port_offset(1)
    plan = PortPlan(offset)
    # the vehicle's API link, heard by a silent plain parser (no key: signed frames
    # parse without checking; it sends nothing the vehicle would refuse)
    watch = Listener(plan.vehicle_api_remote(1)[1], 1, heartbeat=False)
    vehicle = subprocess.Popen(
        [
            *CLI,
            "vehicle",
            "--id",
            "1",
            "--port-offset",
            str(offset),
            "--signing-key",
            str(key_file),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    state_dir = tmp_path / "mavproxy"
    state_dir.mkdir()
    mp = None
    try:
        watch.wait("HEARTBEAT", lambda hb: True, STARTUP_S)
        mp = MavProxy(
            f"udpout:127.0.0.1:{plan.vehicle_gcs_local(1)[1]}", state_dir, "arm,cmdlong,signing"
        )
        # without the key: MAVProxy's messages are refused, it never hears the
        # vehicle, and its arm changes nothing
        assert mp.seen(r"Loaded module signing", 0, 60.0), "\n".join(mp.lines[-30:])
        time.sleep(2.0)  # MAVProxy up and sending (heartbeats)
        at = mp.send("arm throttle")
        assert not mp.seen(r"ACCEPTED|Detected vehicle", at, 6.0)
        assert not any(armed for armed, _ in watch.modes)  # no heartbeat ever showed it armed
        # with the key: detected, arm ACCEPTED, the vehicle armed
        at = mp.send(f"signing key {passphrase}")
        assert mp.seen(r"Setup signing key", at, 10.0), "\n".join(mp.lines[-30:])
        assert mp.seen(r"Detected vehicle 1:1", at, 20.0), "\n".join(mp.lines[-30:])
        at = mp.send("arm throttle")
        assert mp.seen(r"COMPONENT_ARM_DISARM: ACCEPTED", at, 15.0), "\n".join(mp.lines[-30:])
        watch.wait("HEARTBEAT", lambda hb: bool(hb.base_mode & ARMED), 10.0)
    finally:
        if mp is not None:
            mp.close()
        output = _stop(vehicle)
        watch.close()
    assert vehicle.returncode == 0, output[-2000:]
    assert _stop_line_rejections(output)["unsigned"] > 0  # MAVProxy's unsigned messages


def _write_key_file(path: Path, mode: int, data: bytes) -> Path:
    path.write_bytes(data)
    path.chmod(mode)
    return path


def test_a_lockstep_launch_with_a_signing_key_flies_signed_end_to_end(tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key = write_key(key_file)
    scn = tmp_path / "fleet-2.toml"
    scn.write_text(fleet_scenario_text(2, 10.0))
    out = tmp_path / "run"
    offset = free_port_offset(2)
    args = ["--port-offset", str(offset), "--no-web", "--signing-key", str(key_file)]
    proc = run_launch(scn, out, "--clock", "lockstep", *args)
    assert "MAVLink 2 signing" in proc.stdout  # the ground station says it signs
    metrics = json.loads((out / "metrics.json").read_text())
    # the hub had the key and refused nothing: every vehicle message was signed
    assert metrics["signing_rejections"] == {"unsigned": 0, "bad_signature": 0, "replay": 0}
    assert metrics["sim_time_s"] == pytest.approx(10.0) and metrics["collisions"] == 0
    for vid in (1, 2):
        # the vehicles required signatures and the ground station's all passed
        log = (out / "logs" / f"vehicle-{vid}.log").read_text()
        assert "signing required" in log
        assert _stop_line_rejections(log) == {"unsigned": 0, "bad_signature": 0, "replay": 0}
        # what the ground station recorded is signed (link 1, the station's link)
        tlog = mavutil.mavlink_connection(str(out / "tlogs" / f"vehicle-{vid}.tlog"))
        checker = SignedParser(key, 0, 0, lambda: 0.0)
        frames = 0
        while (msg := tlog.recv_match()) is not None:
            frame = bytes(msg.get_msgbuf())
            assert _is_signed(frame, 1) and parse_datagram(checker, frame)[0]
            frames += 1
        assert frames > 100


@pytest.mark.parametrize(
    ("command", "case"),
    [("launch", c) for c in ("group-readable", "world-readable", "missing", "too short", "not hex")]
    + [("vehicle", "group-readable"), ("gcs", "group-readable"), ("vehicle", "missing")],
)
def test_an_unusable_key_file_is_refused_in_one_line_with_status_2(
    tmp_path: Path, case: str, command: str
) -> None:
    good = bytes(range(32))
    key_file = {
        "group-readable": lambda: _write_key_file(tmp_path / "k", 0o640, good.hex().encode()),
        "world-readable": lambda: _write_key_file(tmp_path / "k", 0o604, good),
        "missing": lambda: tmp_path / "absent.key",
        "too short": lambda: _write_key_file(tmp_path / "k", 0o600, good[:16]),
        "not hex": lambda: _write_key_file(tmp_path / "k", 0o600, b"z" * 64),
    }[case]()
    argv = {
        "launch": ["launch", "paper-static", "--no-web"],
        "vehicle": ["vehicle", "--id", "1"],
        "gcs": ["gcs", "paper-static", "--no-web"],
    }[command]
    offset = str(free_port_offset(1))
    proc = subprocess.run(
        [*CLI, *argv, "--port-offset", offset, "--signing-key", str(key_file)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(key_file) in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout

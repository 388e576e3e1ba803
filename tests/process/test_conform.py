"""`swarm-sitl conform ENDPOINT` on real processes and sockets (issue 17 item 7).

Requirement: the conformance rules run against any MAVLink 2 autopilot at an
endpoint (udpin/udp/udpout/tcp), one PASS / FAIL / N/A line per rule with what
it saw; rules that move the vehicle only with --allow-flight (the vehicle left
landed and disarmed); our vehicle passes every rule (alone with --allow-flight,
and inside a running launch); a heartbeat-only endpoint fails the rules it
cannot answer and is N/A where a rule cannot apply; a bad or silent endpoint is
one line and exit 2; each rule has its own timeout. The QGroundControl connect
sequence (conform.qgc) completes every step on the first try on our vehicle.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from sitl import CLI, ROOT, child_process, start_launch, stop_process

from protocol.ports import PortPlan, free_port_offset
from swarm_sitl.conform.qgc import QgcConnect
from swarm_sitl.conform.registry import all_rules
from swarm_sitl.conform.run import open_client

LINE = re.compile(r"^(PASS|FAIL|N/A )\s+(\S+)\s+(.*)$")
FLIGHT = {r.id for r in all_rules() if r.moves}
ALL = {r.id for r in all_rules()}


def conform(*args: str, timeout_s: float = 900.0) -> tuple[int, dict[str, tuple[str, str]], str]:
    """Run the command; (exit code, {rule: (status, detail)}, output)."""
    proc = subprocess.run(
        [*CLI, "conform", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout_s
    )
    lines = {}
    for text in proc.stdout.splitlines():
        if mt := LINE.match(text):
            lines[mt.group(2)] = (mt.group(1).strip(), mt.group(3))
    return proc.returncode, lines, proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory: pytest.TempPathFactory) -> Iterator[PortPlan]:
    """A lone `swarm-sitl vehicle --id 1` (it flies for any client)."""
    plan = PortPlan(free_port_offset(1))
    log = tmp_path_factory.mktemp("vehicle") / "vehicle.log"
    args = [*CLI, "vehicle", "--id", "1", "--port-offset", str(plan.offset)]
    with child_process(args, log):
        yield plan


def test_our_vehicle_passes_every_rule_with_flight(vehicle: PortPlan, tmp_path: Path) -> None:
    api = vehicle.vehicle_api_remote(1)[1]
    report = tmp_path / "report.md"
    code, lines, out = conform(f"udpin:127.0.0.1:{api}", "--allow-flight", "--report", str(report))
    assert set(lines) == ALL, out
    failed = {k: v for k, v in lines.items() if v[0] != "PASS"}
    assert not failed, out
    assert code == 0 and f"{len(ALL)} passed, 0 failed, 0 not applicable" in out
    md = report.read_text()
    assert md.count("| PASS |") == len(ALL) and "`qgc.connect`" in md


def test_qgc_connect_sequence_completes_every_step_first_try(vehicle: PortPlan) -> None:
    client, _ident = open_client(f"udpin:127.0.0.1:{vehicle.vehicle_api_remote(1)[1]}", 1, 30.0)
    try:
        steps = QgcConnect(client).run()
    finally:
        client.link.close()
    names = [s.name for s in steps]
    assert names == [
        "autopilot version",
        "protocol version",
        "standard modes",
        "component metadata",
        "parameters",
        "mission",
        "fence",
        "rally",
    ]
    for s in steps:
        assert s.first_try, s
    assert all(s.status == "ok" for s in steps if s.name != "component metadata"), steps


@pytest.mark.parametrize("form", ["udpout", "udp"])
def test_other_endpoint_forms(vehicle: PortPlan, form: str) -> None:
    """udpout: we speak first, to the vehicle's API port (it answers the address
    it last heard from); udp: listen, as udpin."""
    if form == "udpout":
        endpoint = f"udpout:127.0.0.1:{vehicle.vehicle_api_local(1)[1]}"
    else:
        endpoint = f"udp:127.0.0.1:{vehicle.vehicle_api_remote(1)[1]}"
    code, lines, out = conform(
        endpoint,
        "--sysid",
        "1",
        "--rule",
        "identity.autopilot-version",
        "--rule",
        "params.list",
        "--rule",
        "flight.arm-disarm",
    )
    assert code == 0, out
    assert lines["identity.autopilot-version"][0] == "PASS", out
    assert lines["params.list"][0] == "PASS", out
    assert lines["flight.arm-disarm"] == ("N/A", "moves the vehicle: run with --allow-flight")


def test_a_heartbeat_only_endpoint_fails_the_right_rules(tmp_path: Path) -> None:
    plan = PortPlan(free_port_offset(1))
    port = plan.vehicle_api_remote(1)[1]
    script = [
        sys.executable,
        str(ROOT / "tests" / "process" / "heartbeat_only.py"),
        f"udpout:127.0.0.1:{port}",
        "7",
    ]
    with child_process(script, tmp_path / "hb.log"):
        code, lines, out = conform(f"udpin:127.0.0.1:{port}")
    assert code == 1 and set(lines) == ALL, out
    status = {k: v[0] for k, v in lines.items()}
    passing = {
        "heartbeat.present",
        "heartbeat.rate",
        "heartbeat.content",
        "link.mavlink2",
        "link.sequence",
        "modes.heartbeat-decode",
    }
    na = {"ping", "timesync", "commands.message-interval"} | FLIGHT  # no ATTITUDE to change
    assert {k for k, s in status.items() if s == "PASS"} == passing, out
    assert {k for k, s in status.items() if s == "N/A"} == na, out
    assert {k for k, s in status.items() if s == "FAIL"} == ALL - passing - na, out
    assert "no COMMAND_ACK" in lines["identity.autopilot-version"][1]
    assert "no PARAM_VALUE" in lines["params.list"][1]
    assert "no MISSION_COUNT" in lines["mission.download"][1]
    assert "autopilot version: failed" in lines["qgc.connect"][1]


@pytest.mark.parametrize(
    ("endpoint", "needle"),
    [
        ("serial:/dev/ttyUSB0", "expected udpin:HOST:PORT"),
        ("udpin:127.0.0.1:70000", "outside 1..65535"),
        ("udpin:127.0.0.1:x", "not a number"),
        ("udpin:203.0.113.7:14540", "cannot bind"),
        ("tcp:127.0.0.1:{closed}", "cannot connect"),
        ("udpin:127.0.0.1:{closed}", "no HEARTBEAT"),
    ],
)
def test_bad_or_silent_endpoint_is_one_line_exit_2(endpoint: str, needle: str) -> None:
    closed = PortPlan(free_port_offset(1)).vehicle_api_remote(1)[1]
    code, _, out = conform(endpoint.format(closed=closed), "--wait", "2")
    assert code == 2, out
    lines = out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarm-sitl: error: ") and needle in out, out


def test_conform_against_a_vehicle_of_a_running_launch(tmp_path: Path) -> None:
    """Every rule but the flight ones (the ground station flies the fleet)
    passes on vehicle 2 of a launch; the flight rules are N/A."""
    offset = free_port_offset(2)
    plan = PortPlan(offset)
    scenario = tmp_path / "two.toml"
    from world.fleets import fleet_scenario_text

    scenario.write_text(fleet_scenario_text(2, 120.0))
    proc = start_launch(scenario, tmp_path / "out", "--port-offset", str(offset), "--no-web")
    try:
        code, lines, out = conform(
            f"udpin:127.0.0.1:{plan.vehicle_api_remote(2)[1]}", "--sysid", "2", "--wait", "60"
        )
    finally:
        stop_process(proc)
    assert set(lines) == ALL, out
    assert {k for k, v in lines.items() if v[0] == "N/A"} == FLIGHT, out
    assert all(v[0] == "PASS" for k, v in lines.items() if k not in FLIGHT), out
    assert code == 0, out


def test_tcp_endpoint(tmp_path: Path) -> None:
    """tcp:HOST:PORT (ArduPilot SITL's form): the heartbeat-only script as a TCP
    server (mavutil tcpin), conform as the client."""
    port = PortPlan(free_port_offset(1)).vehicle_api_remote(1)[1]
    script = [
        sys.executable,
        str(ROOT / "tests" / "process" / "heartbeat_only.py"),
        f"tcpin:127.0.0.1:{port}",
        "5",
    ]
    with child_process(script, tmp_path / "hb.log"):
        for _ in range(50):  # until the server listens
            code, lines, out = conform(
                f"tcp:127.0.0.1:{port}",
                "--rule",
                "heartbeat.present",
                "--rule",
                "heartbeat.content",
                "--wait",
                "5",
            )
            if "cannot connect" not in out:
                break
    assert code == 0, out
    assert lines["heartbeat.present"] == ("PASS", "system 5 component 1, type 2, autopilot 12")
    assert lines["heartbeat.content"][0] == "PASS", out

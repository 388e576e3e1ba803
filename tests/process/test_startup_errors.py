"""Start-up mistakes on the real command line: one line, exit status 2, no traceback.

Finding 4 of issue 14: `swarm-sitl vehicle --id 300` ended in a struct.error
traceback, and a second launch on the ports of a running one in a zenoh
ZError traceback. Now each start-up mistake is one `error:` line (the value
and its range, the port, its holder and `--port-offset`) and exit status 2;
the boundary values of every option are checked without processes in
tests/unit/test_cli_boundaries.py.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
from sitl import CLI, ROOT, start_launch

from protocol.ports import PortPlan, free_port_offset
from swarm_sitl.cli_types import InputError
from swarm_sitl.port_check import bind_failure, check_free, station_ports, vehicle_ports
from world.fleets import fleet_scenario_text


def _run(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*CLI, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout_s
    )


def _one_error_line(proc: subprocess.CompletedProcess[str]) -> str:
    """The run ended with status 2 and exactly one `error:` line, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, proc.stderr
    return errors[0]


def test_vehicle_id_300_is_one_line_naming_the_range() -> None:
    line = _one_error_line(_run("vehicle", "--id", "300"))
    assert "--id" in line and "1..244" in line and "300" in line


MISTAKES = [
    (["vehicle", "--id", "1", "--home", "47,8,1e12"], ["--home", "alt"]),
    (["vehicle", "--id", "1", "--start=1e9,0,0"], ["--start", "x"]),
    (["vehicle", "--id", "1", "--port-offset", "60000"], ["--port-offset", "-6423..44291"]),
    (["vehicle", "--id", "1", "--fleet", "a/b"], ["--fleet", "a/b"]),
    (["vehicle", "--id", "1", "--host", "10.255.255.1"], ["10.255.255.1", "--host"]),
    (
        ["vehicle", "--id", "1", "--api-unsigned-loopback"],
        ["--api-unsigned-loopback", "--signing-key"],
    ),
    (["gcs", "paper-static", "--no-web", "--speed", "0"], ["--speed"]),
    (["gcs", "paper-static", "--no-web", "--port-offset", "633"], ["633", "8080"]),
    (["launch", "paper-static", "--link-loss", "1"], ["--link-loss"]),
    (["launch", "paper-static", "--web-port", "70000"], ["--web-port", "1..65535"]),
    (["run", "paper-static", "--duration", "inf"], ["--duration"]),
    (
        ["run", "paper-static", "--out", "/proc/no/such/folder", "--quiet"],
        ["/proc/no/such/folder"],
    ),
    (["replay", "/nonexistent-run"], ["/nonexistent-run"]),
    (["run", "/nonexistent.toml"], ["/nonexistent.toml"]),
    (["keygen", ""], ["file"]),
]


@pytest.mark.parametrize(
    ("args", "words"), MISTAKES, ids=[" ".join(a) or repr(a) for a, _ in MISTAKES]
)
def test_each_start_up_mistake_is_one_line_with_status_2(args: list[str], words: list[str]) -> None:
    line = _one_error_line(_run(*args))
    for word in words:
        assert word in line, line


def test_api_unsigned_loopback_is_refused_on_an_address_other_machines_reach(
    tmp_path: Path,
) -> None:
    from protocol.signing import write_key

    key = tmp_path / "k.key"
    write_key(key)
    line = _one_error_line(
        _run(
            "vehicle",
            "--id",
            "1",
            "--signing-key",
            str(key),
            "--api-unsigned-loopback",
            "--host",
            "0.0.0.0",
        )
    )
    assert "--api-unsigned-loopback" in line and "0.0.0.0" in line and "loopback" in line


def test_ports_held_by_this_process_are_named_with_its_pid() -> None:
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    held = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    held.bind(("127.0.0.1", plan.gcs_port))
    try:
        with pytest.raises(InputError) as err:
            check_free(station_ports(plan), "gcs")
        text = str(err.value)
        assert (
            f"UDP port {plan.gcs_port} (ground-station MAVLink) is in use by pid {os.getpid()}"
            in text
        )
        assert "--port-offset" in text and "swarm-sitl gcs --help" in text
        check_free(vehicle_ports(plan, 1), "vehicle")  # the vehicle's ports are free
        # after a race (bound between the check and the bind): the same line
        race = bind_failure(station_ports(plan), "gcs", OSError(98, "Address already in use"))
        assert race is not None and f"pid {os.getpid()}" in str(race)
        assert bind_failure(station_ports(plan), "gcs", ValueError("not a port")) is None
    finally:
        held.close()
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.bind(("127.0.0.1", plan.zenoh_port))
    listener.listen()
    try:
        with pytest.raises(
            InputError, match=rf"TCP port {plan.zenoh_port} \(zenoh router\) is in use by pid"
        ):
            check_free(station_ports(plan), "gcs")
    finally:
        listener.close()


@pytest.mark.slow
def test_a_second_launch_gcs_or_vehicle_on_busy_ports_names_the_port_and_the_way_out(
    tmp_path: Path,
) -> None:
    scn = tmp_path / "fleet-2.toml"
    scn.write_text(fleet_scenario_text(2, 600.0))
    offset = free_port_offset(2)
    plan = PortPlan(offset)
    first = start_launch(scn, tmp_path / "first", "--port-offset", str(offset), "--no-web")
    try:
        deadline = time.monotonic() + 180
        assert first.stdout is not None
        for line in first.stdout:  # the station and both vehicles are up
            if "armed in formation mode" in line:
                break
            assert time.monotonic() < deadline
        second = _run(
            "launch",
            str(scn),
            "--port-offset",
            str(offset),
            "--no-web",
            "--out",
            str(tmp_path / "second"),
        )
        line = _one_error_line(second)
        gcs_pid = re.search(r"in use by pid (\d+) \(swarm-sitl gcs ", line)
        assert f"UDP port {plan.gcs_port} (ground-station MAVLink) is in use" in line, line
        assert gcs_pid, line
        assert "--port-offset N, e.g. " in line and "swarm-sitl launch --help" in line, line
        assert not (tmp_path / "second").exists()  # refused before anything started
        gcs = _one_error_line(_run("gcs", str(scn), "--port-offset", str(offset), "--no-web"))
        assert f"UDP port {plan.gcs_port}" in gcs and "swarm-sitl gcs --help" in gcs
        api_port = plan.vehicle_api_local(2)[1]
        vehicle = _one_error_line(_run("vehicle", "--id", "2", "--port-offset", str(offset)))
        assert f"UDP port {api_port} (vehicle 2 API link) is in use by pid" in vehicle
        assert "(swarm-sitl vehicle --id 2 " in vehicle
        assert first.poll() is None  # the first launch flies on
    finally:
        if first.poll() is None:
            first.send_signal(signal.SIGTERM)
        first.wait(timeout=30)

"""Separate hosts: the ground station and each vehicle in a network namespace of
its own, joined only by veth pairs, so they reach each other only over those
links (MAVLink over UDP, zenoh over TCP to the station's router), as on separate
machines. Needs root (CI runs as root); where namespaces are not permitted the
test is skipped with the reason, never passed.

    station namespace  10.77.I.1 --veth-- 10.77.I.2  vehicle I's namespace
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from world.fleets import fleet_scenario_text

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "swarm_sitl.cli"]
N_VEHICLES = 2


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)


def _must(*args: str) -> None:
    done = _ip(*args)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")


@pytest.fixture
def namespaces() -> Iterator[tuple[str, list[str]]]:
    tag = f"sw{os.getpid() % 100000}"
    station, vehicles = f"{tag}g", [f"{tag}v{i}" for i in range(1, N_VEHICLES + 1)]
    probe = _ip("netns", "add", station) if os.geteuid() == 0 else None
    if probe is None or probe.returncode != 0:
        why = "not root" if probe is None else probe.stderr.strip()
        pytest.skip(f"network namespaces are not permitted here ({why})")
    try:
        _must("-n", station, "link", "set", "lo", "up")
        for i, ns in enumerate(vehicles, start=1):
            _must("netns", "add", ns)
            _must("-n", ns, "link", "set", "lo", "up")
            a, b = f"{tag}a{i}", f"{tag}b{i}"
            _must("link", "add", a, "type", "veth", "peer", "name", b)
            _must("link", "set", a, "netns", station)
            _must("link", "set", b, "netns", ns)
            _must("-n", station, "addr", "add", f"10.77.{i}.1/24", "dev", a)
            _must("-n", ns, "addr", "add", f"10.77.{i}.2/24", "dev", b)
            _must("-n", station, "link", "set", a, "up")
            _must("-n", ns, "link", "set", b, "up")
        yield station, vehicles
    finally:
        for ns in (station, *vehicles):
            _ip("netns", "del", ns)  # takes its veth ends with it


def test_formation_flies_with_every_process_on_its_own_host(
    namespaces: tuple[str, list[str]], tmp_path: Path
) -> None:
    station, vehicle_ns = namespaces
    scenario = tmp_path / "two-hosts.toml"
    scenario.write_text(fleet_scenario_text(N_VEHICLES, 20.0))
    out = tmp_path / "out"
    fleet = "hosts"
    gcs = subprocess.Popen(
        [
            "ip",
            "netns",
            "exec",
            station,
            *CLI,
            "gcs",
            str(scenario),
            "--clock",
            "lockstep",
            "--out",
            str(out),
            "--fleet",
            fleet,
            "--host",
            "0.0.0.0",
            "--no-web",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    vehicles = []
    try:
        from world.scenario import load_scenario

        starts = load_scenario(str(scenario)).initial_enu_m
        for i, ns in enumerate(vehicle_ns, start=1):
            vehicles.append(
                subprocess.Popen(
                    [
                        "ip",
                        "netns",
                        "exec",
                        ns,
                        *CLI,
                        "vehicle",
                        "--id",
                        str(i),
                        "--start=" + ",".join(repr(c) for c in starts[i - 1]),
                        "--host",
                        f"10.77.{i}.2",
                        "--gcs-host",
                        f"10.77.{i}.1",
                        "--fleet",
                        fleet,
                        "--clock",
                        "lockstep",
                    ],
                    cwd=ROOT,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        log, _ = gcs.communicate(timeout=300)
    finally:
        for p in [gcs, *vehicles]:
            if p.poll() is None:
                p.terminate()
        for p in [gcs, *vehicles]:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
    assert gcs.returncode == 0, log
    metrics = json.loads((out / "metrics.json").read_text())
    print({k: metrics[k] for k in ("max_tracking_error_m", "min_separation_m", "sim_time_s")})
    assert metrics["source"] == "mavlink telemetry"
    assert metrics["sim_time_s"] == pytest.approx(20.0, abs=0.05)
    assert metrics["min_separation_m"] > 0.7
    assert metrics["max_tracking_error_m"] < 0.5  # every vehicle followed its formation agent
    for i in range(1, N_VEHICLES + 1):
        assert (out / "tlogs" / f"vehicle-{i}.tlog").stat().st_size > 10_000

"""docker/: the compose file checked against the code, and flown for real.

Parsed (always): every service's command is a valid `swarm-sitl` invocation,
its addresses agree across services, its published ports are the port plan's,
and the vehicles are the scenario's (ids and start positions), with the
compose file's variables at their defaults and at the values docker/fly.sh
sets; the 40-s scenario of docker/scenarios/ is paper-dynamic but for its
duration; the Dockerfile installs the whole build context, on a base given as
a build argument.

Flown (when a container engine is here): docker/fly.sh builds the image
(podman: on the Debian base of docker/debian-base.sh, as Docker Hub is not
reachable from CI), flies compose.yaml with every vehicle, then again with
one vehicle's container killed, and checks the results. Without podman or
docker, or without a compose tool that keeps fixed addresses, the test is
skipped and says why: it never passes without having flown.
"""

from __future__ import annotations

import ipaddress
import json
import os
import re
import shutil
import subprocess
import time
import tomllib
from pathlib import Path
from typing import Any

import pytest
import yaml

from protocol.ports import PortPlan
from swarm_sitl.cli import build_parser
from world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
COMPOSE = DOCKER / "compose.yaml"
SHORT = DOCKER / "scenarios" / "paper-dynamic-40s.toml"
_VAR = re.compile(r"\$\{(\w+)(?::-([^}]*))?\}")


def _interpolate(value: Any, env: dict[str, str]) -> Any:
    """The compose file's `${NAME:-default}` substitution, as compose makes it."""
    if isinstance(value, str):
        return _VAR.sub(lambda m: env.get(m.group(1)) or m.group(2) or "", value)
    if isinstance(value, list):
        return [_interpolate(v, env) for v in value]
    if isinstance(value, dict):
        return {k: _interpolate(v, env) for k, v in value.items()}
    return value


FLY_ENV = {  # what docker/fly.sh sets (one of its random picks)
    "SWARM_NET": "172.28.163",
    "SWARM_PUBLISH_IP": "127.210.59.153",
    "SWARM_IMAGE": "localhost/swarm-sitl:latest",
    "SWARM_SCENARIO": "/home/pilot/scenarios/paper-dynamic-40s.toml",
}


@pytest.fixture(scope="module", params=["defaults", "fly.sh"])
def compose(request: pytest.FixtureRequest) -> dict[str, Any]:
    env = {} if request.param == "defaults" else FLY_ENV
    return _interpolate(yaml.safe_load(COMPOSE.read_text()), env)


def _scenario(name: str) -> Any:
    """A station's scenario argument: a built-in name, or a file of docker/scenarios/."""
    in_container = "/home/pilot/scenarios/"
    if name.startswith(in_container):
        return load_scenario(str(DOCKER / "scenarios" / name.removeprefix(in_container)))
    return load_scenario(name)


def _args(service: dict[str, Any]) -> Any:
    cmd = service["command"]
    assert isinstance(cmd, list) and all(isinstance(c, str) for c in cmd)
    try:
        return build_parser().parse_args(cmd)
    except SystemExit as exc:  # argparse refuses: not a valid invocation
        raise AssertionError(f"invalid swarm-sitl command {cmd}") from exc


def _published(service: dict[str, Any]) -> set[tuple[str, int, int, str]]:
    out = set()
    for spec in service.get("ports", []):
        m = re.fullmatch(r"([\d.]+):(\d+):(\d+)/(udp|tcp)", spec)
        assert m, spec
        out.add((m.group(1), int(m.group(2)), int(m.group(3)), m.group(4)))
    return out


def test_every_service_runs_a_valid_swarm_sitl_command(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert set(services) == {"gcs", *(f"vehicle-{i}" for i in range(1, 5))}
    for name, service in services.items():
        args = _args(service)
        assert args.command == ("gcs" if name == "gcs" else "vehicle"), name
        assert service["image"] == services["gcs"]["image"]
    gcs = _args(services["gcs"])
    # the station ends when the mission does (results written): `up` and fly.sh end
    assert not gcs.keep_open and not gcs.no_web
    assert gcs.out.startswith("/home/pilot/runs/")
    assert "runs:/home/pilot/runs" in services["gcs"]["volumes"]
    assert "runs" in compose["volumes"]


def test_addresses_ports_and_vehicles_match_the_port_plan_and_scenario(
    compose: dict[str, Any],
) -> None:
    services = compose["services"]
    subnet = ipaddress.IPv4Network(compose["networks"]["swarm"]["ipam"]["config"][0]["subnet"])
    gateway = compose["networks"]["swarm"]["ipam"]["config"][0]["gateway"]
    assert ipaddress.IPv4Address(gateway) in subnet
    gcs = _args(services["gcs"])
    gcs_ip = services["gcs"]["networks"]["swarm"]["ipv4_address"]
    scn = _scenario(gcs.scenario)
    plan = PortPlan(gcs.port_offset)
    assert gcs.host == "0.0.0.0" and gcs.web_host == "0.0.0.0"  # reachable from outside
    web = gcs.web_port if gcs.web_port is not None else plan.web_port
    (publish_ip, *_), *_ = _published(services["gcs"])
    assert ipaddress.IPv4Address(publish_ip).is_loopback  # nothing published off the host
    assert _published(services["gcs"]) == {(publish_ip, web, web, "tcp")}
    assert len([s for s in services if s.startswith("vehicle-")]) == scn.n_vehicles
    for i in range(1, scn.n_vehicles + 1):
        service = services[f"vehicle-{i}"]
        v = _args(service)
        ip = service["networks"]["swarm"]["ipv4_address"]
        assert ipaddress.IPv4Address(ip) in subnet
        assert v.id == i and v.fleet == gcs.fleet and v.port_offset == gcs.port_offset
        assert v.host == ip and v.gcs_host == gcs_ip and v.api_host == gateway
        assert tuple(v.start) == scn.initial_enu_m[i - 1]
        vplan = PortPlan(v.port_offset, host=v.host, gcs_host=v.gcs_host, api_host=v.api_host)
        local = vplan.vehicle_api_local(i)[1]
        assert _published(service) == {(publish_ip, local, local, "udp")}
        assert vplan.vehicle_api_remote(i) == (gateway, 14540 + i)  # MAVSDK's udpin port
        assert vplan.zenoh_endpoint == f"tcp/{gcs_ip}:{plan.zenoh_port}"
        assert vplan.vehicle_gcs_remote(i) == (gcs_ip, plan.gcs_port)


def test_the_short_scenario_is_paper_dynamic_but_for_its_duration() -> None:
    short = tomllib.loads(SHORT.read_text())
    full = tomllib.loads(load_scenario("paper-dynamic").source.read_text())
    assert short.pop("duration_s") == 40.0 and full.pop("duration_s") == 100.0
    for key in ("name", "description"):
        short.pop(key), full.pop(key)
    assert short == full
    scn = load_scenario(str(SHORT))  # its meshes are the built-in ones, by name
    assert scn.duration_s == 40.0 and len(scn.obstacles) == 3


def test_the_dockerfile_installs_the_build_context_on_a_base_given_as_argument() -> None:
    text = (DOCKER / "Dockerfile").read_text()
    assert re.search(r"^ARG BASE=docker\.io/library/python:3\.11", text, re.M)
    assert re.findall(r"^FROM \$\{BASE\}", text, re.M) == ["FROM ${BASE}", "FROM ${BASE}"]
    # the whole context, not a list of package folders (the packages move)
    assert re.search(r"^COPY \. \./$", text, re.M)
    assert "pip install --no-cache-dir --no-build-isolation --no-deps ." in text
    assert 'ENTRYPOINT ["swarm-sitl"]' in text
    ignored = (ROOT / ".dockerignore").read_text().split()
    for entry in (".git", "runs", "docs", "tests", "**/__pycache__"):
        assert entry in ignored, entry
    for needed in ("pyproject.toml", "setup.py", "README.md"):
        assert needed not in ignored


# --- flown for real ---------------------------------------------------------------


def _engine() -> tuple[str | None, str]:
    """The engine fly.sh would use, or None and why not."""
    if os.environ.get("SWARM_SKIP_FLY"):
        return None, "SWARM_SKIP_FLY is set"
    engine = next((e for e in ("podman", "docker") if shutil.which(e)), None)
    if engine is None:
        return None, "no container engine (neither podman nor docker is installed)"
    probe = subprocess.run(
        ["bash", "-c", '. docker/engine.sh && swarm_engine "$1" && swarm_compose', "_", engine],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if probe.returncode != 0:
        return None, f"{engine} is here but cannot fly compose.yaml: {probe.stderr.strip()}"
    if engine == "podman" and os.geteuid() != 0:
        return None, "podman without root: docker/debian-base.sh needs root for debootstrap"
    if engine == "podman" and not shutil.which("debootstrap"):
        return None, "podman is here but debootstrap (for the base image) is not"
    return engine, ""


@pytest.mark.slow
def test_fly_sh_flies_the_compose_file_and_its_results_pass(tmp_path: Path) -> None:
    engine, why = _engine()
    if engine is None:
        pytest.skip(f"docker/fly.sh not run: {why}")
    cmd = ["bash", str(DOCKER / "fly.sh"), "--engine", engine, "--out", str(tmp_path)]
    if engine == "podman":  # no Docker Hub here: python:3.11-slim cannot be pulled
        cmd.append("--debian-base")
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1800)
    wall_s = time.monotonic() - t0
    print(proc.stdout, proc.stderr, f"fly.sh: {wall_s:.0f} s wall", sep="\n")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    figures = {
        f["flight"]: f
        for f in (
            json.loads(line.removeprefix("fly-figures: "))
            for line in proc.stdout.splitlines()
            if line.startswith("fly-figures: ")
        )
    }
    assert set(figures) == {"nominal", "kill"}
    assert figures["nominal"]["lost_vehicles"] == {}
    assert list(figures["kill"]["lost_vehicles"]) == ["2"]
    assert "gcs: vehicle 2 lost" in proc.stdout
    assert "fly: all flights passed" in proc.stdout
    for flight in ("nominal", "kill"):
        assert len(list((tmp_path / flight / "tlogs").glob("vehicle-*.tlog"))) == 4
        assert json.loads((tmp_path / flight / "metrics.json").read_text())["collisions"] == 0

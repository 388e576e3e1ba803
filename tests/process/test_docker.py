"""docker/: no Docker engine runs here, so the compose file is checked against
the code instead: every service's command is a valid `swarm-sitl` invocation,
its addresses agree across services, its published ports are the port plan's,
and the vehicles are the scenario's (ids and start positions)."""

from __future__ import annotations

import ipaddress
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from protocol.ports import PortPlan
from swarm_sitl.cli import build_parser
from world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker" / "compose.yaml"


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return yaml.safe_load(COMPOSE.read_text())


def _args(service: dict[str, Any]) -> Any:
    cmd = service["command"]
    assert isinstance(cmd, list) and all(isinstance(c, str) for c in cmd)
    try:
        return build_parser().parse_args(cmd)
    except SystemExit as exc:  # argparse refuses: not a valid invocation
        raise AssertionError(f"invalid swarm-sitl command {cmd}") from exc


def _published(service: dict[str, Any]) -> set[tuple[int, int, str]]:
    out = set()
    for spec in service.get("ports", []):
        m = re.fullmatch(r"(?:[\d.]+:)?(\d+):(\d+)/(udp|tcp)", spec)
        assert m, spec
        out.add((int(m.group(1)), int(m.group(2)), m.group(3)))
    return out


def test_every_service_runs_a_valid_swarm_sitl_command(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert set(services) == {"gcs", *(f"vehicle-{i}" for i in range(1, 5))}
    for name, service in services.items():
        args = _args(service)
        assert args.command == ("gcs" if name == "gcs" else "vehicle"), name
        assert service["image"] == services["gcs"]["image"]


def test_addresses_ports_and_vehicles_match_the_port_plan_and_scenario(
    compose: dict[str, Any],
) -> None:
    services = compose["services"]
    subnet = ipaddress.IPv4Network(compose["networks"]["swarm"]["ipam"]["config"][0]["subnet"])
    gateway = compose["networks"]["swarm"]["ipam"]["config"][0]["gateway"]
    gcs = _args(services["gcs"])
    gcs_ip = services["gcs"]["networks"]["swarm"]["ipv4_address"]
    scn = load_scenario(gcs.scenario)
    plan = PortPlan(gcs.port_offset)
    assert gcs.host == "0.0.0.0" and gcs.web_host == "0.0.0.0"  # reachable from outside
    web = gcs.web_port if gcs.web_port is not None else plan.web_port
    assert _published(services["gcs"]) == {(web, web, "tcp")}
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
        assert _published(service) == {(local, local, "udp")}
        assert vplan.vehicle_api_remote(i) == (gateway, 14540 + i)  # MAVSDK's udpin port
        assert vplan.zenoh_endpoint == f"tcp/{gcs_ip}:{plan.zenoh_port}"
        assert vplan.vehicle_gcs_remote(i) == (gcs_ip, plan.gcs_port)


def test_the_image_holds_every_package_and_runs_the_cli() -> None:
    text = (ROOT / "docker" / "Dockerfile").read_text()
    import tomllib

    find = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    packages = [p.rstrip("*") for p in find["find"]["include"]]
    for top in {p.split(".")[0] for p in packages}:
        assert re.search(rf"^COPY {top} ", text, re.M), top
    assert re.search(r"^COPY pyproject.toml setup.py ", text, re.M)  # the build hook
    assert 'ENTRYPOINT ["swarm-sitl"]' in text
    assert re.search(r"^FROM python:3\.11", text, re.M)

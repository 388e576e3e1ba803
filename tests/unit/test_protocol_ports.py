"""The PX4-style port plan: numbers, validation, and finding a free offset."""

from __future__ import annotations

import itertools

import pytest

from protocol.ports import (
    DEFAULT_OFFSET_CANDIDATES,
    MAX_VEHICLES,
    PX4_VEHICLES,
    PortPlan,
)


def test_stock_numbers_at_offset_zero() -> None:
    plan = PortPlan()
    assert plan.vehicle_api_remote(1) == ("127.0.0.1", 14541)
    assert plan.vehicle_api_local(1) == ("127.0.0.1", 14581)
    assert plan.vehicle_gcs_local(1) == ("127.0.0.1", 18571)
    assert plan.vehicle_gcs_remote(4) == ("127.0.0.1", 14550)
    assert plan.vehicle_api_remote(4) == ("127.0.0.1", 14544)
    assert plan.gcs_port == 14550
    assert plan.zenoh_endpoint == "tcp/127.0.0.1:7447"
    assert plan.web_port == 8080
    assert plan.mavsdk_url(1) == "udpin://0.0.0.0:14541"
    assert plan.mavproxy_master(2) == "udpout:127.0.0.1:18572"
    assert plan.mavproxy_fleet_master == "udpin:127.0.0.1:14550"


def test_offset_shifts_every_port_but_the_web_unless_asked() -> None:
    plan = PortPlan(offset=300, host="127.0.0.2")
    assert plan.vehicle_api_remote(2) == ("127.0.0.2", 14842)
    assert plan.vehicle_api_local(2) == ("127.0.0.2", 14882)
    assert plan.vehicle_gcs_local(2) == ("127.0.0.2", 18872)
    assert plan.gcs_port == 14850
    assert plan.zenoh_endpoint == "tcp/127.0.0.2:7747"
    assert plan.mavsdk_url(2) == "udpin://0.0.0.0:14842"
    assert plan.web_port == 8080
    assert PortPlan(offset=300, shift_web=True).web_port == 8380


def test_plan_is_frozen_and_validated() -> None:
    plan = PortPlan()
    with pytest.raises(AttributeError):
        plan.offset = 5  # type: ignore[misc]
    for kwargs in [{"offset": 1.5}, {"offset": True}, {"host": "localhost"}, {"host": "::1"}]:
        with pytest.raises(ValueError):
            PortPlan(**kwargs)  # type: ignore[arg-type]
    for bad in (0, -1, True):
        with pytest.raises(ValueError):
            plan.vehicle_api_remote(bad)


def test_check_holds_a_fleet_of_every_mavlink_system_id() -> None:
    assert MAX_VEHICLES == 244
    for n in (1, 9, 10, 32, MAX_VEHICLES):
        PortPlan().check(n)
        PortPlan(offset=6900).check(n)
    # vehicles 1..9 keep PX4's numbers; from 10 on the API links move away from 14550
    assert PortPlan().vehicle_api_remote(9)[1] == 14549
    assert PortPlan().vehicle_api_remote(10)[1] == 20010
    assert PortPlan().vehicle_api_local(10)[1] == 21010
    assert PortPlan().vehicle_gcs_local(10)[1] == 18580


def test_check_keeps_ports_in_range() -> None:
    PortPlan(offset=-6423).check(4)  # zenoh lands on 1024
    with pytest.raises(ValueError, match="zenoh port 1023"):
        PortPlan(offset=-6424).check(4)
    PortPlan(offset=65535 - 18579).check(9)
    with pytest.raises(ValueError, match="65536"):
        PortPlan(offset=65536 - 18579).check(9)
    with pytest.raises(ValueError, match="n_vehicles"):
        PortPlan().check(0)


def test_check_finds_the_web_port_colliding_with_zenoh() -> None:
    with pytest.raises(ValueError, match=r"web and zenoh|zenoh and web"):
        PortPlan(offset=8080 - 7447).check(1)
    PortPlan(offset=8080 - 7447, shift_web=True).check(1)


def test_candidate_offsets_never_share_a_port() -> None:
    ports = {}
    for offset in DEFAULT_OFFSET_CANDIDATES:
        plan = PortPlan(offset, shift_web=True)
        plan.check(PX4_VEHICLES)
        used = {u.port for u in plan.port_uses(PX4_VEHICLES)}
        assert max(used) < 32768  # below Linux's ephemeral range
        ports[offset] = used
    for a, b in itertools.combinations(ports, 2):
        assert not ports[a] & ports[b], (a, b)
    assert 0 not in DEFAULT_OFFSET_CANDIDATES








def test_a_vehicle_on_another_host_points_at_the_ground_station() -> None:
    """Across machines a vehicle binds its own address and sends its ground-station
    link and zenoh connection to the station's; the station listens on its own."""
    vehicle = PortPlan(0, host="10.77.1.2", gcs_host="10.77.1.1")
    assert vehicle.vehicle_gcs_remote(1) == ("10.77.1.1", 14550)
    assert vehicle.zenoh_endpoint == "tcp/10.77.1.1:7447"
    assert vehicle.vehicle_gcs_local(1) == ("10.77.1.2", 18571)
    assert vehicle.vehicle_api_remote(1) == ("10.77.1.2", 14541)
    station = PortPlan(0, host="0.0.0.0")
    assert station.zenoh_listen_endpoint == "tcp/0.0.0.0:7447"
    assert PortPlan(5).zenoh_endpoint == PortPlan(5).zenoh_listen_endpoint == "tcp/127.0.0.1:7452"
    with pytest.raises(ValueError, match="gcs host"):
        PortPlan(0, gcs_host="station.local")
    in_docker = PortPlan(0, host="172.28.0.11", gcs_host="172.28.0.10", api_host="172.28.0.1")
    assert in_docker.vehicle_api_remote(1) == ("172.28.0.1", 14541)  # the client's machine
    assert in_docker.vehicle_api_local(1) == ("172.28.0.11", 14581)

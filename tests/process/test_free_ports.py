"""The PX4-style port plan: numbers, validation, and finding a free offset."""

from __future__ import annotations

import os
import random
import socket

import pytest

from protocol import ports
from protocol.ports import (
    DEFAULT_OFFSET_CANDIDATES,
    MAX_VEHICLES,
    PortPlan,
    free_port_offset,
)


def test_free_port_offset_binds_and_skips_busy_plans() -> None:
    rng = random.Random(1)
    offset = free_port_offset(4, rng=rng)
    assert offset in DEFAULT_OFFSET_CANDIDATES
    # two plans free right now (parallel workers take random candidates, so a
    # fixed pair may be in use by another test)
    a = free_port_offset(3, rng=rng)
    b = free_port_offset(3, candidates=[c for c in DEFAULT_OFFSET_CANDIDATES if c != a], rng=rng)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        try:
            busy.bind(PortPlan(a).vehicle_gcs_local(3))
        except OSError:
            pytest.skip("the port this test occupies is taken already")
        assert free_port_offset(3, candidates=[a, b], rng=rng) in (b,)
        assert free_port_offset(2, candidates=[a], rng=rng) == a  # vehicle 3 not in the plan
        with pytest.raises(RuntimeError, match="no free port offset"):
            free_port_offset(3, candidates=[a], rng=rng)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", PortPlan(a).zenoh_port))
        busy.listen()
        with pytest.raises(RuntimeError):
            free_port_offset(1, candidates=[a], rng=rng)


def test_free_port_offset_draws_from_this_process_share_of_offsets() -> None:
    """conftest gives each parallel worker its own share (ports.offset_candidates)."""
    share = ports.offset_candidates
    if os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") not in ("", "1"):
        assert 0 < len(share) < len(DEFAULT_OFFSET_CANDIDATES)
    picked = {free_port_offset(2, rng=random.Random(seed)) for seed in range(8)}
    assert picked <= set(share)


def test_free_port_offset_refuses_a_fleet_the_plan_cannot_hold() -> None:
    with pytest.raises(ValueError):
        free_port_offset(MAX_VEHICLES + 1)
    assert free_port_offset(32) in DEFAULT_OFFSET_CANDIDATES



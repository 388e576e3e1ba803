"""Generated worlds shared by both test tiers: a small, short distribution of the
sweep's kinds (tests/unit/test_worlds.py draws and loads them,
tests/process/test_safety_flights.py flies them)."""

from __future__ import annotations

from pathlib import Path

from swarm_sitl.sweep import write_world
from world.generate import Distribution, GeneratedWorld
from world.scenario import Scenario, load_scenario

SMALL = Distribution(
    vehicles=(2, 4),
    obstacles=(1, 2),
    leader_speed_mps=(0.6, 0.7),
    lead_in_s=2.0,
    settle_s=3.0,
    obstacle_window_s=19.0,
)
"""Worlds of the sweep's kinds, small and short enough for the unit tier."""


def load_world(world: GeneratedWorld, folder: Path) -> Scenario:
    """The world written to `folder` (TOML and meshes) and loaded as a user's file."""
    return load_scenario(str(write_world(world, folder)))

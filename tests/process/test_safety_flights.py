"""The safety filter over whole flights (in process, no socket, but tens of
seconds of simulated flight each: the slow tier): no generated world that
starts safe sees a contact or a zone entry, and a line flown into a U-cup is
trapped, gets out and rejoins. The cheaper checks of the generator, the paths
and the traps are tests/unit/test_worlds.py."""

from __future__ import annotations

from pathlib import Path

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, given, settings
from world_cases import SMALL, load_world

from results.metrics import compute_metrics
from results.writer import metric_params
from swarm_sitl.swarm import simulate
from world import shapes
from world.generate import generate_world
from world.scenario import load_scenario


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.integers(0, 10_000))
def test_with_the_filter_no_generated_world_sees_a_collision_or_a_zone_entry(tmp_path, seed):
    """The safety claim on worlds that start safe (world.generate): zero contacts
    and zero prohibited-zone entries, whatever the world."""
    scn = load_world(generate_world(seed, 0, SMALL), tmp_path / str(seed))
    traj = simulate(scn, "proposed", safety=True).trajectory(scn)
    m = compute_metrics(traj, metric_params(scn))
    assert m.collisions == 0
    assert m.safety_violations == 0, m


CUP_WORLD = """
name = "line4-ucup"
duration_s = 60.0
[leader]
start_enu_m = [0.0, 0.0, 2.0]
velocity_enu_mps = [0.6, 0.0, 0.0]
[[vehicles]]
initial_enu_m = [-1.0, 1.5, 0.0]
[[vehicles]]
initial_enu_m = [-1.0, 0.5, 0.0]
[[vehicles]]
initial_enu_m = [-1.0, -0.5, 0.0]
[[vehicles]]
initial_enu_m = [-1.0, -1.5, 0.0]
[[formation]]
start_s = 0.0
offsets_enu_m = [[0.0, 1.5, 0.0], [0.0, 0.5, 0.0], [0.0, -0.5, 0.0], [0.0, -1.5, 0.0]]
[topology]
leader_weights = [0.0, 1.0, 1.0, 0.0]
adjacency = [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
[gains]
beta = 3.0
obstacle_zone_m = [0.25, 1.4]
[[obstacles]]
name = "ucup"
mesh = "cup.stl"
position_enu_m = [12.0, 0.0, 0.0]
"""


@pytest.fixture
def cup_world(tmp_path: Path):
    import trimesh

    v, f = shapes.u_cup(4.0, 6.0, 0.3, 3.5)  # wider than the line, opening toward it
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "cup.stl")
    path = tmp_path / "line4-ucup.toml"
    path.write_text(CUP_WORLD)
    return load_scenario(str(path))


def test_a_formation_flown_into_a_u_cup_is_trapped_gets_out_and_rejoins(cup_world):
    scn = cup_world
    off = simulate(scn, "proposed", safety=False, duration_s=30.0).trajectory(scn)
    assert compute_metrics(off, metric_params(scn)).collisions > 0  # the paper's law: through
    traj = simulate(scn, "proposed", safety=True).trajectory(scn)
    m = compute_metrics(traj, metric_params(scn))
    assert m.collisions == 0 and m.safety_violations == 0
    assert m.stuck_s > 0.0, "the trap was not detected"
    assert not m.stuck_at_end and m.completed, m
    assert traj.trapped is not None and traj.trapped.any(axis=0).sum() >= 2  # several took the way out

"""The safety filter and the trap escape in real vehicle processes: a lockstep
launch of a formation flown into a U-shaped cup equals the in-process run (the
filter, the probes, the trap monitor and the escape path are the same code in
both clocks), and the ground station's telemetry shows the trap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from sitl import run_launch

from protocol.ports import free_port_offset
from swarm_sitl.swarm import simulate
from world import shapes
from world.scenario import load_scenario

CUP = """
name = "cup-lockstep"
duration_s = 24.0
[leader]
start_enu_m = [0.0, 0.0, 2.0]
velocity_enu_mps = [0.8, 0.0, 0.0]
[[vehicles]]
initial_enu_m = [-1.0, 0.6, 0.0]
[[vehicles]]
initial_enu_m = [-1.0, -0.6, 0.0]
[[formation]]
start_s = 0.0
offsets_enu_m = [[0.0, 0.6, 0.0], [0.0, -0.6, 0.0]]
[topology]
leader_weights = [1.0, 1.0]
adjacency = [[0.0, 1.0], [1.0, 0.0]]
[gains]
beta = 3.0
obstacle_zone_m = [0.25, 1.4]
[[obstacles]]
name = "cup"
mesh = "cup.stl"
position_enu_m = [9.0, 0.0, 0.0]
"""


@pytest.mark.slow
def test_lockstep_launch_equals_the_in_process_run_with_the_filter_and_a_trap(tmp_path: Path):
    v, f = shapes.u_cup(3.0, 4.0, 0.3, 3.5)
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "cup.stl")
    path = tmp_path / "cup.toml"
    path.write_text(CUP)
    scn = load_scenario(str(path))
    ref = simulate(scn, "proposed").trajectory(scn)
    assert ref.trapped is not None and ref.trapped.any()  # a trap was flown out of
    out = tmp_path / "launch"
    offset = free_port_offset(2)
    run_launch(path, out, "--clock", "lockstep", "--port-offset", str(offset), "--no-web",
               timeout_s=600)
    multi = np.load(out / "trajectory.npz")
    assert np.array_equal(np.round(multi["t"] * 1000), np.round(ref.t * 1000))
    assert np.abs(multi["pos_enu_m"] - ref.pos_enu_m).max() < 1e-4
    # the flags came over MAVLink (FORM_AVD) sample for sample
    assert np.array_equal(multi["trapped"], ref.trapped)
    assert np.array_equal(multi["safety_active"], ref.safety_active)

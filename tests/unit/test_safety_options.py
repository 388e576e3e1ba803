"""The safety filter's switches and definitions: the scenario's [safety] table,
`--safety on|off`, the paper's law untouched when off, and the metrics that say
a world was completed or a vehicle stuck."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from results.metrics import COMPLETION_WINDOW_S, compute_metrics
from swarm_sitl.cli import EXIT_BAD_INPUT, build_parser, main
from swarm_sitl.swarm import SwarmSim
from vehicle_sim.formation.trap import NOT_TRAPPED
from vehicle_sim.onboard import onboard_config
from world.scenario import SCENARIO_DIR, ScenarioError, load_scenario, load_scenario_text


def _with(table: str, tmp_path: Path) -> Path:
    text = (SCENARIO_DIR / "paper-static.toml").read_text()
    text = text.replace('mesh = "', f'mesh = "{SCENARIO_DIR.parent / "meshes"}/')
    path = tmp_path / "s.toml"
    path.write_text(text + "\n" + table)
    return path


def test_safety_table_tunes_the_filter_and_refuses_the_switch(tmp_path: Path) -> None:
    scn = load_scenario(str(_with("[safety]\nbrake_mps2 = 2.0\nobstacle_margin_m = 0.15\n", tmp_path)))
    assert scn.safety.brake_mps2 == 2.0 and scn.safety.obstacle_margin_m == 0.15
    cfg = onboard_config(scn, "proposed", safety=False)
    assert not cfg.safety.enabled and cfg.safety.brake_mps2 == 2.0
    for bad, field in (
        ("[safety]\nenabled = false\n", "safety"),  # the table holds numbers: --safety switches
        ("[safety]\nenabled = 1.0\n", "safety.enabled"),
        ("[safety]\nbrake = 2.0\n", "safety.brake"),
        ("[safety]\nbrake_mps2 = -1.0\n", "safety.brake_mps2"),
    ):
        with pytest.raises(ScenarioError) as info:
            load_scenario(str(_with(bad, tmp_path)))
        assert info.value.field.startswith(field), info.value


def test_safety_off_flies_the_paper_law_exactly() -> None:
    """Off, the agent integrates the law's own acceleration: the filter's code
    path never runs, the trap monitor never moves. On, the flight is the same
    to the bit for as long as the filter reports that it left every command
    alone (its correction, ramped at the jerk limit, is then zero)."""
    scn = load_scenario_text(
        (SCENARIO_DIR / "paper-dynamic.toml").read_text(), SCENARIO_DIR / "x.toml",
        with_obstacles=False,
    )
    off = SwarmSim(scn, "proposed", safety=False)
    on = SwarmSim(scn, "proposed", safety=True)
    untouched = 0
    for _ in range(300):
        off.step()
        on.step()
        for info in off.infos:
            assert not (info.safety_active or info.trapped or info.infeasible)
        if any(info.safety_active for info in on.infos):
            break
        untouched += 1
        for a, b in zip(off.states, on.states, strict=True):
            assert a.agent == b.agent and a.vehicle.body.pos_enu_m == b.vehicle.body.pos_enu_m
            assert a.trap == NOT_TRAPPED and not b.trap.trapped  # off: no monitor at all
            assert b.correction_enu_mps2 == (0.0, 0.0, 0.0)
    # the take-off's first ticks are the law's alone (then the pair barriers of
    # the 1 m start grid ask, with their 0.34 s hold: barriers.hold_time_s)
    assert untouched >= 5


def _traj(err_last: float, trapped_last: bool, n: int = 3, samples: int = 600) -> dict:
    t = np.arange(samples) * 0.02
    slot = np.zeros((samples, n, 3))
    pos = slot.copy()
    pos[:, :, 0] = 0.05
    pos[-1, 0, 0] = err_last
    trapped = np.zeros((samples, n), dtype=bool)
    trapped[100:200, 1] = True
    trapped[-1, 2] = trapped_last
    return {
        "t": t, "pos_enu_m": pos, "vel_enu_mps": np.zeros_like(pos), "slot_enu_m": slot,
        "leader_pos_enu_m": np.zeros((samples, 3)),
        "avoiding": np.zeros((samples, n), dtype=bool), "trapped": trapped,
        "agent_pos_enu_m": pos.copy(),
    }


def test_completed_means_assembled_late_and_nobody_stuck() -> None:
    m = compute_metrics(_traj(0.05, False))
    assert m.completed and not m.stuck_at_end
    assert m.stuck_s == pytest.approx(100 * 0.02)
    # assembled earlier in the last window, off at the very end: still completed
    assert compute_metrics(_traj(3.0, False)).completed
    stuck = compute_metrics(_traj(0.05, True))
    assert stuck.stuck_at_end and not stuck.completed
    never = _traj(0.05, False)
    late = never["t"] >= never["t"][-1] - COMPLETION_WINDOW_S
    never["pos_enu_m"][late, 0, 0] = 0.5  # vehicle 1 never back in the last window
    assert not compute_metrics(never).completed


def test_without_the_filter_flags_the_safety_metrics_are_zero() -> None:
    tr = _traj(0.05, False)
    del tr["trapped"]
    m = compute_metrics(tr)
    assert m.stuck_s == 0.0 and m.filter_active_s == 0.0 and not m.stuck_at_end


@pytest.mark.parametrize("cmd", ["run", "compare", "gcs", "launch", "sweep"])
def test_every_flight_command_takes_safety_on_or_off(cmd: str) -> None:
    extra = [] if cmd == "sweep" else ["paper-static"]
    p = build_parser()
    assert p.parse_args([cmd, *extra]).safety is True  # default on
    assert p.parse_args([cmd, *extra, "--safety", "off"]).safety is False
    with pytest.raises(SystemExit) as info:
        p.parse_args([cmd, *extra, "--safety", "maybe"])
    assert info.value.code == EXIT_BAD_INPUT


def test_vehicle_safety_defaults_to_what_the_ground_station_says() -> None:
    p = build_parser()
    assert p.parse_args(["vehicle", "--id", "1"]).safety is None
    assert p.parse_args(["vehicle", "--id", "1", "--safety", "off"]).safety is False


def test_sweep_refuses_bad_counts_and_scheduler_addresses(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["sweep", "--worlds", "0"])
    assert info.value.code == EXIT_BAD_INPUT
    assert main(["sweep", "--worlds", "1", "--scheduler", "localhost:8786"]) == EXIT_BAD_INPUT
    assert "--scheduler must be an address" in capsys.readouterr().err

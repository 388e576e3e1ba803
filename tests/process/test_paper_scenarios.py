"""The paper's two scenarios with both methods, through the real CLI (`compare`).

One `swarm-sitl compare` per scenario runs both methods in one process and
writes metrics.json, trajectory.npz, plots and report.md per method plus the
comparison table. The acceptance points of the flight-core issue are checked
on those files; the metrics are recomputed by an independent implementation.
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from metrics_reference import reference_metrics

from swarm_sitl.swarm import simulate
from world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("paper-static", "paper-dynamic")
METHODS = ("proposed", "apf")
TABLE = ("avoidance_time_s", "max_avoidance_speed_mps", "max_tracking_error_m")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("paper")

    def compare(name: str) -> tuple[str, subprocess.CompletedProcess[str]]:
        cmd = [sys.executable, "-m", "swarm_sitl.cli", "compare", name, "--out", str(base / name)]
        return name, subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)

    with ThreadPoolExecutor(2) as ex:
        done = list(ex.map(compare, SCENARIOS))
    for name, proc in done:
        assert proc.returncode == 0, f"compare {name} failed:\n{proc.stderr[-3000:]}"
        assert "avoidance" in proc.stdout  # the table is printed
    return {name: base / name for name in SCENARIOS}


def _metrics(runs, scenario, method) -> dict:
    return json.loads((runs[scenario] / method / "metrics.json").read_text())


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("method", METHODS)
def test_no_vehicle_touches_an_obstacle(runs, scenario, method):
    m = _metrics(runs, scenario, method)
    assert m["collisions"] == 0
    assert m["min_obstacle_clearance_m"] > load_scenario(scenario).vehicle.airframe.body_radius_m
    assert m["obstacles_interacted"], "no obstacle came within the avoidance zone"


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_proposed_keeps_every_pair_above_0_7_m(runs, scenario):
    m = _metrics(runs, scenario, "proposed")
    assert m["min_separation_m"] > 0.7
    assert m["safety_violations"] == 0
    assert m["separation_below_safety_s"] == 0.0


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_obstacle_meets_the_proposed_formation(runs, scenario):
    m = _metrics(runs, scenario, "proposed")
    names = [o.name for o in load_scenario(scenario).obstacles]
    assert sorted(m["obstacles_interacted"]) == sorted(names)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_proposed_beats_apf_on_all_three_table_metrics(runs, scenario):
    p, a = _metrics(runs, scenario, "proposed"), _metrics(runs, scenario, "apf")
    for key in TABLE:
        assert p[key] < a[key], f"{scenario} {key}: proposed {p[key]:.3f} vs APF {a[key]:.3f}"


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("method", METHODS)
def test_figures_within_a_factor_of_2_of_the_paper(runs, scenario, method):
    m = _metrics(runs, scenario, method)
    paper = load_scenario(scenario).paper_results[method]
    for key in TABLE:
        ratio = m[key] / paper[key]
        assert 0.5 <= ratio <= 2.0, (
            f"{scenario} {method} {key}: ours {m[key]:.2f}, paper {paper[key]}"
        )


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_formation_assembles_within_0_1_m_before_the_first_encounter(runs, scenario):
    npz = np.load(runs[scenario] / "proposed" / "trajectory.npz")
    t = npz["t"]
    err = np.linalg.norm(npz["pos_enu_m"] - npz["slot_enu_m"], axis=2)
    first_encounter = t[np.argmax(npz["avoiding"].any(axis=1))]
    assembled = (err <= 0.1).all(axis=1) & (t < first_encounter)
    assert assembled.any(), f"not within 0.1 m of the slots before t = {first_encounter:.1f} s"
    assert npz["pos_enu_m"][0, :, 2].max() == 0.0  # they started on the ground


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_formation_switch_settles_within_10_s_without_overshoot(runs, scenario):
    npz = np.load(runs[scenario] / "proposed" / "trajectory.npz")
    t, pos, slot = npz["t"], npz["pos_enu_m"], npz["slot_enu_m"]
    scn = load_scenario(scenario)
    (t_switch,) = scn.schedule.switch_times_s()
    old = np.asarray(scn.schedule.phases[0].offsets_enu_m)
    new = np.asarray(scn.schedule.phases[1].offsets_enu_m)
    window = (t >= t_switch) & (t <= t_switch + 10.0)
    err = np.linalg.norm(pos - slot, axis=2)
    assert not npz["avoiding"][window].any(), "an obstacle interferes with the switch window"
    settled = (err[window] <= 0.1).all(axis=1)
    assert settled.any(), "not back within 0.1 m of the new slots within 10 s"
    k = np.argmax(settled)
    assert (err[window][k:] <= 0.1).all(), "left the new slots again before the window ended"
    for i in range(pos.shape[1]):
        step = new[i] - old[i]
        u = step / np.linalg.norm(step)
        beyond = ((pos[window, i] - slot[window, i]) @ u).max()
        assert beyond <= 0.2, f"vehicle {i + 1} overshoots its new slot by {beyond:.3f} m"


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("method", METHODS)
def test_metrics_json_agrees_with_an_independent_recomputation(runs, scenario, method):
    m = _metrics(runs, scenario, method)
    npz = np.load(runs[scenario] / method / "trajectory.npz")
    scn = load_scenario(scenario)
    ref = reference_metrics(
        npz,
        scn.vehicle.airframe.body_radius_m,
        scn.formation.vehicle_zone.prohibited_m,
        scn.formation.obstacle_zone.prohibited_m,
        scn.tracking_start_s,
    )
    for key, value in ref.items():
        assert m[key] == pytest.approx(value, rel=1e-9, abs=1e-9), key


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_trajectory_file_holds_the_documented_arrays_at_50_hz(runs, scenario):
    npz = np.load(runs[scenario] / "proposed" / "trajectory.npz")
    t = npz["t"]
    n, m = 4, len(load_scenario(scenario).obstacles)
    assert np.allclose(np.diff(t), 0.02) and t[0] == 0.0 and t[-1] == pytest.approx(100.0)
    shapes = {
        "pos_enu_m": (len(t), n, 3),
        "vel_enu_mps": (len(t), n, 3),
        "slot_enu_m": (len(t), n, 3),
        "leader_pos_enu_m": (len(t), 3),
        "avoiding": (len(t), n),
        "obstacle_pos_enu_m": (len(t), m, 3),
        "obstacle_yaw_rad": (len(t), m),
        "dist_true_mps2": (len(t), n, 3),
        "dist_hat_mps2": (len(t), n, 3),
    }
    for key, shape in shapes.items():
        assert npz[key].shape == shape, key
        assert np.isfinite(npz[key]).all() if npz[key].dtype != bool else True
    assert npz["leader_pos_enu_m"][-1] == pytest.approx((60.0, np.sin(10.0), 2.0))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_plots_report_and_comparison_are_written(runs, scenario):
    for method in METHODS:
        d = runs[scenario] / method
        for png in ("top_view", "view_3d", "speed", "tracking_error", "separation", "disturbance"):
            data = (d / f"{png}.png").read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
        report = (d / "report.md").read_text()
        assert "max_tracking_error_m" in report and "![" in report
    table = (runs[scenario] / "comparison.md").read_text()
    paper = load_scenario(scenario).paper_results
    for method in METHODS:
        assert f"{paper[method]['avoidance_time_s']}" in table


def test_runs_are_deterministic():
    scn = load_scenario("paper-dynamic")
    a = simulate(scn, "proposed", duration_s=20.0).trajectory(scn).arrays()
    b = simulate(scn, "proposed", duration_s=20.0).trajectory(scn).arrays()
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def test_a_scenario_without_obstacles_runs_and_records(tmp_path):
    from world.fleets import fleet_scenario_text
    from world.scenario import load_scenario_text

    scn = load_scenario_text(fleet_scenario_text(6, 3.0), tmp_path / "fleet.toml")
    traj = simulate(scn, "proposed").trajectory(scn).arrays()
    assert traj["pos_enu_m"].shape == (151, 6, 3)
    assert traj["obstacle_pos_enu_m"].shape == (151, 0, 3)


def test_the_readme_results_table_is_a_fresh_run(runs):
    """README.md's results table is `swarm-sitl compare`'s comparison.md rows,
    verbatim (regenerate: run `swarm-sitl compare paper-static` and
    `swarm-sitl compare paper-dynamic` and paste the rows)."""
    readme = (ROOT / "README.md").read_text()
    for scenario in SCENARIOS:
        table = (runs[scenario] / "comparison.md").read_text()
        rows = [line for line in table.splitlines() if line.startswith(f"| {scenario} ")]
        assert len(rows) == len(METHODS) + 1  # and the paper's law with the safety filter
        for row in rows:
            assert row in readme, f"README.md lacks the fresh row:\n{row}"


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_the_safety_filter_costs_at_most_10_percent_and_touches_nothing(runs, scenario):
    """compare's middle row: the paper's law with the safety filter, against the
    paper's law (issue 16's target: at most 10 % on avoidance time and tracking
    error, no contact, no zone entered)."""
    plain = _metrics(runs, scenario, "proposed")
    filtered = json.loads((runs[scenario] / "proposed-filter" / "metrics.json").read_text())
    assert filtered["safety"] is True and plain["safety"] is False
    for key in ("avoidance_time_s", "max_tracking_error_m"):
        assert filtered[key] <= 1.10 * plain[key], key
    assert filtered["collisions"] == 0 and filtered["safety_violations"] == 0
    assert filtered["completed"] and not filtered["stuck_at_end"]

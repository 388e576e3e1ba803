"""The typed Trajectory (results.trajectory): one definition built by the
in-process runner and the ground station's recorder alike, saved and loaded
as trajectory.npz, older files included, and a clear error for a file that is
not one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.recorder import TelemetryRecorder
from protocol.mavlink import mavlink2 as m
from results.metrics import Metrics, compute_metrics
from results.trajectory import Trajectory, TrajectoryError
from swarm_sitl.swarm import simulate
from world.scenario import load_scenario


@pytest.fixture(scope="module")
def short_run() -> tuple[object, Trajectory]:
    scn = load_scenario("paper-dynamic")
    return scn, simulate(scn, "proposed", duration_s=1.0).trajectory(scn)


def test_a_saved_trajectory_loads_equal(tmp_path: Path, short_run: tuple) -> None:
    _, traj = short_run
    traj.save(tmp_path / "trajectory.npz")
    back = Trajectory.load(tmp_path / "trajectory.npz")
    a, b = traj.arrays(), back.arrays()
    assert sorted(a) == sorted(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert back.obstacle_names == traj.obstacle_names and back.n_vehicles == 4


def test_an_older_file_without_the_optional_arrays_loads(tmp_path: Path, short_run: tuple) -> None:
    _, traj = short_run
    arrays = traj.arrays()
    for key in ("rotor_radps", "agent_pos_enu_m", "q_wxyz", "prohibited_vehicle", "dist_hat_mps2"):
        del arrays[key]
    np.savez(tmp_path / "old.npz", **arrays)
    back = Trajectory.load(tmp_path / "old.npz")
    assert back.rotor_radps is None and back.agent_pos_enu_m is None
    assert np.isnan(back.q_wxyz).all() and not back.prohibited_vehicle.any()
    assert isinstance(compute_metrics(back), Metrics)


@pytest.mark.parametrize(
    ("drop", "message"),
    [("pos_enu_m", "missing arrays pos_enu_m"), ("obstacle_1_faces", "has no obstacle_1_vertices_m")],
)
def test_a_file_missing_what_a_trajectory_needs_says_which(
    tmp_path: Path, short_run: tuple, drop: str, message: str
) -> None:
    _, traj = short_run
    arrays = traj.arrays()
    del arrays[drop]
    path = tmp_path / "broken.npz"
    np.savez(path, **arrays)
    with pytest.raises(TrajectoryError, match=message) as exc:
        Trajectory.load(path)
    assert str(path) in str(exc.value)


def test_not_a_trajectory_file_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "trajectory.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(TrajectoryError, match=r"not a readable trajectory\.npz"):
        Trajectory.load(path)


def test_the_recorder_and_the_runner_build_the_same_world(short_run: tuple) -> None:
    """The recorder's trajectory of the in-process run's own samples has the
    in-process world: slots, leader, obstacle poses, true disturbance."""
    scn, traj = short_run
    rec = TelemetryRecorder(scn.n_vehicles)
    for k, t in enumerate(traj.t):
        for i in range(scn.n_vehicles):
            x, y, z = traj.pos_enu_m[k, i]
            vx, vy, vz = traj.vel_enu_mps[k, i]
            rec.add(i + 1, m.MAVLink_local_position_ned_message(round(t * 1000), y, x, -z, vy, vx, -vz))
    back = rec.trajectory(scn)
    assert len(back.t) == len(traj.t)
    for key in ("slot_enu_m", "leader_pos_enu_m", "obstacle_pos_enu_m", "dist_true_mps2"):
        np.testing.assert_allclose(getattr(back, key), getattr(traj, key), atol=1e-12, err_msg=key)
    np.testing.assert_allclose(back.pos_enu_m, traj.pos_enu_m, atol=1e-5)  # float32 on MAVLink


def test_metrics_are_typed_and_keep_their_names(short_run: tuple) -> None:
    _, traj = short_run
    metrics = compute_metrics(traj)
    d = metrics.as_dict()
    assert d["sim_time_s"] == pytest.approx(1.0)
    assert isinstance(d["obstacles_interacted"], list)
    measured = [f for f in Metrics.__dataclass_fields__ if getattr(metrics, f) is not None]
    assert list(d) == measured and "sim_time_s" in measured


def test_a_figure_the_run_cannot_measure_is_left_out_not_null(
    tmp_path: Path, short_run: tuple
) -> None:
    """A ground station's run has no reference agents in its telemetry: the
    tracker error is not measured, so metrics.json must not carry a null for it
    (a null there reads as a run spoiled by bad input, issue 14)."""
    _, traj = short_run
    arrays = traj.arrays()
    del arrays["agent_pos_enu_m"]
    np.savez(tmp_path / "gcs.npz", **arrays)
    d = compute_metrics(Trajectory.load(tmp_path / "gcs.npz")).as_dict()
    assert "max_tracker_error_m" not in d
    assert all(v is not None for v in d.values())


def test_a_flight_makes_no_reference_cycle_and_restores_the_collector() -> None:
    # simulate turns the cyclic collector off while it flies (swarm._no_cycle_collection):
    # right only while a flight leaves nothing that only the collector could free
    import gc

    scn = load_scenario("paper-dynamic")
    gc.collect()
    gc.disable()
    try:
        rec = simulate(scn, "proposed", duration_s=1.0)
        assert len(rec.t) == 51
        assert gc.collect() == 0
    finally:
        gc.enable()
    simulate(scn, "apf", duration_s=0.2)
    assert gc.isenabled()
    gc.disable()
    simulate(scn, "proposed", duration_s=0.2)
    assert not gc.isenabled()  # a caller's choice is left as it was
    gc.enable()

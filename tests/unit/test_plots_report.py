"""Tests for results.plots (PNG output of one run) and results.report (Markdown).

The trajectory is synthetic, built here: vehicles follow the paper's leader
P0(t) = [0.6 t, sin(0.1 t), 2] m with a square of offsets, past a static box and a
moving tetrahedron.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread
from rich.console import Console

from results.plots import PLOT_FILE_NAMES, write_plots
from results.report import format_comparison_table, print_comparison_rich, write_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RATE_HZ = 50.0

BOX_VERTICES_M = np.array(
    [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0.0, 3.0)], dtype=float
)
# Two triangles per box side; vertex index = 4 x_bit + 2 y_bit + z_bit.
BOX_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x = -0.5, x = +0.5
        [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y = -0.5, y = +0.5
        [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # z = 0, z = 3
    ]
)  # fmt: skip
TETRA_VERTICES_M = np.array([[0.6, 0.0, 0.0], [-0.3, 0.5, 0.0], [-0.3, -0.5, 0.0], [0.0, 0.0, 3.0]])
TETRA_FACES = np.array([[0, 1, 2], [0, 1, 3], [1, 2, 3], [2, 0, 3]])


def make_trajectory(n_samples: int = 500, n_vehicles: int = 3, n_obstacles: int = 2) -> dict:
    """A plausible run: leader, offsets, a detour near obstacles, noisy estimates."""
    rng = np.random.default_rng(0)
    t = np.arange(n_samples) / RATE_HZ
    leader = np.stack([0.6 * t, np.sin(0.1 * t), np.full_like(t, 2.0)], axis=1)
    angles = np.linspace(0.0, 2.0 * np.pi, n_vehicles, endpoint=False) + np.pi / 4
    offsets = 1.2 * np.stack([np.cos(angles), np.sin(angles), np.zeros(n_vehicles)], axis=1)
    if n_vehicles == 1:
        offsets[:] = 0.0
    slot = leader[:, None, :] + offsets[None, :, :]
    t_mid = t[-1] / 2
    bump = 0.8 * np.exp(-(((t - t_mid) / (0.1 * t[-1] + 1e-9)) ** 2))
    pos = slot.copy()
    pos[:, :, 1] += bump[:, None] * np.sign(offsets[:, 1] + 1e-3)[None, :]
    pos += 0.05 * np.sin(0.7 * t[:, None, None] + np.arange(n_vehicles)[None, :, None])
    vel = np.gradient(pos, t, axis=0)
    avoiding = np.repeat((bump > 0.2)[:, None], n_vehicles, axis=1)
    dist_true = np.zeros((n_samples, n_vehicles, 3))
    dist_true[:, :, 0] = 0.3 * np.sin(0.5 * t)[:, None]
    dist_true[:, :, 1] = 0.2 * np.cos(0.3 * t)[:, None]
    dist_true[:, :, 2] = 0.1
    lag_samples = 25  # the estimate trails the truth by 0.5 s, plus sensor-like noise
    dist_hat = np.roll(dist_true, lag_samples, axis=0)
    dist_hat[:lag_samples] = 0.0
    dist_hat += 0.01 * rng.standard_normal(dist_true.shape)

    traj: dict[str, np.ndarray] = {
        "t": t,
        "pos_enu_m": pos,
        "vel_enu_mps": vel,
        "slot_enu_m": slot,
        "leader_pos_enu_m": leader,
        "avoiding": avoiding,
        "dist_true_mps2": dist_true,
        "dist_hat_mps2": dist_hat,
        "vehicle_ids": np.arange(1, n_vehicles + 1),
        "formation_switch_times_s": np.array([0.6 * t[-1]]),
        "safety_distance_m": np.array(0.7),
    }
    meshes = [(BOX_VERTICES_M, BOX_FACES), (TETRA_VERTICES_M, TETRA_FACES)]
    obs_pos = np.zeros((n_samples, n_obstacles, 3))
    obs_yaw = np.zeros((n_samples, n_obstacles))
    names = []
    for k in range(n_obstacles):
        verts, faces = meshes[k % 2]
        traj[f"obstacle_{k}_vertices_m"] = verts
        traj[f"obstacle_{k}_faces"] = faces
        names.append(f"{'box' if k % 2 == 0 else 'tetra'}_{k}")
        obs_pos[:, k] = [0.6 * t_mid + 2.0 * k, 3.0 * (-1) ** k, 0.0]
        if k % 2 == 1:  # moving and turning: crosses the formation's path
            obs_pos[:, k, 1] = np.linspace(4.0, -4.0, n_samples)
            obs_yaw[:, k] = np.linspace(0.0, np.pi, n_samples)
    traj["obstacle_pos_enu_m"] = obs_pos
    traj["obstacle_yaw_rad"] = obs_yaw
    traj["obstacle_names"] = np.array(names, dtype=str)
    return traj


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from the IHDR chunk."""
    header = path.read_bytes()[:24]
    assert header[:8] == PNG_MAGIC, f"{path.name} is not a PNG"
    assert header[12:16] == b"IHDR"
    width, height = struct.unpack(">II", header[16:24])
    return width, height


def check_pngs(paths: list[Path], out_dir: Path) -> None:
    assert [p.name for p in paths] == list(PLOT_FILE_NAMES)
    for path in paths:
        assert path.parent == out_dir
        assert path.is_file()
        assert path.stat().st_size > 10_000, f"{path.name} suspiciously small"
        width, height = png_size(path)
        assert 800 <= width <= 2500, (path.name, width)
        assert 400 <= height <= 1500, (path.name, height)


def test_write_plots_writes_six_valid_pngs(tmp_path: Path) -> None:
    traj = make_trajectory()
    before = {k: v.copy() for k, v in traj.items()}
    paths, failed = write_plots(traj, tmp_path, title="synthetic, proposed")
    assert failed == {}
    check_pngs(paths, tmp_path)
    for key, value in before.items():
        np.testing.assert_array_equal(traj[key], value, err_msg=f"{key} was modified")

    top = imread(paths[0])
    assert top.ndim == 3
    assert float(top[..., :3].std()) > 0.05, "top view looks blank"


def test_write_plots_single_vehicle_without_obstacles(tmp_path: Path) -> None:
    traj = make_trajectory(n_samples=300, n_vehicles=1, n_obstacles=0)
    check_pngs(write_plots(traj, tmp_path)[0], tmp_path)


def test_write_plots_accepts_run_without_obstacle_keys(tmp_path: Path) -> None:
    traj = make_trajectory(n_samples=200, n_vehicles=2, n_obstacles=0)
    for key in ("obstacle_pos_enu_m", "obstacle_yaw_rad", "obstacle_names"):
        del traj[key]
    check_pngs(write_plots(traj, tmp_path)[0], tmp_path)


def test_write_plots_skips_non_finite_samples(tmp_path: Path) -> None:
    """Finding 2 of issue 14: NaN and inf positions made matplotlib raise
    'Axis limits cannot be NaN or Inf' and the run ended without plots."""
    traj = make_trajectory(n_samples=300)
    rng = np.random.default_rng(1)
    for key in ("pos_enu_m", "vel_enu_mps"):
        arr = traj[key]
        rows = rng.choice(len(arr), 40, replace=False)
        arr[rows, 0, rng.integers(0, 3, 40)] = rng.choice([np.nan, np.inf, -np.inf], 40)
    paths, failed = write_plots(traj, tmp_path)
    assert failed == {}
    check_pngs(paths, tmp_path)


def test_a_failing_plot_is_named_and_the_others_are_drawn(tmp_path: Path) -> None:
    traj = make_trajectory(n_samples=100)
    traj["obstacle_0_faces"] = traj["obstacle_0_faces"] + 1000  # the 3D view cannot draw it
    paths, failed = write_plots(traj, tmp_path)
    assert list(failed) == ["view_3d.png"] and "IndexError" in failed["view_3d.png"]
    assert [p.name for p in paths] == [n for n in PLOT_FILE_NAMES if n != "view_3d.png"]


def test_the_writer_keeps_the_results_when_the_plots_fail(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json

    from results import writer
    from results.trajectory import Trajectory
    from world.scenario import load_scenario

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("no drawing today")

    monkeypatch.setattr(writer, "write_plots", broken)
    scn = load_scenario("paper-dynamic")
    traj = Trajectory.from_mapping(make_trajectory(n_samples=100))
    lines: list[str] = []
    failed = writer.write_outputs(
        tmp_path, scn, "proposed", traj, {"x_m": 1.0}, log=lines.append
    )
    assert "plots" in failed and any("not written" in line for line in lines)
    assert json.loads((tmp_path / "metrics.json").read_text()) == {"x_m": 1.0}
    assert (tmp_path / "trajectory.npz").stat().st_size > 0
    assert "Not drawn: plots" in (tmp_path / "report.md").read_text()


def test_write_plots_rejects_misshaped_arrays(tmp_path: Path) -> None:
    traj = make_trajectory(n_samples=100)
    traj["slot_enu_m"] = traj["slot_enu_m"][:, :2]
    with pytest.raises(ValueError, match="slot_enu_m"):
        write_plots(traj, tmp_path)




def test_write_report_has_metrics_units_notes_and_plot_links(tmp_path: Path) -> None:
    plots = [tmp_path / name for name in PLOT_FILE_NAMES]
    metrics: dict[str, float | int | str | list[int]] = {
        "avoidance_time_s": 12.3456,
        "max_avoidance_speed_mps": 1.23456,
        "max_tracking_error_m": 0.876543,
        "rms_disturbance_error_mps2": 0.0421,
        "collision_count": 0,
        "vehicle_ids": [1, 2, 3, 4],
        "controller": "proposed",
    }
    path = write_report(
        tmp_path,
        scenario="scenario_1",
        method="proposed",
        metrics=metrics,
        plots=plots,
        notes=["leader speed 0.6 m/s", "switch at t = 50 s"],
    )
    assert path == tmp_path / "report.md"
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# ")
    assert "scenario_1" in text and "proposed" in text
    rows = {line.split("|")[1].strip(): line for line in text.splitlines() if line.startswith("|")}
    for name in metrics:
        assert name in rows, name
    assert "| 12.35 | s |" in rows["avoidance_time_s"]
    assert "| 1.235 | m/s |" in rows["max_avoidance_speed_mps"]
    assert "| 0.8765 | m |" in rows["max_tracking_error_m"]
    assert "| m/s² |" in rows["rms_disturbance_error_mps2"]
    assert "| 0 |  |" in rows["collision_count"]
    assert "- leader speed 0.6 m/s" in text
    assert "- switch at t = 50 s" in text
    for name in PLOT_FILE_NAMES:
        assert f"![{Path(name).stem}]({name})" in text


def test_write_report_links_are_relative_to_report(tmp_path: Path) -> None:
    (tmp_path / "plots").mkdir()
    path = write_report(
        tmp_path,
        scenario="s",
        method="apf",
        metrics={},
        plots=[tmp_path / "plots" / "speed.png"],
    )
    assert "![speed](plots/speed.png)" in path.read_text(encoding="utf-8")


COMPARISON_ROWS = [
    {
        "scenario": "scenario_1",
        "method": "proposed",
        "avoidance_time_s": 8.42,
        "max_avoidance_speed_mps": 0.915,
        "max_tracking_error_m": 0.377,
        "paper_avoidance_time_s": 8.1,
        "paper_max_avoidance_speed_mps": 0.88,
        "paper_max_tracking_error_m": 0.35,
    },
    {
        "scenario": "scenario_1",
        "method": "apf",
        "avoidance_time_s": 15.5,
        "max_avoidance_speed_mps": 1.73,
        "max_tracking_error_m": 1.21,
    },
]


def test_format_comparison_table_shows_ours_and_paper() -> None:
    table = format_comparison_table(COMPARISON_ROWS)
    lines = table.strip().splitlines()
    assert len(lines) == 2 + len(COMPARISON_ROWS)
    header = lines[0]
    for heading in ("scenario", "method", "avoidance time (s)", "(m/s)", "tracking error (m)"):
        assert heading in header
    assert "ours / paper" in header
    assert set(lines[1].replace("|", "").strip()) <= set("-: ")
    assert "8.42 / 8.1" in lines[2]
    assert "0.915 / 0.88" in lines[2]
    assert "0.377 / 0.35" in lines[2]
    assert "15.5 / —" in lines[3]
    assert all(line.count("|") == header.count("|") for line in lines)


def test_print_comparison_rich_renders_same_figures() -> None:
    console = Console(record=True, width=160, color_system=None)
    print_comparison_rich(COMPARISON_ROWS, console=console)
    out = console.export_text()
    for figure in ("8.42", "8.1", "0.915", "0.88", "1.21", "apf", "proposed"):
        assert figure in out


def test_convex_hull_of_box_projection_is_its_square() -> None:
    from results.plots.base import _convex_hull_2d

    hull = _convex_hull_2d(BOX_VERTICES_M[:, :2])
    assert sorted(map(tuple, hull.tolist())) == [(-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)]
    x, y = hull[:, 0], hull[:, 1]
    signed_area_m2 = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    assert signed_area_m2 == pytest.approx(1.0)  # positive: counter-clockwise


def test_decimation_keeps_short_peaks() -> None:
    from results.plots.base import MAX_POINTS_PER_SERIES, _decimate_envelope

    t_s = np.arange(50_001) / RATE_HZ
    y = np.sin(t_s)
    y[12_345], y[40_000] = 5.0, -5.0
    t_d, y_d = _decimate_envelope(t_s, y)
    assert len(t_d) <= MAX_POINTS_PER_SERIES
    assert y_d.max() == 5.0 and y_d.min() == -5.0
    assert np.all(np.diff(t_d) >= 0.0)

"""A real `swarm-sitl launch` of a scenario whose leader flies a QGroundControl
.plan route (issue 17 item 6): the recorded leader follows the route at its
speed and the formation assembles and tracks it; the vehicles are given the
fleet's home (--home) so their geodetic positions share the plan's frame."""

from __future__ import annotations

import itertools
import json
import math
import shutil
from pathlib import Path

import numpy as np
from sitl import pid_of, run_launch, start_launch, stop_process

from protocol.frames import Home, enu_to_geodetic, geodetic_to_enu
from protocol.ports import free_port_offset
from world.scenario import SCENARIO_DIR, load_scenario


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    s = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def _copy_scenario(tmp_path: Path) -> Path:
    for name in ("qgc-route.toml", "qgc-route.plan"):
        shutil.copy(SCENARIO_DIR / name, tmp_path / name)
    return tmp_path / "qgc-route.toml"


def test_launch_flies_the_formation_along_the_plan(tmp_path: Path) -> None:
    scenario = _copy_scenario(tmp_path)
    scn = load_scenario(str(scenario))
    out = tmp_path / "out"
    offset = free_port_offset(scn.n_vehicles)
    run_launch(scenario, out, "--clock", "lockstep", "--no-web", "--port-offset", str(offset))
    d = np.load(out / "trajectory.npz")
    t, leader = d["t"], d["leader_pos_enu_m"]
    route = np.array(scn.leader.points_enu_m)  # type: ignore[union-attr]
    # every recorded leader sample lies on the route (corners rounded by at most
    # |dv| T / 8 = 1.5 |dv|^2 / (8 a_max) <= 1.5 * 2 / 4 = 0.75 m at 1 m/s, 0.5 m/s^2)
    dist = np.min([_segment_distance(leader, a, b) for a, b in itertools.pairwise(route)], axis=0)
    assert dist.max() <= 0.75, dist.max()
    # it went round: it passed near every waypoint, in order, and came back
    times = [float(t[np.argmin(np.linalg.norm(leader - p, axis=1))]) for p in route[1:-1]]
    assert times == sorted(times) and times[0] > 5.0
    assert np.linalg.norm(leader[-1] - route[-1]) < 1e-3
    speed = np.linalg.norm(d["leader_vel_enu_mps"], axis=1)
    assert speed.max() <= 1.0 + 1e-9 and speed.max() > 0.99
    # the formation assembled and tracked its slots along the route
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["assembled_time_s"] < 30.0, metrics
    assert metrics["max_tracking_error_m"] < 0.8 and metrics["collisions"] == 0, metrics
    err = np.linalg.norm(d["pos_enu_m"] - d["slot_enu_m"], axis=2)
    late = t > 30.0
    assert err[late].max() < 0.8, err[late].max()
    # and the fleet flew the whole loop: each vehicle near each corner's slot
    for k, p in enumerate(route[1:-1]):
        i = int(np.argmin(np.linalg.norm(leader - p, axis=1)))
        assert np.linalg.norm(d["pos_enu_m"][i] - d["slot_enu_m"][i], axis=1).max() < 0.8, k


def test_launch_gives_the_vehicles_the_fleets_home(tmp_path: Path) -> None:
    """The plan's home (here moved to Sydney with the scenario's `home` key)
    reaches every vehicle process as --home."""
    scenario = _copy_scenario(tmp_path)
    plan = json.loads((tmp_path / "qgc-route.plan").read_text())
    old = Home()
    new = Home(-33.85, 151.2, 20.0)
    for item in plan["mission"]["items"]:  # the same route, drawn around Sydney
        if item["params"][4]:
            enu = geodetic_to_enu(old, item["params"][4], item["params"][5], old.alt_m)
            lat, lon, _ = enu_to_geodetic(new, (enu[0], enu[1], 0.0))
            item["params"][4:6] = [lat, lon]
    plan["mission"]["plannedHomePosition"] = [new.lat_deg, new.lon_deg, new.alt_m]
    (tmp_path / "qgc-route.plan").write_text(json.dumps(plan))
    scn = load_scenario(str(scenario))
    assert scn.home == new
    assert math.dist(scn.leader.points_enu_m[1], (20.0, 0.0, 3.0)) < 0.01  # type: ignore[union-attr]
    offset = free_port_offset(scn.n_vehicles)
    proc = start_launch(scenario, tmp_path / "out", "--port-offset", str(offset), "--no-web")
    try:
        import time

        deadline = time.monotonic() + 60.0
        while True:
            try:
                pid = pid_of("vehicle", "--id", "1", "--port-offset", str(offset))
                break
            except AssertionError:
                assert time.monotonic() < deadline and proc.poll() is None
                time.sleep(0.5)
        cmd = (Path("/proc") / str(pid) / "cmdline").read_bytes().split(b"\0")
        assert f"--home={new.lat_deg!r},{new.lon_deg!r},{new.alt_m!r}".encode() in cmd
    finally:
        stop_process(proc)

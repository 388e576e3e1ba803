"""`swarm-sitl sweep` through the real command line: a local process pool, and the
same worlds on a real local Dask cluster (a scheduler and two worker processes
that the test starts on loopback), whose results must equal the pool's."""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sitl import ROOT, child_process

CLI = [sys.executable, "-m", "swarm_sitl.cli"]
WORLDS, SEED, DURATION = "3", "11", "6"
TIMING = {"wall_time_s", "setup_time_s"}


def _sweep(out: Path, *extra: str) -> dict:
    proc = subprocess.run(
        [*CLI, "sweep", "--worlds", WORLDS, "--seed", SEED, "--duration", DURATION,
         "--out", str(out), "--quiet", *extra],
        cwd=ROOT, capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "collision-free" in proc.stdout  # the summary table is printed
    return json.loads((out / "sweep.json").read_text())


def _without_timing(sweep: dict) -> list[tuple[str, dict]]:
    return [
        (Path(w["scenario"]).name, {k: v for k, v in w["metrics"].items() if k not in TIMING})
        for w in sweep["worlds"]
    ]


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("pool") / "sweep"
    return out, _sweep(out, "--workers", "2")


def test_pool_sweep_writes_every_output_and_replayable_worlds(pool_sweep, tmp_path):
    out, sweep = pool_sweep
    assert len(sweep["worlds"]) == int(WORLDS)
    for key in ("collision_free_pct", "zone_free_pct", "completed_pct", "stuck_pct",
                "tracking_error_median_m", "tracking_error_p95_m", "tracker_error_near_max_m",
                "clearance_lost_max_m", "separation_lost_max_m", "wall_time_s", "failing"):
        assert key in sweep["summary"]
    for key, summary_key in (("max_clearance_lost_m", "clearance_lost_max_m"),
                             ("max_separation_lost_m", "separation_lost_max_m")):
        got = [w["metrics"][key] for w in sweep["worlds"]]
        assert sweep["summary"][summary_key] == max(got)
    near = [w["metrics"].get("max_tracker_error_near_m") or 0.0 for w in sweep["worlds"]]
    if max(near) > 0.0:
        assert sweep["summary"]["tracker_error_near_max_m"] == max(near)
    with (out / "sweep.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["scenario"] for r in rows] == [w["scenario"] for w in sweep["worlds"]]
    assert (out / "summary.md").read_text().startswith("# sweep: 3 worlds")
    assert (out / "sweep_distributions.png").stat().st_size > 10_000
    for w in sweep["worlds"]:
        m = w["metrics"]
        assert w["seed"] == int(SEED) and m["safety"] is True
        assert m["sim_time_s"] == pytest.approx(float(DURATION), abs=0.05)
    # any world replays with `run` from its own file
    first = sweep["worlds"][0]["scenario"]
    proc = subprocess.run(
        [*CLI, "run", first, "--duration", "1", "--no-plots", "--quiet", "--out",
         str(tmp_path / "replay")], cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for_port(port: int, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise AssertionError(f"nothing listens on 127.0.0.1:{port}")


def test_dask_cluster_sweep_equals_the_process_pool(pool_sweep, tmp_path):
    pytest.importorskip("distributed", reason="the test extra installs dask.distributed")
    _, pool = pool_sweep
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    scheduler = [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                 "--port", str(port), "--dashboard-address", "127.0.0.1:0"]
    worker = [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
              "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1"]
    with child_process(scheduler, tmp_path / "scheduler.log", env):
        _wait_for_port(port)
        with child_process(worker, tmp_path / "w1.log", env), child_process(
            worker, tmp_path / "w2.log", env
        ):
            dask = _sweep(tmp_path / "dask", "--scheduler", address)
    assert dask["summary"]["scheduler"] == address
    assert _without_timing(dask) == _without_timing(pool)

"""Scenario files: built-ins by name or path, one clear error per broken file.

Requirement: a scenario is a built-in name or a path; a broken scenario file or
mesh gets one message naming the file and the field (exit code 2 from the CLI),
never a traceback and never a NaN reaching the controller.

Broken variants are made by string replacement on the shipped paper-static.toml,
so each case differs from a known-good file in exactly one place.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scenario_cases import BROKEN, _write_broken

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args: str, out: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "swarm_sitl.cli", "run", *args, "--no-plots", "--quiet"]
    return subprocess.run(
        [*cmd, "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


CLI_BROKEN = {c.id: c for c in BROKEN}


@pytest.mark.parametrize(
    "case_id", ["toml-syntax", "string-for-number-in-vector", "non-watertight-mesh"]
)
def test_cli_broken_file_exits_2_with_one_line(case_id: str, tmp_path: Path) -> None:
    case = CLI_BROKEN[case_id]
    path = _write_broken(case, tmp_path)
    out = tmp_path / "out"
    proc = _cli(str(path), "--duration", "1", out=out)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    named = tmp_path / case.names_mesh_file if case.names_mesh_file else path
    assert lines[0].startswith(f"swarm-sitl: error: {named}: "), lines[0]
    if case.field:
        assert f"field '{case.field}'" in lines[0]
    for needle in case.needles:
        assert needle in lines[0]
    assert not (out / "metrics.json").exists(), "nothing is written for bad input"


def test_cli_unknown_builtin_exits_2(tmp_path: Path) -> None:
    proc = _cli("paper-nope", out=tmp_path / "out")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        line for line in proc.stderr.strip().splitlines() if line.startswith("swarm-sitl: error:")
    ]
    assert "paper-nope" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("duration", ["nan", "-1", "0"])
def test_cli_bad_duration_exits_2(duration: str, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _cli("paper-static", "--duration", duration, out=out)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "--duration" in proc.stderr.strip().splitlines()[-1]
    assert not out.exists()


def test_cli_runs_builtin_and_writes_outputs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _cli("paper-static", "--duration", "2", out=out)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr

    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["scenario"] == "paper-static"
    assert metrics["method"] == "proposed"
    assert metrics["sim_time_s"] == pytest.approx(2.0, abs=0.05)

    with np.load(out / "trajectory.npz") as traj:
        assert {"t", "pos_enu_m"} <= set(traj.files)
        t, pos = traj["t"], traj["pos_enu_m"]
    assert 95 <= len(t) <= 110  # about 101 samples for 2 s
    assert pos.shape == (len(t), 4, 3)
    assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(2.0, abs=0.05)
    assert np.all(np.diff(t) > 0)
    assert np.isfinite(pos).all()
    # The run starts from the scenario's initial positions (vehicles on the ground).
    np.testing.assert_allclose(
        pos[0], [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-6
    )

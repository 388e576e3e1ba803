"""The launcher's children import the launcher's own swarm-sitl.

`python -m` puts the working directory first on the import path, so a launch
started inside a source checkout after `pip install .` used to run its ground
station and vehicles from the checkout (pure Python) instead of the installed,
compiled package (swarm_sitl.launch.cli_command)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from sitl import ROOT, short_paper_dynamic

from protocol.ports import free_port_offset
from swarm_sitl.launch import cli_command


def test_cli_command_keeps_the_working_directory_only_where_the_package_lives(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)  # the tests' own layout: the package is the working tree
    assert cli_command() == [sys.executable, "-m", "swarm_sitl.cli"]
    monkeypatch.chdir(tmp_path)
    assert cli_command() == [sys.executable, "-P", "-m", "swarm_sitl.cli"]


def test_a_launch_from_a_folder_with_another_vehicle_sim_runs_its_own(tmp_path: Path) -> None:
    checkout = tmp_path / "checkout"
    (checkout / "vehicle_sim").mkdir(parents=True)
    (checkout / "vehicle_sim" / "__init__.py").write_text(
        'raise ImportError("the working directory\'s vehicle_sim was imported")\n'
    )
    scenario = short_paper_dynamic(tmp_path, 3.0)
    out = tmp_path / "out"
    # as the console script runs it: the working directory is not on its path
    cmd = [sys.executable, "-P", "-m", "swarm_sitl.cli", "launch", str(scenario)]
    cmd += ["--clock", "lockstep", "--no-web", "--out", str(out)]
    cmd += ["--port-offset", str(free_port_offset(4))]
    done = subprocess.run(cmd, cwd=checkout, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-1500:] + done.stderr[-1500:]
    assert (out / "metrics.json").is_file()
    for log in sorted((out / "logs").glob("*.log")):
        assert "working directory's vehicle_sim" not in log.read_text(), log.name

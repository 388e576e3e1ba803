"""The compiled flight core and control tick (setup.py: mypyc) against the pure ones.

A wheel built from this tree holds every module of vehicle_sim/core and the
control tick's modules (setup.py's TICK_MODULES) as compiled extension modules,
and flights with them give the same states, float for float, as the source
tree's pure Python: paper-dynamic (law, filter, disturbance) and a random world
whose vehicle is caught in a trap and flies its escape path; with no working C
compiler the same build succeeds and installs pure Python.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from sitl import ROOT

SCENARIO = ROOT / "world" / "scenarios" / "paper-dynamic.toml"
FLIGHT = """
import hashlib, sys, tempfile
from pathlib import Path
import vehicle_sim
from world.generate import generate_world
from world.scenario import load_scenario
from swarm_sitl.swarm import SwarmSim
from swarm_sitl.sweep import write_world
sim = SwarmSim(load_scenario(Path(sys.argv[1])))
for _ in range(1500):  # 15 s: take-off, formation, the obstacles, the disturbance
    sim.step()
print(vehicle_sim.flight_core_build())
print(hashlib.sha256(repr(sim.states).encode()).hexdigest())
with tempfile.TemporaryDirectory() as tmp:  # world 1-0003: a vehicle trapped, then out
    trap = SwarmSim(load_scenario(write_world(generate_world(1, 3), Path(tmp))))
trapped = 0
while trap.t_s < 26.0:
    trap.step()
    trapped += sum(s.trap.trapped for s in trap.states)
print(trapped)
print(hashlib.sha256(repr(trap.states).encode()).hexdigest())
"""


def _tick_modules() -> list[str]:
    """setup.py's TICK_MODULES (read from its text: importing it runs setup())."""
    block = re.search(r"^TICK_MODULES = \(([^)]*)\)", (ROOT / "setup.py").read_text(), re.M)
    assert block is not None, "setup.py's TICK_MODULES moved"
    return [m.removesuffix(".py") for m in re.findall(r'"([^"]+)"', block.group(1))]


PIP_WHEEL = [sys.executable, "-m", "pip", "wheel", "--no-build-isolation", "--no-deps", "-q"]
IGNORE = shutil.ignore_patterns(".git", "build", "*.egg-info", "__pycache__", "runs", "test-*")


def _wheel(tmp: Path, env: dict[str, str]) -> Path:
    """Build this tree's wheel (no build isolation: the test environment has
    setuptools and mypy) and unpack it; returns the unpacked directory."""
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=IGNORE)
    out = subprocess.run(
        [*PIP_WHEEL, "-w", str(tmp / "dist"), str(src)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    (whl,) = (tmp / "dist").glob("swarm_sitl-*.whl")
    site = tmp / "site"
    with zipfile.ZipFile(whl) as z:
        z.extractall(site)
    return site


def _fly(path: Path, tmp: Path) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", FLIGHT, str(SCENARIO)],
        cwd=tmp,
        env=os.environ | {"PYTHONPATH": str(path)},
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    return out.stdout.splitlines()


def test_compiled_flight_core_gives_the_pure_floats_bit_for_bit(tmp_path: Path) -> None:
    site = _wheel(tmp_path, dict(os.environ))
    compiled = sorted(p.name.split(".")[0] for p in (site / "vehicle_sim" / "core").glob("*.so"))
    core = sorted(
        p.stem for p in (ROOT / "vehicle_sim" / "core").glob("*.py") if p.stem != "__init__"
    )
    assert compiled == core and {"control", "dynamics", "rotation"} <= set(compiled)
    modules = _tick_modules()
    assert {"vehicle_sim/onboard", "world/contacts"} <= set(modules)
    for module in modules:
        assert list(site.glob(f"{module}.*.so")), f"{module} not compiled"
    build, digest, trapped, trap_digest = _fly(site, tmp_path)
    pure_build, pure_digest, pure_trapped, pure_trap_digest = _fly(ROOT, tmp_path)
    assert (build, pure_build) == ("compiled", "pure Python")
    assert digest == pure_digest
    assert int(trapped) > 0 and trapped == pure_trapped  # the escape was flown
    assert trap_digest == pure_trap_digest


def test_without_a_c_compiler_the_build_installs_pure_python(tmp_path: Path) -> None:
    site = _wheel(tmp_path, os.environ | {"CC": "false", "LDSHARED": "false"})
    assert not list(site.rglob("*.so"))
    assert _fly(site, tmp_path)[0] == "pure Python"

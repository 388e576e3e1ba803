"""What importing the pure parts loads, checked in a fresh interpreter (a child
process: the test process has everything imported already). The static checks
of the same rules are tests/unit/test_layering.py; these catch what a pure
module pulls in through its own dependencies."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _loaded(imports: str, watch: tuple[str, ...]) -> list[str]:
    code = (
        f"import sys; import {imports}; "
        f"print(','.join(m for m in {watch!r} if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return [m for m in out.stdout.strip().split(",") if m]


def test_the_flight_core_and_the_formation_law_load_no_io_and_no_mavlink() -> None:
    loaded = _loaded(
        "vehicle_sim.core.control, vehicle_sim.core.vehicle, vehicle_sim.formation.law",
        ("zenoh", "viser", "pymavlink", "asyncio"),
    )  # not `socket`: the standard library's email package (through scipy) imports it
    assert loaded == [], f"importing the flight core loaded {loaded}"


def test_the_in_process_runner_loads_no_io() -> None:
    """The autopilot flies MAVLink missions, so the runner loads pymavlink's
    dialect (message definitions and numbers: pure), never a session or a view."""
    loaded = _loaded("vehicle_sim.onboard, swarm_sitl.swarm", ("zenoh", "viser", "asyncio"))
    assert loaded == [], f"importing the in-process runner loaded {loaded}"


def test_protocol_imports_no_zenoh_no_sockets() -> None:
    loaded = _loaded(
        "protocol.keys, protocol.payloads, protocol.mavlink, protocol.frames, protocol.ports",
        ("zenoh", "socket", "viser", "asyncio"),
    )
    assert loaded == [], loaded


def test_plots_module_does_not_import_pyplot() -> None:
    # pyplot would pick a backend and hold global figure state
    assert _loaded("results.plots", ("matplotlib.pyplot",)) == []

"""`swarm-sitl launch SCENARIO`: the ground station and one process per vehicle.

Each vehicle is `swarm-sitl vehicle --id I ...` in its own process group; the
ground station is `swarm-sitl gcs ...`. The launcher waits for the ground
station to finish the mission and on Ctrl-C or SIGTERM stops every child
within 5 s (SIGTERM to each group, then SIGKILL), leaving no process behind.
Exit status: the ground station's, 130 after Ctrl-C, 0 after SIGTERM.

The ground station serves the browser view (gcs/web.py) on 127.0.0.1:8080
unless `--no-web`; with `--keep-open` it keeps the vehicles, links and view
running after the mission (results written) until Ctrl-C.
"""

from __future__ import annotations

import sys
from pathlib import Path

from protocol.ports import PortPlan
from swarm_sitl.procs import ChildSpec, StopRequested, Supervisor, install_signal_handlers
from vehicle_sim.scenario import load_scenario


def _cli() -> list[str]:
    return [sys.executable, "-m", "swarm_sitl.cli"]


def launch(
    scenario: str,
    *,
    method: str,
    clock: str,
    speed: float,
    out: Path,
    port_offset: int,
    fleet: str | None = None,
    web_args: list[str] | None = None,
) -> int:
    """web_args: the ground station's web flags (--web-host, --web-port, --no-web,
    --keep-open), passed on as they are."""
    scn = load_scenario(scenario)
    plan = PortPlan(port_offset)
    plan.check(scn.n_vehicles)
    fleet = fleet or f"fleet{port_offset}"
    out.mkdir(parents=True, exist_ok=True)
    common = [
        "--port-offset",
        str(port_offset),
        "--fleet",
        fleet,
        "--clock",
        clock,
        "--speed",
        str(speed),
    ]
    with Supervisor() as sup, install_signal_handlers(sup):
        try:
            gcs = sup.start(
                ChildSpec(
                    "gcs",
                    [
                        *_cli(),
                        "gcs",
                        str(scn.source),
                        "--method",
                        method,
                        "--out",
                        str(out),
                        *common,
                        *(web_args or []),
                    ],
                )
            )
            for i, pos in enumerate(scn.initial_enu_m, start=1):
                sup.start(
                    ChildSpec(
                        f"vehicle-{i}",
                        [
                            *_cli(),
                            "vehicle",
                            "--id",
                            str(i),
                            # "=" form: a negative coordinate is not an option
                            "--start=" + ",".join(repr(c) for c in pos),
                            *common,
                        ],
                        log_path=out / "logs" / f"vehicle-{i}.log",
                    )
                )
            while gcs.running:
                for name, code in sup.wait_any(0.5):
                    if name != "gcs" and code != 0:
                        print(
                            f"launch: {name} exited with status {code}; stopping", file=sys.stderr
                        )
                        return 1
            return gcs.returncode or 0
        except StopRequested as stop:
            print("launch: stopping all processes", file=sys.stderr)
            return stop.exit_code

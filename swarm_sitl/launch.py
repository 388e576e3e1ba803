"""`swarm-sitl launch SCENARIO`: the ground station and one process per vehicle.

Each vehicle is `swarm-sitl vehicle --id I ...` in its own process group; the
ground station is `swarm-sitl gcs ...`. The launcher waits for the ground
station to finish the mission and on Ctrl-C or SIGTERM stops every child
within 5 s (SIGTERM to each group, then SIGKILL), leaving no process behind.
Exit status: the ground station's, 130 after Ctrl-C, 0 after SIGTERM. A
vehicle process that dies mid-mission is reported and the mission goes on
(the ground station marks it lost); if every vehicle is gone, it stops (1).

The ground station serves the browser view (gcs/web/view.py) on 127.0.0.1:8080
unless `--no-web`; with `--keep-open` it keeps the vehicles, links and view
running after the mission (results written) until Ctrl-C.
"""

from __future__ import annotations

import sys
from pathlib import Path

from protocol.ports import PortPlan
from swarm_sitl.procs import ChildSpec, StopRequested, Supervisor, install_signal_handlers
from world.scenario import load_scenario


def cli_command() -> list[str]:
    """`python -m swarm_sitl.cli` for a child process that imports the same
    swarm-sitl as this one.

    `python -m` puts the working directory first on the import path, so a
    launch started inside a source checkout after `pip install .` would run its
    ground station and vehicles from the checkout (pure Python) rather than the
    installed, compiled package the launcher itself runs. `-P` (Python 3.11)
    leaves the working directory out, unless it is where this process's
    package came from (a source tree run in place, the tests)."""
    import swarm_sitl

    tree = Path(swarm_sitl.__file__).resolve().parents[1]
    same = tree == Path.cwd().resolve()
    return [sys.executable, *([] if same else ["-P"]), "-m", "swarm_sitl.cli"]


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
    signing_key_file: Path | None = None,
    link_args: list[str] | None = None,
    link_seed: int = 0,
) -> int:
    """web_args: the ground station's web flags (--web-host, --web-port, --no-web,
    --keep-open), passed on as they are. signing_key_file: --signing-key for
    the ground station and every vehicle. link_args: the vehicles' impairment
    flags (--link-loss, --link-delay-ms), with --link-seed link_seed + id."""
    scn = load_scenario(scenario)
    plan = PortPlan(port_offset)
    plan.check(scn.n_vehicles)
    home = (scn.home.lat_deg, scn.home.lon_deg, scn.home.alt_m)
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
    if signing_key_file is not None:
        common += ["--signing-key", str(signing_key_file)]
    with Supervisor() as sup, install_signal_handlers(sup):
        try:
            gcs = sup.start(
                ChildSpec(
                    "gcs",
                    [
                        *cli_command(),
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
                            *cli_command(),
                            "vehicle",
                            "--id",
                            str(i),
                            # "=" form: a negative coordinate is not an option
                            "--start=" + ",".join(repr(c) for c in pos),
                            # the fleet's geodetic origin, so the vehicles' positions and
                            # a .plan route drawn in QGroundControl share one frame
                            "--home=" + ",".join(repr(c) for c in home),
                            *common,
                            *([*link_args, "--link-seed", str(link_seed + i)] if link_args else []),
                        ],
                        log_path=out / "logs" / f"vehicle-{i}.log",
                    )
                )
            vehicles_left = scn.n_vehicles
            while gcs.running:
                for name, code in sup.wait_any(0.5):
                    if name == "gcs":
                        continue
                    vehicles_left -= 1
                    if vehicles_left == 0:
                        print("launch: every vehicle has exited; stopping", file=sys.stderr)
                        return 1
                    # a vehicle that dies is a fault the ground station handles
                    # (it marks it lost and flies on with the others)
                    print(
                        f"launch: {name} exited with status {code}; the ground station "
                        f"carries on with {vehicles_left} vehicles",
                        file=sys.stderr,
                        flush=True,
                    )
            return gcs.returncode or 0
        except StopRequested as stop:
            print("launch: stopping all processes", file=sys.stderr)
            return stop.exit_code

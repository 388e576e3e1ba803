"""The `swarm-sitl` command: one entry point, one subcommand per job.

The subcommands live by kind in swarm_sitl/commands/ (offline.py: run,
compare, sweep, scenarios; fleet.py: vehicle, gcs, launch; tools.py: bench,
keygen, replay, conform), the options they share in swarm_sitl/cli_args.py.

Bad input (a broken scenario or mesh, a signing key file that cannot be used,
nonsense link settings, a value out of its range, a port in use) prints one
line naming the file, the field or the port and exits with status 2; no
traceback. The value types and their ranges are in swarm_sitl/cli_types.py,
the port check in swarm_sitl/port_check.py.
"""

from __future__ import annotations

import argparse
import sys

from swarm_sitl.cli_args import EXIT_BAD_INPUT
from swarm_sitl.cli_types import InputError
from swarm_sitl.commands import fleet, offline, tools
from world.scenario import ScenarioError

__all__ = ["EXIT_BAD_INPUT", "build_parser", "main"]

_SUBCOMMANDS = (
    offline.add_run,
    offline.add_compare,
    tools.add_bench,
    fleet.add_vehicle,
    fleet.add_gcs,
    fleet.add_launch,
    offline.add_sweep,
    tools.add_keygen,
    tools.add_replay,
    tools.add_conform,
    offline.add_scenarios,
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-sitl",
        description="SITL ground station and simulator for quadrotor formation flight",
    )
    sub = p.add_subparsers(dest="command", required=True)
    for add in _SUBCOMMANDS:
        add(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ScenarioError, InputError) as exc:
        print(f"swarm-sitl: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("swarm-sitl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

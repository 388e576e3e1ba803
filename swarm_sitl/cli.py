"""The `swarm-sitl` command: one entry point, one subcommand per job.

Bad input (a broken scenario or mesh) prints one line naming the file and the
field and exits with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from vehicle_sim.scenario import ScenarioError, builtin_scenarios

EXIT_BAD_INPUT = 2


def _duration(text: str) -> float:
    """argparse type for --duration: a positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive, finite number of seconds: {text}")
    return value


def _cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from swarm_sitl.runner import run_one

    out = Path(args.out) if args.out else Path("runs") / f"{Path(args.scenario).stem}-{args.method}"
    m = run_one(
        args.scenario,
        args.method,
        out,
        duration_s=args.duration,
        plots=not args.no_plots,
        progress=not args.quiet,
    )
    con = Console()
    con.print(f"[bold]{m['scenario']}[/] ({args.method}) -> {out}")
    for key in (
        "avoidance_time_s",
        "max_avoidance_speed_mps",
        "max_tracking_error_m",
        "min_separation_m",
        "min_obstacle_clearance_m",
        "collisions",
        "safety_violations",
        "sim_time_s",
        "wall_time_s",
    ):
        v = m[key]
        con.print(f"  {key:26s} {v:.3f}" if isinstance(v, float) else f"  {key:26s} {v}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from swarm_sitl.runner import compare

    out = Path(args.out) if args.out else Path("runs") / f"{Path(args.scenario).stem}-compare"
    compare(args.scenario, out, plots=not args.no_plots)
    print(f"comparison written to {out}/comparison.md")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from swarm_sitl.bench import bench_core

    if args.what == "core":
        bench_core(quick=args.quick)
        return 0
    print(f"unknown benchmark {args.what!r}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from vehicle_sim.scenario import load_scenario

    for name in builtin_scenarios():
        scn = load_scenario(name)
        print(
            f"{name:16s} {scn.n_vehicles} vehicles, {len(scn.obstacles)} obstacles, "
            f"{scn.duration_s:.0f} s  {scn.description}"
        )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-sitl",
        description="SITL ground station and simulator for quadrotor formation flight",
    )
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="simulate a scenario in one process and write results")
    r.add_argument("scenario", help="built-in name (paper-static, paper-dynamic) or .toml path")
    r.add_argument("--method", choices=("proposed", "apf"), default="proposed")
    r.add_argument("--out", help="output folder (default runs/SCENARIO-METHOD)")
    r.add_argument("--duration", type=_duration, help="override the scenario's duration [s]")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run)

    c = sub.add_parser("compare", help="run both methods; Table 2/3 beside the paper's")
    c.add_argument("scenario")
    c.add_argument("--out", help="output folder (default runs/SCENARIO-compare)")
    c.add_argument("--no-plots", action="store_true")
    c.set_defaults(func=_cmd_compare)

    b = sub.add_parser("bench", help="benchmarks that print figures for this machine")
    b.add_argument("what", choices=("core",))
    b.add_argument("--quick", action="store_true", help="shorter runs (for CI smoke)")
    b.set_defaults(func=_cmd_bench)

    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ScenarioError as exc:
        print(f"swarm-sitl: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("swarm-sitl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

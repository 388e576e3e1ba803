"""`swarm-sitl run`, `compare`, `sweep` and `scenarios`: flights in one process.

The whole fleet is simulated in this process (swarm_sitl/runner.py), with the
same onboard stack the vehicle processes run; no sockets are opened.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from swarm_sitl import cli_args as ca
from swarm_sitl import cli_types as ct
from swarm_sitl.cli_args import Subparsers
from swarm_sitl.cli_checks import out_dir
from swarm_sitl.cli_types import InputError

_RUN_FIGURES = (
    "avoidance_time_s",
    "max_avoidance_speed_mps",
    "max_tracking_error_m",
    "min_separation_m",
    "min_obstacle_clearance_m",
    "collisions",
    "safety_violations",
    "filter_active_s",
    "stuck_s",
    "completed",
    "sim_time_s",
    "wall_time_s",
)


def add_run(sub: Subparsers) -> None:
    r = sub.add_parser("run", help="simulate a scenario in one process and write results")
    r.add_argument("scenario", help="built-in name (paper-static, paper-dynamic) or .toml path")
    ca.add_method_arg(r)
    r.add_argument("--out", help="output folder (default runs/SCENARIO-METHOD)")
    r.add_argument("--duration", type=ct.duration, help="override the scenario's duration [s]")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    ca.add_safety_arg(r)
    r.set_defaults(func=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from swarm_sitl.runner import run_one

    out = out_dir(args.out, Path("runs") / f"{Path(args.scenario).stem}-{args.method}")
    m = run_one(
        args.scenario,
        args.method,
        out,
        duration_s=args.duration,
        plots=not args.no_plots,
        progress=not args.quiet,
        safety=args.safety,
    )
    con = Console()
    filt = "safety filter on" if args.safety else "safety filter off"
    con.print(f"[bold]{m['scenario']}[/] ({args.method}, {filt}) -> {out}")
    for key in _RUN_FIGURES:
        v = m[key]
        con.print(f"  {key:26s} {v:.3f}" if isinstance(v, float) else f"  {key:26s} {v}")
    return 0


def add_compare(sub: Subparsers) -> None:
    c = sub.add_parser("compare", help="run both methods; Table 2/3 beside the paper's")
    c.add_argument("scenario")
    c.add_argument("--out", help="output folder (default runs/SCENARIO-compare)")
    c.add_argument("--no-plots", action="store_true")
    ca.add_safety_arg(
        c,
        "on: three rows (the paper's law, the law with the safety filter, APF); off: the "
        "paper's two",
    )
    c.set_defaults(func=_cmd_compare)


def _cmd_compare(args: argparse.Namespace) -> int:
    from swarm_sitl.runner import compare

    out = out_dir(args.out, Path("runs") / f"{Path(args.scenario).stem}-compare")
    compare(args.scenario, out, plots=not args.no_plots, safety=args.safety)
    print(f"comparison written to {out}/comparison.md")
    return 0


def add_sweep(sub: Subparsers) -> None:
    sw = sub.add_parser("sweep", help="fly N random worlds in parallel and measure them")
    sw.add_argument(
        "--worlds", type=ct.world_count, default=200, help="how many worlds (default 200)"
    )
    sw.add_argument("--seed", type=ct.seed, default=1, help="the worlds' seed (default 1)")
    ca.add_method_arg(sw)
    ca.add_safety_arg(sw)
    sw.add_argument(
        "--workers", type=ct.worker_count, help="processes of the local pool (default: every core)"
    )
    sw.add_argument(
        "--scheduler",
        metavar="tcp://HOST:8786",
        help="a Dask scheduler to run the worlds on (pip install 'swarm-sitl[dask]')",
    )
    sw.add_argument("--out", help="output folder (default runs/sweep-SEED-METHOD-safety)")
    sw.add_argument(
        "--duration", type=ct.duration, help="fly each world at most this long [s] (a smoke run)"
    )
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from swarm_sitl.sweep import run_sweep

    tag = f"sweep-{args.seed}-{args.method}-{'on' if args.safety else 'off'}"
    out = Path(args.out) if args.out else Path("runs") / tag
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "inproc://")):
        raise InputError(
            f"--scheduler must be an address like tcp://HOST:8786, got {args.scheduler!r}"
        )
    try:
        run_sweep(
            args.worlds,
            args.seed,
            out,
            method=args.method,
            safety=args.safety,
            duration_s=args.duration,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.quiet,
        )
    except (RuntimeError, OSError) as exc:
        raise InputError(str(exc)) from None
    print(f"sweep written to {out}/ (sweep.json, sweep.csv, summary.md, worlds/)")
    return 0


def add_scenarios(sub: Subparsers) -> None:
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from world.scenario import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        scn = load_scenario(name)
        print(
            f"{name:16s} {scn.n_vehicles} vehicles, {len(scn.obstacles)} obstacles, "
            f"{scn.duration_s:.0f} s  {scn.description}"
        )
    return 0

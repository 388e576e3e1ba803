"""`swarm-sitl launch SCENARIO`: the ground station and one process per vehicle.

Each vehicle is `swarm-sitl vehicle --id I ...` in its own process group; the
ground station is `swarm-sitl gcs ...`. Before any child starts, every port
the run binds is checked (swarm_sitl/port_check.py): a taken one is named, with
its holder, in one line (exit status 2). The launcher then waits for the
ground station to finish the mission, and says what becomes of every child
that ends before it (which one, the signal or exit status, the mission time,
read from the station's DIR/station.json: gcs/status.py):

- a vehicle: reported, and the mission goes on (the ground station marks it
  lost); if every vehicle is gone, the launch stops (exit status 1);
- the ground station, unless it exits 0 with its results written (a signal,
  an error, or an exit without results): in real time the
  vehicles are left to their own failsafes (in formation flight: Hold, then
  Land, then disarm) while the launcher listens on the station's MAVLink port
  (swarm_sitl/ground_watch.py, which also goes on writing their tlogs); once
  every vehicle is on the ground and disarmed, or after the failsafes' time
  (about 72 s of vehicle time), they are stopped. In lockstep their clock
  stopped with the station and they are stopped at once.

Ctrl-C or SIGTERM stops every child within 5 s (SIGTERM to each group, then
SIGKILL), leaving no process behind. EXIT_STATUS_TEXT below is the rule for
the exit status (also in `swarm-sitl launch --help`).

The ground station serves the browser view (gcs/web/view.py) on 127.0.0.1:8080
unless `--no-web`; with `--keep-open` it keeps the vehicles, links and view
running after the mission (results written) until Ctrl-C.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

from gcs.status import STATUS_FILE, StationStatus, read_status
from protocol.ports import PortPlan
from protocol.signing import load_key
from swarm_sitl.cli_checks import checked_plan, out_dir
from swarm_sitl.ground_watch import GroundWatch, failsafe_wait_s
from swarm_sitl.port_check import check_free, launch_ports
from swarm_sitl.procs import Child, ChildSpec, StopRequested, Supervisor, install_signal_handlers
from world.scenario import Scenario, load_scenario

EXIT_STATUS_TEXT = (
    "Exit status: 0 only when the mission completed and its results were written "
    "(a vehicle lost on the way does not change that; Ctrl-C or SIGTERM after the "
    "results, as with --keep-open, neither); otherwise the ground station's (128 + N "
    "when signal N ended it; 1 if it ended without writing results), 1 when every "
    "vehicle has exited, 130 after Ctrl-C, 143 after SIGTERM, 2 for a start-up "
    "mistake (a value out of range, a port in use, an unreadable key or scenario)."
)


def exit_words(code: int) -> str:
    """A child's return code in words: "killed by SIGKILL", "exited with status 1"."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with status {code}"


def shell_status(code: int) -> int:
    """A return code as a shell reports it: 128 + N for signal N."""
    return 128 - code if code < 0 else code


def when(st: StationStatus | None, duration_s: float, mono_s: float | None = None) -> str:
    """When, in mission terms, something happened at CLOCK_MONOTONIC `mono_s` (now)."""
    if st is None or st.phase == "starting":
        return "before the mission started"
    if st.phase in ("done", "keep-open"):
        return "after the results were written"
    if st.phase == "results":
        return "while the results were written"
    t = st.mission_time_at(time.monotonic() if mono_s is None else mono_s)
    if t is None:
        return "before the mission started"
    note = "" if st.mission_t0_mono_s is not None else " (its last report)"
    if t > duration_s:
        return f"after the {duration_s:g} s mission, while landing (mission t = {t:.1f} s)"
    return f"at mission t = {t:.1f} s{note}"


def _say(text: str) -> None:
    print(f"launch: {text}", file=sys.stderr, flush=True)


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
    api_unsigned_loopback: bool = False,
    safety: bool = True,
) -> int:
    """web_args: the ground station's web flags (--web-host, --web-port, --no-web,
    --keep-open), passed on as they are. signing_key_file: --signing-key for
    the ground station and every vehicle (`api_unsigned_loopback`: the vehicles'
    --api-unsigned-loopback). link_args: the vehicles' impairment flags
    (--link-loss, --link-delay-ms), with --link-seed link_seed + id.
    swarm_sitl.cli_types.InputError (exit status 2) for a start-up mistake, before
    any child starts."""
    scn = load_scenario(scenario)
    plan = checked_plan(PortPlan(port_offset), scn.n_vehicles)
    check_free(launch_ports(plan, scn.n_vehicles), "launch", (plan, scn.n_vehicles))
    out = out_dir(str(out), out)
    status_path = out / STATUS_FILE
    status_path.unlink(missing_ok=True)  # an earlier run's
    fleet = fleet or f"fleet{port_offset}"
    common = ["--port-offset", str(port_offset), "--fleet", fleet, "--clock", clock]
    common += ["--speed", repr(speed)]
    if signing_key_file is not None:
        common += ["--signing-key", str(signing_key_file)]
    vehicle_args = ["--api-unsigned-loopback"] if api_unsigned_loopback else []
    if link_args:
        vehicle_args += link_args
    gcs_argv = [*cli_command(), "gcs", str(scn.source), "--method", method, "--out", str(out)]
    gcs_argv += ["--safety", "on" if safety else "off"]
    gcs_argv += [*common, *(web_args or [])]
    run = _Run(scn, plan, clock, speed, out, signing_key_file)
    with Supervisor() as sup, install_signal_handlers(sup):
        try:
            gcs = sup.start(ChildSpec("gcs", gcs_argv))
            for i in range(1, scn.n_vehicles + 1):
                seed = ["--link-seed", str(link_seed + i)] if link_args else []
                argv = [*_vehicle_argv(scn, i), *common, *vehicle_args, *seed]
                sup.start(ChildSpec(f"vehicle-{i}", argv, log_path=out / "logs" / f"vehicle-{i}.log"))
            return run.supervise(sup, gcs)
        except StopRequested as stop:
            _say("stopping all processes")
            st = read_status(status_path)
            return 0 if st is not None and st.results_written else 128 + stop.signum


def _vehicle_argv(scn: Scenario, i: int) -> list[str]:
    """`swarm-sitl vehicle` for vehicle i of the scenario: its start and the
    fleet's geodetic origin ("=" forms: a negative number is not an option)."""
    pos = scn.initial_enu_m[i - 1]
    home = (scn.home.lat_deg, scn.home.lon_deg, scn.home.alt_m)
    return [
        *cli_command(),
        "vehicle",
        "--id",
        str(i),
        "--start=" + ",".join(repr(c) for c in pos),
        # the fleet's geodetic origin, so the vehicles' positions and a .plan
        # route drawn in QGroundControl share one frame
        "--home=" + ",".join(repr(c) for c in home),
    ]


class _Run:
    """One launch's watch over its children (the rules in the module docstring)."""

    def __init__(
        self,
        scn: Scenario,
        plan: PortPlan,
        clock: str,
        speed: float,
        out: Path,
        signing_key_file: Path | None,
    ) -> None:
        self.scn, self.plan, self.clock, self.speed, self.out = scn, plan, clock, speed, out
        self.key_file = signing_key_file
        self.status_path = out / STATUS_FILE

    def _status(self) -> StationStatus | None:
        return read_status(self.status_path)

    def _when(self) -> str:
        return when(self._status(), self.scn.duration_s)

    def supervise(self, sup: Supervisor, gcs: Child) -> int:
        vehicles_left = self.scn.n_vehicles
        while gcs.running:
            for name, code in sup.wait_any(0.5):
                if name == "gcs":
                    continue
                vehicles_left -= 1
                what = f"{name.replace('-', ' ')} {exit_words(code)} {self._when()}"
                if vehicles_left == 0:
                    _say(f"{what}; every vehicle has exited: stopping")
                    return 1
                # a vehicle that dies is a fault the ground station handles
                # (it marks it lost and flies on with the others)
                _say(f"{what}; the ground station carries on with {vehicles_left} vehicles")
        return self.after_station(sup, gcs)

    def after_station(self, sup: Supervisor, gcs: Child) -> int:
        code = gcs.returncode
        assert code is not None
        st = self._status()
        if code == 0 and st is not None and st.results_written:
            return 0
        status = shell_status(code) if code != 0 else 1
        what = f"gcs {exit_words(code)} {self._when()}"
        if code == 0:
            what += " without writing the results"
        live = [c for c in sup.children if c.name != "gcs" and c.running]
        if not live:
            _say(f"{what}; no vehicle is left")
            return status
        if self.clock == "lockstep":
            _say(f"{what}; in lockstep the vehicles' clock stopped with it: stopping them")
            return status
        wait_s = failsafe_wait_s() / self.speed
        _say(
            f"{what}; vehicles continue on their failsafes (hold, land, disarm) "
            f"for up to {wait_s:.0f} s"
        )
        self.watch_down(sup, [int(c.name.split("-")[1]) for c in live], st, wait_s)
        return status

    def watch_down(
        self, sup: Supervisor, vids: list[int], st: StationStatus | None, wait_s: float
    ) -> None:
        """Until every vehicle in `vids` is down (or has ended), or `wait_s` passed."""
        t_end = time.monotonic()
        deadline = t_end + wait_s

        def at() -> str:
            now = time.monotonic()
            t = st.mission_time_at(now) if st is not None and st.mission_t0_mono_s else None
            if t is not None:
                return f"at mission t = {t:.1f} s"
            return f"{now - t_end:.1f} s after the ground station's end"

        key = load_key(self.key_file) if self.key_file is not None else None
        try:
            watch = GroundWatch(self.plan, self.scn.n_vehicles, key, self.out / "tlogs")
        except OSError as exc:
            _say(
                f"cannot listen on UDP port {self.plan.gcs_port} ({exc.strerror}) to see the "
                "vehicles land; stopping them"
            )
            return
        pending = set(vids)
        try:
            while pending:
                watch.poll(0.1)
                sup.raise_if_stop_requested()
                for name, code in sup.poll():
                    vid = int(name.split("-")[1])
                    pending.discard(vid)
                    _say(f"vehicle {vid} {exit_words(code)} {at()}")
                for vid in sorted(pending):
                    if watch.down(vid):
                        pending.discard(vid)
                        flew = watch.seen[vid].flew
                        how = "landed and disarmed" if flew else "disarmed on the ground"
                        _say(f"vehicle {vid} {how} {at()}")
                if time.monotonic() > deadline:
                    for vid in sorted(pending):
                        _say(
                            f"vehicle {vid} not down after {wait_s:.0f} s ({watch.describe(vid)}): stopping it"
                        )
                    return
        finally:
            watch.close()

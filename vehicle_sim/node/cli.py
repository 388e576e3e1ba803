"""`swarm-sitl vehicle --id I`: one vehicle process from its start to its stop
line: the signals that stop it, its links opened (vehicle_sim.node.process),
its clock run (vehicle_sim.node.clocks), and what it says on the way."""

from __future__ import annotations

import errno
import signal

from protocol import frames
from protocol.impair import Impairment
from protocol.ports import PortPlan
from protocol.session import use_single_worker_runtime
from vehicle_sim.node.clocks import run_lockstep, run_realtime
from vehicle_sim.node.process import VehicleProcess


def run_vehicle_cli(
    vid: int,
    plan: PortPlan,
    fleet: str | None,
    clock_mode: str,
    speed: float,
    home: frames.Home,
    start_enu_m: tuple[float, float, float],
    signing_key: bytes | None = None,
    impairment: Impairment | None = None,
    api_accepts_unsigned: bool = False,
    safety: bool | None = None,
) -> int:
    """Run one vehicle until SIGTERM/SIGINT. A port already in use raises the
    OSError (the command line names the port and its holder)."""
    stop = {"flag": False}

    def on_signal(signum: int, frame: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    # a vehicle's zenoh traffic is light: one worker thread, not seven (a
    # fleet of processes on two cores holds real time this way)
    use_single_worker_runtime()
    try:
        proc = VehicleProcess.open(
            vid,
            plan,
            fleet=fleet,
            home=home,
            start_enu_m=start_enu_m,
            lockstep=clock_mode == "lockstep",
            should_stop=lambda: stop["flag"],
            signing_key=signing_key,
            impairment=impairment,
            api_accepts_unsigned=api_accepts_unsigned,
            safety=safety,
        )
    except Exception as exc:  # zenoh refused, or stopped while waiting for the router
        if stop["flag"]:
            return 0
        if isinstance(exc, OSError) and exc.errno == errno.EADDRINUSE:
            raise
        print(f"vehicle {vid}: cannot start: {exc}", flush=True)
        return 1
    _print_start(vid, plan, fleet, clock_mode, signing_key, impairment, api_accepts_unsigned)
    try:
        if clock_mode == "lockstep":
            run_lockstep(proc, lambda: stop["flag"])
        else:
            run_realtime(proc, speed, lambda: stop["flag"])
    finally:
        proc.close()
        _print_stop(proc, signing_key, api_accepts_unsigned)
    return 0


def _print_start(
    vid: int,
    plan: PortPlan,
    fleet: str | None,
    clock_mode: str,
    signing_key: bytes | None,
    impairment: Impairment | None,
    api_accepts_unsigned: bool,
) -> None:
    """The start lines: where each link sends, signing, impaired reception."""
    api_host, api = plan.vehicle_api_remote(vid)
    gcs_host, gcs_port = plan.vehicle_gcs_remote(vid)
    print(  # where each link sends: --api-host and --gcs-host, not --host
        f"vehicle {vid}: MAVLink 2 API link -> udp {api_host}:{api} (MAVSDK: {plan.mavsdk_url(vid)}), "
        f"ground-station link -> udp {gcs_host}:{gcs_port}"
        + (f", zenoh {plan.zenoh_endpoint} fleet {fleet!r} ({clock_mode})" if fleet else ""),
        flush=True,
    )
    if signing_key is not None and api_accepts_unsigned:
        print(
            f"vehicle {vid}: MAVLink 2 signing required on the ground-station link; the API "
            f"link (loopback) also takes unsigned messages (--api-unsigned-loopback)",
            flush=True,
        )
    elif signing_key is not None:
        print(f"vehicle {vid}: MAVLink 2 signing required on both links", flush=True)
    if impairment is not None and impairment.active:
        print(
            f"vehicle {vid}: impaired reception (zenoh and both links): loss {impairment.loss:.0%}, "
            f"delay {impairment.delay_s * 1000.0:g} ms, seed {impairment.seed}",
            flush=True,
        )


def _print_stop(
    proc: VehicleProcess, signing_key: bytes | None, api_accepts_unsigned: bool
) -> None:
    """The stop line: the clock's worst lag and every input refused or dropped."""
    vid = proc.vid
    rejected = dict(proc.fleet_link.inbox.rejected) if proc.fleet_link else {}
    print(
        f"vehicle {vid}: stopped at t = {proc.t_s:.2f} s (worst clock lag "
        f"{proc.max_lag_s * 1000.0:.0f} ms at t = {proc.max_lag_at_s:.2f} s); "
        f"rejected payloads {rejected}; ignored MAVLink for "
        f"other systems {proc.ignored_other_target}; dropped input {proc.faults.as_dict()}"
        + (f"; signing rejections {proc.signing_rejections()}" if signing_key else "")
        + (
            f"; unsigned accepted on the API link {proc.links[0].link.unsigned_accepted}"
            if signing_key and api_accepts_unsigned
            else ""
        )
        + _impairment_summary(proc.impairments),
        flush=True,
    )


def _impairment_summary(impairments: list[Impairment | None]) -> str:
    """The stop line's tail: messages dropped of those received, per input."""
    if all(imp is None for imp in impairments):
        return ""
    parts = [
        f"{name} {imp.dropped}/{imp.dropped + imp.passed}"
        for name, imp in zip(("zenoh", "api", "gcs"), impairments, strict=True)
        if imp is not None
    ]
    return "; impairment dropped " + ", ".join(parts)

"""The two clocks that drive a vehicle process (vehicle_sim.node.process).

- Lockstep (`run_lockstep`): the ground station's ClockTick k starts tick k,
  stepped on zenoh's subscriber thread as it arrives; the vehicle's state of
  tick k + 1 reports it done.
- Real time (`run_realtime`): ticks follow the wall clock, scaled by `speed`;
  the loop wakes when REALTIME_WAKE_TICKS ticks are due and catches up in
  simulated time when the OS wakes it late instead of dropping steps. The
  leader and neighbour messages are brought to the estimated mission time, the
  leader failsafe watches their arrival, and once a second the vehicle reports
  its zenoh latency and clock lag.

The loops are functions of the process (vehicle_sim.node.process): what a tick
does (MAVLink in and out: vehicle_sim.node.mavlink_side; the step and the
publication: the process) is theirs; every clock, sleep and CPU reading is
the process's own (injected).
"""

from __future__ import annotations

import gc
import math
import select
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from protocol import payloads
from protocol.mavlink import mavlink2
from vehicle_sim.autopilot import events, failsafe, telemetry
from vehicle_sim.autopilot.modes import Mode
from vehicle_sim.formation.law import AgentState, LeaderState
from vehicle_sim.node.mavlink_side import announce, handle_mavlink, send_telemetry

if TYPE_CHECKING:
    from vehicle_sim.node.fleet_link import FleetLink
    from vehicle_sim.node.process import VehicleProcess
    from vehicle_sim.onboard import FormationInputs

m = mavlink2

REALTIME_WAKE_TICKS = 2
"""Real time: the loop wakes when this many control ticks are due and steps
them back to back (50 Hz wake-ups for the 100 Hz control loop): half the
context switches of a wake-up per tick, which a large fleet on two cores
feels; the simulated clock and every rate are unchanged, a tick runs at most
10 ms late."""

REALTIME_STATE_TICKS = 4
"""Real time: a vehicle publishes its state every this many control ticks
(25 Hz). Its neighbours bring each state to their own time (a state is a
stamped linear motion sample), so 40 ms between samples puts an agent at most
4 mm off its extrapolated line (a t^2 / 2 at the formation law's 5 m/s^2
limit). What the rate saves is the fleet's zenoh traffic: every state is one
wake-up of the router, of the ground station and of each out-neighbour. At 24
vehicles, 25 Hz instead of 50 Hz left the machine 10 to 17 % idle instead of 3
to 5 %, with worst clock lags of 40 and 119 ms instead of 223 and 787 ms (two
runs each, interleaved). Lockstep publishes every tick (its state is the tick
report)."""


def run_lockstep(v: VehicleProcess, should_stop: Callable[[], bool]) -> None:
    """Step once per ClockTick, on zenoh's thread as the tick arrives.

    Stepping in the subscriber's callback saves, per tick, the hand-over to
    this thread (a wake-up through the mailbox's pipe, select() and the GIL
    changing hands): about 15 % of a lockstep tick on two cores. One lock
    makes the callback and this thread (MAVLink between ticks, the wall-clock
    heartbeat) take turns, so the vehicle is only ever touched by one."""
    _freeze_startup_heap()
    fl = v.fleet_link
    assert fl is not None, "lockstep needs a fleet link"
    lock = threading.Lock()

    def on_tick(data: bytes) -> None:
        try:
            tick = payloads.decode(data, payloads.ClockTick)
        except payloads.PayloadError:
            tick = None
        with lock:
            if fl.on_tick is None:  # stopping: the links are about to close
                return
            if tick is None:
                fl.inbox.rejected["tick"] += 1
                return
            fl.inbox.ticks.append(tick)
            try:
                _run_due_ticks(v, fl)
            except Exception as exc:  # on zenoh's thread: say so, never vanish
                v.faults.failed("ClockTick", exc)

    with lock:
        v.publish_state()
    fl.on_tick = on_tick
    last_beat = last_state = -1e9
    try:
        while not should_stop():
            with lock:
                handle_mavlink(v)
                fl.poll()
                _run_due_ticks(v, fl)
                # the link stays alive on the wall clock too, ticking or not (a
                # slow lockstep or a MAVLink flood must not starve the heartbeat;
                # not part of the recorded stream)
                now = v.clock()
                if now - last_beat >= 1.0:
                    beat = telemetry.heartbeat(v.ap)
                    for ls in v.links:
                        ls.link.send(beat)
                    last_beat = now
                # until the first tick, the initial state for late subscribers
                if v.tick == 0 and now - last_state >= 0.1:
                    v.publish_state()
                    last_state = now
            select.select(v.fds(), [], [], 0.1)
    finally:
        with lock:  # a tick being stepped finishes before the links close
            fl.on_tick = None

def _run_due_ticks(v: VehicleProcess, fl: FleetLink) -> None:
    """Step every tick that is due, in order (the caller holds the lock)."""
    while True:
        tick_msg = next((t for t in fl.inbox.ticks if t.tick == v.tick), None)
        fl.inbox.ticks = [t for t in fl.inbox.ticks if t.tick > v.tick]
        if tick_msg is None:
            return
        handle_mavlink(v)  # commands sent before this tick apply to it
        fl.poll()
        leader = _leader(tick_msg.leader)
        others = [pos for vid, pos, _ in sorted(tick_msg.agents) if vid != v.vid]
        others_vel = [vel for vid, _, vel in sorted(tick_msg.agents) if vid != v.vid]
        agents = {vid: AgentState(pos, vel) for vid, pos, vel in tick_msg.agents}
        send_telemetry(v)
        v.step(v.inputs(leader, others, agents, others_vel, frozenset(tick_msg.trapped)))
        v.publish_state()  # tick k + 1: also the report that tick k is done

def run_realtime(
    v: VehicleProcess, speed: float, should_stop: Callable[[], bool], duration_s: float = math.inf
) -> None:
    dt = v.params.rates.control_dt_s
    _freeze_startup_heap()
    t0 = v.clock()
    while v.t_s < duration_s and not should_stop():
        target = (v.clock() - t0) * speed
        n = 0
        while v.t_s + dt <= target + 1e-9 and n < 50:  # catch up, bounded per wake-up
            if _in_mission(v):  # the mission's lag, not start-up's or landing's
                lag_s = target - v.t_s - dt
                if lag_s > v.max_lag_s:
                    v.max_lag_s, v.max_lag_at_s = lag_s, v.t_s
                if v.mission_cpu_start is None:
                    v.mission_cpu_start = (v.cpu_clock(), v.clock())
            if n == 0:  # what arrived since the last wake-up, once per wake-up
                handle_mavlink(v)
                if v.fleet_link is not None:
                    v.fleet_link.poll()
            inputs = None
            if v.fleet_link is not None:
                inputs = _realtime_inputs(v, v.fleet_link)
                _leader_failsafe(v)
            send_telemetry(v)
            v.step(inputs)
            if v.tick % REALTIME_STATE_TICKS == 0:
                v.publish_state()
            # once a second, each vehicle at its own phase: a fleet whose
            # clocks run together must not do its periodic work in one tick
            if v.fleet_link is not None and v.tick % 100 == v.phase(100):
                for msg in realtime_report(v):
                    for ls in v.links:
                        ls.link.send(msg)
            n += 1
        due_s = v.t_s + REALTIME_WAKE_TICKS * dt
        wait = max(0.0, (due_s - (v.clock() - t0) * speed) / speed)
        if wait > 0:
            # sleep until REALTIME_WAKE_TICKS ticks are due rather than wake on
            # every datagram: what arrived meanwhile is taken in then
            # (commands within 20 ms, zenoh data is stamped and extrapolated),
            # and a large fleet on few cores costs one wake-up per 20 ms and
            # vehicle
            v.sleep(min(wait, 0.05))

def _in_mission(v: VehicleProcess) -> bool:
    """Armed, with a mission clock, and within the scenario's duration."""
    fl = v.fleet_link
    scn = fl.inbox.scenario if fl is not None else None
    return (
        v.ap.armed
        and scn is not None
        and v.mission_offset_s is not None
        and 0.0 <= v.world_t_s <= scn.duration_s
    )

def _leader_failsafe(v: VehicleProcess) -> None:
    """Hold, then land, when the leader stops (vehicle_sim.autopilot.failsafe)."""
    if v.ap.mode == Mode.FORMATION and v.formation_since_s == -math.inf:
        v.formation_since_s = v.t_s
    elif v.ap.mode != Mode.FORMATION:
        v.formation_since_s = -math.inf
    age_s = v.t_s - max(v.last_leader_arrival_s, v.formation_since_s)
    before = v.ap
    v.ap, v.leader_watch, note = failsafe.leader_failsafe(
        v.ap,
        v.state.vehicle.body,
        v.leader_watch,
        age_s,
        v.t_s,
        v.tunables().autopilot,
    )
    if note is not None:
        announce(v, events.Event(events.Severity.CRITICAL, note))
        if v.ap.mode != before.mode:
            v.formation_since_s = -math.inf

def _realtime_inputs(v: VehicleProcess, fl: FleetLink) -> FormationInputs | None:
    """The latest leader, neighbour and proximity data, brought to the
    estimated mission time (each message is a linear motion sample)."""
    for arrived_mono_s, ls in fl.inbox.leader_arrivals:
        v.last_leader_arrival_s = v.t_s
        if ls.t_s < v.last_leader_mission_t_s - 1.0:
            v.mission_offset_s = None  # a new mission clock (a restarted station)
        v.last_leader_mission_t_s = ls.t_s
        # mission time - own time, at least as large as any single arrival shows
        cand = ls.t_s - v.t_s
        if v.mission_offset_s is None or cand > v.mission_offset_s:
            v.mission_offset_s = cand
        if ls.sent_mono_s > 0.0:  # zenoh transport latency (same host, same clock)
            v.leader_latency_ms.append((arrived_mono_s - ls.sent_mono_s) * 1000.0)
    fl.inbox.leader_arrivals.clear()
    if fl.inbox.leader is None:
        return None  # no leader yet: the autopilot holds
    t = v.world_t_s
    ls = fl.inbox.leader
    d = t - ls.t_s
    # unrolled (every tick): p + v d + a d^2 / 2 and v + a d per axis
    (px, py, pz), (vx, vy, vz) = ls.pos_enu_m, ls.vel_enu_mps
    ax, ay, az = ls.acc_enu_mps2
    leader = LeaderState(
        (
            px + vx * d + 0.5 * ax * d * d,
            py + vy * d + 0.5 * ay * d * d,
            pz + vz * d + 0.5 * az * d * d,
        ),
        (vx + ax * d, vy + ay * d, vz + az * d),
        ls.acc_enu_mps2,
    )
    prox = fl.inbox.proximity
    if v.others_cache[0] is not prox:  # once per proximity message
        got = sorted(prox.positions) if prox is not None else []
        vel = dict(prox.velocities) if prox is not None else {}
        v.others_cache = (
            prox,
            [pos for vid, pos in got if vid != v.vid],
            [vel.get(vid, (0.0, 0.0, 0.0)) for vid, _ in got if vid != v.vid],
        )
    others = v.others_cache[1]
    if prox is not None and prox.velocities:  # brought to this tick, as the leader
        dp = t - prox.t_s
        others = [
            (p[0] + v[0] * dp, p[1] + v[1] * dp, p[2] + v[2] * dp)
            for p, v in zip(others, v.others_cache[2], strict=True)
        ]
    agents = {}
    trapped = set()
    timeout_s = v.tunables().autopilot.neighbour_timeout_s
    for j, st in fl.inbox.latest_neighbour.items():
        dj = t - st.t_s
        if dj > timeout_s:
            continue  # a lost neighbour leaves the consensus term
        if st.trapped:
            trapped.add(j)
        (qx, qy, qz), (ux, uy, uz) = st.agent_pos_enu_m, st.agent_vel_enu_mps
        agents[j] = AgentState((qx + ux * dj, qy + uy * dj, qz + uz * dj), st.agent_vel_enu_mps)
    return v.inputs(leader, others, agents, v.others_cache[2], frozenset(trapped))

def realtime_report(v: VehicleProcess) -> Any:
    """Leader latency (p50, p99), worst clock lag and the process's CPU share
    since the mission started (percent of one core, every thread; NaN
    before), as NAMED_VALUE_FLOATs."""
    t_ms = round(v.t_s * 1000.0)
    if v.leader_latency_ms:  # numpy: sorting 20,000 floats in Python took ~3 ms
        lat = np.fromiter(v.leader_latency_ms, float, len(v.leader_latency_ms))
        p50, p99 = (float(x) for x in np.quantile(lat, (0.5, 0.99), method="lower"))
    else:
        p50 = p99 = math.nan
    return [
        m.MAVLink_named_value_float_message(t_ms, b"LDR_P50", p50),
        m.MAVLink_named_value_float_message(t_ms, b"LDR_P99", p99),
        m.MAVLink_named_value_float_message(t_ms, b"LAG_MAX", v.max_lag_s * 1000.0),
        m.MAVLink_named_value_float_message(t_ms, b"CPU_PCT", _mission_cpu_pct(v)),
    ]

def _mission_cpu_pct(v: VehicleProcess) -> float:
    start = v.mission_cpu_start
    if start is None:
        return math.nan
    wall_s = v.clock() - start[1]
    if wall_s < 0.5:  # too short a window to say
        return math.nan
    return 100.0 * (v.cpu_clock() - start[0]) / wall_s


def _freeze_startup_heap() -> None:
    """Move the start-up heap (numpy, scipy, trimesh, zenoh: about half a million
    objects) out of the collector's reach: a full collection of it took tens of
    ms, in every vehicle at about the same moment (a fleet-wide clock stall)."""
    gc.collect()
    gc.freeze()


def _leader(ls: payloads.LeaderState) -> LeaderState:
    return LeaderState(ls.pos_enu_m, ls.vel_enu_mps, ls.acc_enu_mps2)

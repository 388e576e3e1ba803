"""The ground station's two missions, flown on its state (gcs.station):

- lockstep (`fly_lockstep`): tick k is published only when every vehicle has
  reported tick k-1; the fleet lands after the recorded mission;
- real time (`fly_realtime`): the mission clock runs on the station's clock
  (scaled by `speed`); the leader goes out at 50 Hz and the proximity feed at
  25 Hz of mission time, then the fleet lands.

Every clock, sleep and wait is the station's own (injected), so both loops run
on a fake clock in a test.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from gcs import host
from gcs.station import (
    LANDING_TIMEOUT_S,
    SETTLED_TICK,
    START_RETRY_S,
    TICK_TIMEOUT_S,
    StationError,
    freeze_startup_heap,
)
from protocol import payloads
from protocol.mavlink import FORMATION_MODE
from protocol.mavlink import mavlink2 as m

if TYPE_CHECKING:
    from gcs.station import GroundStation


def fly_lockstep(gs: GroundStation, progress: Callable[[float], None] | None = None) -> None:
    """The lockstep mission: start the fleet, tick it through the scenario,
    wait for the last telemetry, land it (not recorded)."""
    freeze_startup_heap()
    scn = gs.scenario
    n = scn.n_vehicles
    dt = scn.vehicle.rates.control_dt_s
    n_ticks = round(scn.duration_s / dt)
    t0 = gs.wall()
    start_fleet(gs, lambda v: 0 in gs.states.get(v, {}))
    t1 = gs.wall()
    gs.log(
        f"gcs: {n} vehicles armed in formation mode ({t1 - t0:.1f} s); "
        f"lockstep for {scn.duration_s:.0f} s"
    )
    for k in range(n_ticks + 1):
        if gs.web is not None:
            gs.web.between_ticks()
        tick(gs, k)
        if progress is not None and k % 100 == 0:
            progress(k * dt)
    # let the last telemetry arrive
    end_ms = round(n_ticks * dt * 1000)
    gs._wait(
        lambda: all(end_ms in gs.recorder.pos[v] for v in gs.active()),
        10.0,
        "the last telemetry",
    )
    gs.recorded_until_ms = end_ms
    t2 = gs.wall()
    # land everyone (not recorded): keep ticking until all have disarmed
    gs._land_all()
    k = n_ticks + 1
    limit = k + round(LANDING_TIMEOUT_S / dt)
    while k < limit and bool(gs._armed()):
        if gs.web is not None:
            gs.web.between_ticks()
        tick(gs, k)
        k += 1
    gs.landed = not bool(gs._armed())
    gs.phase_wall_s = {
        "start": t1 - t0,
        "mission": t2 - t1,
        "landing": gs.wall() - t2,
    }


def fly_realtime(
    gs: GroundStation, speed: float = 1.0, progress: Callable[[float], None] | None = None
) -> None:
    """Real time: the mission clock runs on the wall clock (scaled by speed);
    the leader goes out at 50 Hz and the proximity feed at 25 Hz of mission
    time."""
    scn = gs.scenario
    n = scn.n_vehicles
    gs.speed = speed
    gs.realtime = True  # nothing is recorded before the mission clock starts
    # the vehicles' states are samples taken once a loop (polled, in a ring
    # of eight per vehicle): no thread of ours wakes per state, where the
    # lockstep loop blocks on each one (Mailbox.wait)
    gs.bus.poll_states(n)
    freeze_startup_heap()

    def start_clock() -> None:
        gs.mission_t0 = gs.clock()
        gs.wall_t0 = gs.clock()
        gs.host_ticks0 = host.cpu_ticks()

    # a vehicle counts once its loop has run a second (SETTLED_TICK ticks)
    # since the world was published: the last ones to start are otherwise
    # still in their slow first ticks (cold code paths), and every vehicle
    # is catching up after parsing the formation data
    start_fleet(gs,
        lambda v: (
            max(gs.states.get(v, ()), default=0) >= gs.world_ticks.get(v, 0) + SETTLED_TICK
        ),
        before_commands=start_clock,
    )
    gs.log(
        f"gcs: {n} vehicles armed in formation mode; real time x{speed:g} for {scn.duration_s:.0f} s"
    )
    next_progress = 0.0
    while gs.mission_time_s() < scn.duration_s:
        # one wake-up per leader period (and a few between): what arrived
        # meanwhile waits in the socket buffers and is taken in in one batch
        until_leader_s = (gs._next_leader_s - gs.mission_time_s()) / speed
        gs.sleep(min(max(until_leader_s, 0.0), 0.01))
        gs.poll()
        if gs.web is not None:
            gs.web.between_ticks()
        for v in gs.states.values():  # memory stays flat
            if len(v) > 4:
                for k in sorted(v)[:-2]:
                    del v[k]
        if progress is not None and gs.mission_time_s() >= next_progress:
            progress(gs.mission_time_s())
            next_progress += 1.0
    gs.recorded_until_ms = round(scn.duration_s * 1000.0)
    assert gs.wall_t0 is not None
    gs.realtime_wall_s = gs.clock() - gs.wall_t0
    gs.host_idle = host.idle_fraction(gs.host_ticks0, host.cpu_ticks())
    gs._land_all()
    deadline = gs.clock() + LANDING_TIMEOUT_S / speed
    while bool(gs._armed()) and gs.clock() < deadline:
        gs.wait_io(gs._fds(), 0.02)
        gs.poll()
    gs.landed = not bool(gs._armed())


def start_fleet(
    gs: GroundStation,
    has_state: Callable[[int], bool],
    before_commands: Callable[[], None] | None = None,
) -> None:
    """Wait for every vehicle (heartbeat, and a state on zenoh that passes
    `has_state`), publish the world, arm all, call `before_commands` (the
    real-time mission clock's start) and start formation flight."""
    n = gs.scenario.n_vehicles
    gs.log(
        f"gcs: waiting for {n} vehicles on udp {gs.plan.gcs_port} and zenoh {gs.plan.zenoh_endpoint}"
    )
    gs._wait(
        lambda: all(v in gs.hub.vehicles for v in range(1, n + 1)), 60.0, "vehicle heartbeats"
    )
    # the world first, while the fleet settles: every vehicle parses the
    # formation data at once (a CPU burst), which must be over, and the
    # vehicles' clocks caught up, before a real-time mission clock starts
    gs.publish_world()
    gs.world_ticks = {v: max(gs.states.get(v, ()), default=0) for v in range(1, n + 1)}
    # a lossy network may lose some of it: it goes out again every
    # WORLD_REPUBLISH_S while the fleet settles (a repeat costs a vehicle a
    # comparison of bytes), so that the fleet holds it when it is armed
    gs._wait(
        lambda: all(has_state(v) for v in range(1, n + 1)),
        60.0,
        "vehicle states on zenoh",
        meanwhile=gs.publish_world,
    )
    # a vehicle arms without the formation data but refuses the formation
    # start (TEMPORARILY_REJECTED) until it holds it, and one armed on the
    # ground disarms by itself after COM_DISARM_PRFLT (10 s): the start
    # retries, arms again a vehicle that disarmed meanwhile, and is patient
    # with a loaded machine
    gs.command_all(m.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), "arm", retry_s=START_RETRY_S)
    # the mission clock starts once the whole fleet holds the formation data
    # and is armed: in real time, a fleet parsing the scenario at once is a
    # CPU burst that must not count against the mission's clock
    if before_commands is not None:
        before_commands()
    main, sub = FORMATION_MODE
    gs.command_all(
        m.MAV_CMD_DO_SET_MODE,
        (float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)),
        "formation start (Formation mode)",
        retry_s=START_RETRY_S,
        rearm=True,
    )


def tick(gs: GroundStation, k: int) -> None:
    """Publish tick k and wait until every vehicle not lost has stepped it (its
    state of tick k + 1 has arrived). A lost vehicle leaves the tick."""
    gs.last_tick = k
    t_k = k * gs.scenario.vehicle.rates.control_dt_s
    ready = [(v, gs.states[v][k]) for v in gs.active() if k in gs.states.get(v, {})]
    agents = tuple((v, st.agent_pos_enu_m, st.agent_vel_enu_mps) for v, st in ready)
    trapped = tuple(v for v, st in ready if st.trapped)
    tick = payloads.ClockTick(
        tick=k, t_s=t_k, leader=gs._leader_payload(t_k), agents=agents, trapped=trapped
    )
    gs.bus.put("tick", tick)
    # the telemetry of the previous tick is parsed while the vehicles step
    # this one, then the wait blocks on zenoh alone (one wake-up per state,
    # no MAVLink polls in between), so the ground station's MAVLink work
    # stays off the lockstep's critical path
    gs.hub.poll()
    gs._check_links()
    active = gs.active()
    deadline = gs.clock() + TICK_TIMEOUT_S
    while not all(k + 1 in gs.states.get(v, {}) for v in active):
        got = gs.bus.wait(0.05)
        if got:
            gs._take_states(got)
            continue
        gs.hub.poll()  # a quiet 50 ms: a vehicle may be gone
        gs._check_links()
        active = gs.active()
        if gs.clock() > deadline:
            raise StationError(
                f"timed out after {TICK_TIMEOUT_S:.0f} s waiting for tick {k} from every vehicle"
            )
    for states in gs.states.values():  # keep memory flat
        states.pop(k - 1, None)

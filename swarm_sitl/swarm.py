"""The whole swarm in one process: every vehicle's `onboard_tick`, synchronously.

At each control tick k (time t_k) every vehicle sees the leader state at t_k and
the agent states of the others at t_k (a snapshot taken before anyone moves),
then all advance to t_{k+1}. That is exactly what the lockstep multi-process
run delivers over zenoh, so the two agree sample for sample.

`SwarmSim` is pure (no files, no clock; its tick is `vehicle_sim.onboard.fleet_tick`,
compiled with the flight core): `simulate` drives it for a scenario and
returns a `Recording` at `record_hz`; writing files is the runner's job.
"""

from __future__ import annotations

import gc
import math
from array import array
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from results.trajectory import Trajectory
from vehicle_sim.autopilot.modes import AutopilotParams, AutopilotState, Mode, initial_autopilot
from vehicle_sim.core.dynamics import landed_state
from vehicle_sim.core.vehicle import initial_vehicle_state
from vehicle_sim.formation.law import AgentState, LeaderState
from vehicle_sim.onboard import (
    OnboardState,
    fleet_tick,
    onboard_config,
)
from vehicle_sim.tick_info import TickInfo, form_avd, merged_infos
from world.scenario import Scenario


def initial_onboard_states(scn: Scenario) -> list[OnboardState]:
    out = []
    for pos, yaw in zip(scn.initial_enu_m, scn.initial_yaw_rad, strict=True):
        body = (
            landed_state(pos, yaw)
            if pos[2] <= 0.0
            else landed_state(pos, yaw)._replace(pos_enu_m=pos, landed=False)
        )
        vs = initial_vehicle_state(body, scn.vehicle)
        out.append(OnboardState(vs, AgentState(body.pos_enu_m, (0.0, 0.0, 0.0))))
    return out


@dataclass
class SwarmSim:
    """N vehicles stepped together; `states[i]` is vehicle i+1."""

    scenario: Scenario
    method: str = "proposed"
    safety: bool = True
    """The safety filter onboard every vehicle (off: the paper's law exactly)."""
    tick: int = 0
    states: list[OnboardState] = field(default_factory=list)
    infos: list[TickInfo] = field(default_factory=list)
    autopilots: list[AutopilotState] = field(default_factory=list)
    ap_params: AutopilotParams = field(default_factory=AutopilotParams)

    def __post_init__(self) -> None:
        self.cfg = onboard_config(self.scenario, self.method, self.safety)
        if not self.states:
            self.states = initial_onboard_states(self.scenario)
        if not self.autopilots:
            # the paper's run: armed and in formation from t = 0 (the formation
            # law itself takes the vehicles off, their slots are at 2 m)
            self.autopilots = [
                initial_autopilot(s.vehicle.body)._replace(armed=True, mode=Mode.FORMATION)
                for s in self.states
            ]
        topo = self.scenario.topology
        self._neigh = [topo.in_neighbours(i) for i in range(topo.size)]

    @property
    def t_s(self) -> float:
        return self.tick * self.cfg.vehicle.rates.control_dt_s

    def leader_at(self, t_s: float) -> LeaderState:
        return self.scenario.leader.at(t_s)

    def step(self) -> None:
        scn = self.scenario
        t = self.t_s
        self.states, self.autopilots, self.infos = fleet_tick(
            self.states,
            self.autopilots,
            t,
            self.leader_at(t),
            scn.schedule.offsets_at(t),
            scn.topology.leader_weights,
            self._neigh,
            scn.obstacles,
            self.cfg,
            self.ap_params,
        )
        self.tick += 1


def _floats() -> array[float]:
    return array("d")


@dataclass
class Recording:
    """The vehicles' samples of a run, flat in sample-major order (sample, vehicle,
    component); `trajectory` makes the typed Trajectory (results.trajectory) of
    them, with the scenario's world at the same times. Flat buffers of floats, not
    lists of tuples: nothing for the cyclic collector to walk, and numpy reads
    them in one copy."""

    t: array[float] = field(default_factory=_floats)
    pos: array[float] = field(default_factory=_floats)
    vel: array[float] = field(default_factory=_floats)
    q: array[float] = field(default_factory=_floats)
    rotor: array[float] = field(default_factory=_floats)
    agent: array[float] = field(default_factory=_floats)
    flags: array[int] = field(default_factory=lambda: array("q"))
    dist_hat: array[float] = field(default_factory=_floats)
    trap_reasons: dict[int, str] = field(default_factory=dict)
    """Vehicle index -> the last reason given for a trap without a full path."""

    def sample(self, sim: SwarmSim, infos: list[TickInfo] | None) -> None:
        self.t.append(sim.t_s)
        for s in sim.states:
            b = s.vehicle.body
            self.pos.extend(b.pos_enu_m)
            self.vel.extend(b.vel_enu_mps)
            self.q.extend(b.q_wxyz)
            self.rotor.extend(b.rotor_radps)
            self.agent.extend(s.agent.pos_enu_m)
            self.dist_hat.extend(s.vehicle.position.dist_hat_mps2)
        self.flags.extend([form_avd(i) for i in infos] if infos else [0] * len(sim.states))
        for k, info in enumerate(infos or ()):
            if info.trap_reason:
                self.trap_reasons[k] = info.trap_reason

    def trajectory(self, scn: Scenario) -> Trajectory:
        n_t, n = len(self.t), scn.n_vehicles

        def arr(buf: array[float], width: int) -> np.ndarray:
            # a copy: a view would lock the buffer against further samples
            return np.frombuffer(buf, dtype=float).reshape(n_t, n, width).copy()

        return Trajectory.build(
            scn,
            np.frombuffer(self.t, dtype=float).copy(),
            range(1, n + 1),
            arr(self.pos, 3),
            arr(self.vel, 3),
            arr(self.q, 4),
            np.frombuffer(self.flags, dtype=np.int64).reshape(n_t, n).copy(),
            arr(self.dist_hat, 3),
            agent_pos_enu_m=arr(self.agent, 3),
            rotor_radps=arr(self.rotor, 4),
        )


def simulate(
    scn: Scenario,
    method: str = "proposed",
    duration_s: float | None = None,
    record_hz: float = 50.0,
    progress: Callable[[float], None] | None = None,
    safety: bool = True,
) -> Recording:
    """Run the scenario from its initial state; sample every 1/record_hz seconds."""
    sim = SwarmSim(scn, method, safety)
    rates = scn.vehicle.rates
    every = round(rates.control_hz / record_hz)
    if every < 1 or not math.isclose(every * record_hz, rates.control_hz):
        raise ValueError("record_hz must divide the control rate")
    n_ticks = round((scn.duration_s if duration_s is None else duration_s) * rates.control_hz)
    rec = Recording()
    rec.sample(sim, None)
    with _no_cycle_collection():
        _fly(sim, rec, n_ticks, every, progress)
    return rec


@contextmanager
def _no_cycle_collection() -> Iterator[None]:
    """The cyclic garbage collector off for a flight: a tick allocates thousands
    of short-lived tuples and makes no reference cycle (a flight with it off
    leaves nothing for gc.collect()), while each of its passes walks the growing
    recording (5 to 10 % of a flight's time)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _fly(
    sim: SwarmSim,
    rec: Recording,
    n_ticks: int,
    every: int,
    progress: Callable[[float], None] | None,
) -> None:
    pending: list[list[TickInfo]] = []
    for k in range(n_ticks):
        sim.step()
        pending.append(sim.infos)
        if (k + 1) % every == 0:
            # a sample at t shows whether any tick since the last sample was avoiding
            merged = merged_infos(pending)
            rec.sample(sim, merged)
            pending = []
            if progress is not None:
                progress(sim.t_s)

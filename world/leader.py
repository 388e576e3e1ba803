"""The virtual leader's trajectory and the schedule of formation offsets (pure).

Leader: per axis, p(t) = start + velocity t + amplitude sin(omega t + phase),
which covers the paper's P0(t) = [0.6 t, sin(0.1 t), 2] with analytic velocity
and acceleration. Offsets: a list of (start time, one offset l_i per vehicle),
applied as a step at each start time (the paper's switch at t = 50 s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from vehicle_sim.core.rotation import Vec3
from vehicle_sim.formation.law import LeaderState


@dataclass(frozen=True)
class LeaderTrajectory:
    start_enu_m: Vec3 = (0.0, 0.0, 2.0)
    velocity_enu_mps: Vec3 = (0.6, 0.0, 0.0)
    sine_amplitude_enu_m: Vec3 = (0.0, 1.0, 0.0)
    sine_omega_radps: Vec3 = (0.0, 0.1, 0.0)
    sine_phase_rad: Vec3 = (0.0, 0.0, 0.0)

    def at(self, t_s: float) -> LeaderState:
        pos, vel, acc = [], [], []
        for i in range(3):
            a, w, ph = (
                self.sine_amplitude_enu_m[i],
                self.sine_omega_radps[i],
                self.sine_phase_rad[i],
            )
            s, c = math.sin(w * t_s + ph), math.cos(w * t_s + ph)
            pos.append(self.start_enu_m[i] + self.velocity_enu_mps[i] * t_s + a * s)
            vel.append(self.velocity_enu_mps[i] + a * w * c)
            acc.append(-a * w * w * s)
        return LeaderState(
            (pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2]), (acc[0], acc[1], acc[2])
        )


@dataclass(frozen=True)
class FormationPhase:
    start_s: float
    offsets_enu_m: tuple[Vec3, ...]
    """l_i for each vehicle, relative to the leader, ENU metres."""


@dataclass(frozen=True)
class FormationSchedule:
    phases: tuple[FormationPhase, ...]

    def __post_init__(self) -> None:
        if not self.phases:
            raise ValueError("a formation schedule needs at least one phase")
        starts = [p.start_s for p in self.phases]
        if starts != sorted(starts) or len(set(starts)) != len(starts):
            raise ValueError("formation phases must have strictly increasing start times")
        n = {len(p.offsets_enu_m) for p in self.phases}
        if len(n) != 1:
            raise ValueError("every formation phase needs one offset per vehicle")

    def phase_index(self, t_s: float) -> int:
        k = 0
        for i, p in enumerate(self.phases):
            if t_s >= p.start_s:
                k = i
        return k

    def offsets_at(self, t_s: float) -> tuple[Vec3, ...]:
        return self.phases[self.phase_index(t_s)].offsets_enu_m

    def switch_times_s(self) -> list[float]:
        return [p.start_s for p in self.phases[1:]]


def slots_at(leader: LeaderState, offsets: Sequence[Vec3]) -> list[Vec3]:
    """Desired positions x0 + l_i."""
    x, y, z = leader.pos_enu_m
    return [(x + o[0], y + o[1], z + o[2]) for o in offsets]

"""A simple battery that drains with thrust (pure: state in, state out).

The model, per control tick of length dt_s:

1. Electrical power drawn by the rotors, from momentum theory. A rotor of
   thrust T_j = k_b w_j^2 [N] over a disk of area A = pi r^2 [m^2] needs the
   ideal induced power T_j^(3/2) / sqrt(2 rho A) [W] (hover, no climb); a real
   rotor needs 1 / figure_of_merit times that, and the motor and its driver
   waste the rest of 1 / drive_efficiency. A constant avionics load is added:

       P_w = sum_j T_j^1.5 / sqrt(2 rho A) / (FM eta) + P_avionics

   Climb, forward flight and transients are not modelled separately: the
   thrust they take is what the rotors report.
2. The pack: cells in series, each with an open-circuit voltage that depends
   on the state of charge (a 1S LiPo discharge table, linearly interpolated),
   and a lumped internal resistance R [ohm]. The load is a constant power, so
   the terminal voltage solves V = OCV - I R with I = P / V:

       V = (OCV + sqrt(OCV^2 - 4 P R)) / 2,   I = P / V

   A load beyond the pack's peak power OCV^2 / (4 R) is clipped to it (the
   rotors would sag; we do not feed that back into the dynamics).
3. Charge: consumed_mah += I dt / 3.6 (A s -> mAh); the state of charge is
   1 - consumed / capacity, floored at 0 (an empty pack keeps delivering at
   the empty cell voltage: the count goes on). Energy: energy_j += V I dt.

The defaults are a Crazyflie-class 1S 250 mAh pack and 45 mm propellers for
the paper's 28 g airframe: about 6.9 W and 1.8 A in hover, about 8 minutes of
hover from full, close to what such vehicles fly. Nothing acts on an empty
battery (no failsafe, no thrust loss); the vehicle reports it (SYS_STATUS,
BATTERY_STATUS and a STATUSTEXT at the low and critical levels).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

from vehicle_sim.core.params import AirframeParams

# open-circuit voltage of one LiPo cell [V] against state of charge [0..1]
LIPO_OCV_TABLE: tuple[tuple[float, float], ...] = (
    (0.00, 3.30),
    (0.05, 3.55),
    (0.10, 3.65),
    (0.20, 3.72),
    (0.30, 3.76),
    (0.40, 3.80),
    (0.50, 3.84),
    (0.60, 3.88),
    (0.70, 3.94),
    (0.80, 4.01),
    (0.90, 4.09),
    (1.00, 4.20),
)


@dataclass(frozen=True)
class BatteryParams:
    capacity_mah: float = 250.0
    """BAT1_CAPACITY: charge of a full pack [mAh]."""
    cells: int = 1
    """Cells in series."""
    internal_resistance_ohm: float = 0.1
    """BAT1_R_INTERNAL: lumped resistance of the pack [ohm]."""
    rotor_radius_m: float = 0.0225
    """Propeller radius: 45 mm propellers."""
    air_density_kgpm3: float = 1.225
    figure_of_merit: float = 0.5
    """Ideal over real rotor power in hover (0.4..0.7 for small rotors)."""
    drive_efficiency: float = 0.35
    """Mechanical over electrical power of motor and driver (brushed micro motors)."""
    avionics_power_w: float = 0.3
    """Flight controller, radio and sensors: drawn whenever the vehicle is on."""
    low_fraction: float = 0.15
    """BAT_LOW_THR: state of charge reported as low [0..1]."""
    critical_fraction: float = 0.07
    """BAT_CRIT_THR: state of charge reported as critical [0..1]."""

    def __post_init__(self) -> None:
        if not self.capacity_mah > 0.0:
            raise ValueError("capacity_mah must be > 0")
        if self.cells < 1:
            raise ValueError("cells must be >= 1")
        if not self.internal_resistance_ohm >= 0.0:
            raise ValueError("internal_resistance_ohm must be >= 0")
        if not 0.0 <= self.critical_fraction < self.low_fraction <= 1.0:
            raise ValueError("need 0 <= critical_fraction < low_fraction <= 1")


class BatteryState(NamedTuple):
    consumed_mah: float = 0.0
    energy_j: float = 0.0
    voltage_v: float = 0.0
    """Terminal voltage at the last step [V] (0 before the first step)."""
    current_a: float = 0.0
    """Current drawn at the last step [A]."""


def cell_ocv_v(soc: float) -> float:
    """Open-circuit voltage of one cell [V] at state of charge `soc` (clamped to 0..1)."""
    s = min(1.0, max(0.0, soc))
    table = LIPO_OCV_TABLE
    for (s0, v0), (s1, v1) in itertools.pairwise(table):
        if s <= s1:
            return v0 + (v1 - v0) * (s - s0) / (s1 - s0)
    return table[-1][1]


def state_of_charge(st: BatteryState, p: BatteryParams) -> float:
    """Remaining charge as a fraction of the capacity, 0..1."""
    return min(1.0, max(0.0, 1.0 - st.consumed_mah / p.capacity_mah))


def rotor_power_w(rotor_radps: tuple[float, ...], air: AirframeParams, p: BatteryParams) -> float:
    """Electrical power the rotors draw at these speeds [W] (momentum theory)."""
    area = math.pi * p.rotor_radius_m * p.rotor_radius_m
    k = 1.0 / (math.sqrt(2.0 * p.air_density_kgpm3 * area) * p.figure_of_merit * p.drive_efficiency)
    kb = air.lift_coeff_ns2
    total = 0.0
    for w in rotor_radps:
        t_n = kb * w * w
        total += t_n * math.sqrt(t_n)
    return total * k


def terminal(power_w: float, soc: float, p: BatteryParams) -> tuple[float, float]:
    """(voltage_v, current_a) of the pack delivering `power_w` at `soc`."""
    ocv = p.cells * cell_ocv_v(soc)
    r = p.internal_resistance_ohm
    if r <= 0.0:
        return ocv, power_w / ocv
    disc = ocv * ocv - 4.0 * power_w * r
    if disc <= 0.0:  # beyond peak power: the pack gives what it can
        return 0.5 * ocv, 0.5 * ocv / r
    v = 0.5 * (ocv + math.sqrt(disc))
    return v, power_w / v


def step(
    st: BatteryState,
    rotor_radps: tuple[float, ...],
    dt_s: float,
    air: AirframeParams,
    p: BatteryParams,
) -> BatteryState:
    """The battery after drawing the rotors' and avionics' power for dt_s."""
    power = rotor_power_w(rotor_radps, air, p) + p.avionics_power_w
    v, i = terminal(power, state_of_charge(st, p), p)
    return BatteryState(st.consumed_mah + i * dt_s / 3.6, st.energy_j + v * i * dt_s, v, i)


def initial_battery(p: BatteryParams) -> BatteryState:
    """A full pack at rest."""
    return BatteryState(0.0, 0.0, p.cells * cell_ocv_v(1.0), 0.0)


def time_remaining_s(st: BatteryState, p: BatteryParams) -> float | None:
    """Seconds left at the present current, or None when nothing is drawn."""
    if st.current_a <= 0.0:
        return None
    left_mah = max(0.0, p.capacity_mah - st.consumed_mah)
    return left_mah * 3.6 / st.current_a


def charge_level(st: BatteryState, p: BatteryParams) -> str:
    """ "ok", "low", "critical" or "empty", by the thresholds."""
    soc = state_of_charge(st, p)
    if soc <= 0.0:
        return "empty"
    if soc <= p.critical_fraction:
        return "critical"
    if soc <= p.low_fraction:
        return "low"
    return "ok"

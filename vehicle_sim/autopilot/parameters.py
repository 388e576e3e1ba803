"""The vehicle's MAVLink parameters: every tunable gain, zone radius and
failsafe timeout, and the battery model's capacity, resistance and warning
levels, by name (at most 16 characters), with unit and range ("norm": a
fraction 0..1, as PX4 writes it).

Pure: `ParamTable` maps names to fields of the frozen parameter dataclasses and
applies a set by `dataclasses.replace`, so a change takes effect at the next
tick, in flight. Values travel as REAL32 (bytewise encoding, protocol.mavlink);
PX4's names are used where PX4 has the same parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from vehicle_sim.autopilot.modes import AutopilotParams
from vehicle_sim.core.battery import BatteryParams
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.formation.law import FormationGains, Zone


@dataclass(frozen=True)
class ParamSpec:
    name: str
    group: str
    """Which dataclass: autopilot, battery, position, attitude or formation."""
    field: str
    unit: str
    lo: float
    hi: float
    doc: str
    integer: bool = False
    """Only whole numbers (an enum or a count)."""
    values: tuple[float, ...] = ()
    """The only values accepted, when not every whole number in lo..hi is (an enum
    with a gap)."""


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "MIS_TAKEOFF_ALT",
        "autopilot",
        "takeoff_alt_m",
        "m",
        0.3,
        100.0,
        "takeoff height above home",
    ),
    ParamSpec(
        "MPC_XY_CRUISE",
        "autopilot",
        "cruise_speed_mps",
        "m/s",
        0.1,
        10.0,
        "return and offboard cruise speed",
    ),
    ParamSpec(
        "MPC_Z_V_AUTO_UP", "autopilot", "climb_speed_mps", "m/s", 0.1, 5.0, "takeoff climb speed"
    ),
    ParamSpec(
        "MPC_LAND_SPEED", "autopilot", "land_speed_mps", "m/s", 0.1, 3.0, "landing descent speed"
    ),
    ParamSpec(
        "RTL_RETURN_ALT", "autopilot", "rtl_alt_m", "m", 0.5, 100.0, "return altitude above home"
    ),
    ParamSpec(
        "COM_OF_LOSS_T",
        "autopilot",
        "offboard_timeout_s",
        "s",
        0.1,
        5.0,
        "offboard setpoint loss to Hold",
    ),
    ParamSpec(
        "COM_DISARM_LAND",
        "autopilot",
        "disarm_after_land_s",
        "s",
        0.1,
        20.0,
        "disarm after landing",
    ),
    ParamSpec(
        "COM_DISARM_PRFLT",
        "autopilot",
        "disarm_preflight_s",
        "s",
        1.0,
        60.0,
        "disarm if not taking off",
    ),
    ParamSpec(
        "COM_LDR_LOSS_T",
        "autopilot",
        "leader_loss_timeout_s",
        "s",
        0.2,
        30.0,
        "leader (ground station) loss to Hold",
    ),
    ParamSpec(
        "COM_LDR_LAND_T",
        "autopilot",
        "leader_land_timeout_s",
        "s",
        0.5,
        300.0,
        "leader loss Hold to Land",
    ),
    ParamSpec(
        "FORM_NBR_TO",
        "autopilot",
        "neighbour_timeout_s",
        "s",
        0.1,
        10.0,
        "neighbour state timeout",
    ),
    ParamSpec(
        "NAV_ACC_RAD",
        "autopilot",
        "acceptance_radius_m",
        "m",
        0.05,
        200.0,
        "mission waypoint acceptance radius",
    ),
    ParamSpec(
        "NAV_MC_ALT_RAD",
        "autopilot",
        "alt_acceptance_m",
        "m",
        0.05,
        10.0,
        "mission waypoint altitude acceptance",
    ),
    ParamSpec(
        "MPC_XY_VEL_MAX",
        "autopilot",
        "speed_max_mps",
        "m/s",
        0.5,
        20.0,
        "highest speed DO_CHANGE_SPEED may set",
    ),
    ParamSpec(
        "MIS_END_ACT",
        "autopilot",
        "mission_end_action",
        "enum",
        0.0,
        2.0,
        "mission end: 0 hold, 1 return, 2 land",
        integer=True,
    ),
    ParamSpec(
        "GF_ACTION",
        "autopilot",
        "fence_action",
        "enum",
        0.0,
        5.0,
        "geofence breach: 0 none, 1 warn, 2 hold, 3 return, 5 land",
        integer=True,
        values=(0.0, 1.0, 2.0, 3.0, 5.0),
    ),
    ParamSpec(
        "GF_MAX_HOR_DIST",
        "autopilot",
        "fence_max_hor_m",
        "m",
        0.0,
        10000.0,
        "geofence: farthest from home (0: off)",
    ),
    ParamSpec(
        "GF_MAX_VER_DIST",
        "autopilot",
        "fence_max_ver_m",
        "m",
        0.0,
        10000.0,
        "geofence: highest above home (0: off)",
    ),
    ParamSpec(
        "MPC_VEL_MANUAL",
        "autopilot",
        "manual_speed_mps",
        "m/s",
        0.5,
        20.0,
        "Position mode speed at full stick",
    ),
    ParamSpec(
        "MPC_Z_VEL_MAX_UP",
        "autopilot",
        "manual_climb_mps",
        "m/s",
        0.2,
        8.0,
        "Position mode climb rate at full stick",
    ),
    ParamSpec(
        "MPC_Z_VEL_MAX_DN",
        "autopilot",
        "manual_descent_mps",
        "m/s",
        0.2,
        4.0,
        "Position mode descent rate at full stick",
    ),
    ParamSpec(
        "MPC_MAN_Y_MAX",
        "autopilot",
        "manual_yaw_rate_dps",
        "deg/s",
        5.0,
        114.0,
        "Position mode yaw rate at full stick",
    ),
    ParamSpec(
        "MPC_HOLD_DZ",
        "autopilot",
        "stick_deadzone",
        "norm",
        0.0,
        0.5,
        "stick deadzone about the centre",
    ),
    ParamSpec(
        "COM_RC_LOSS_T",
        "autopilot",
        "manual_loss_timeout_s",
        "s",
        0.1,
        35.0,
        "manual control loss timeout",
    ),
    ParamSpec(
        "NAV_RCL_ACT",
        "autopilot",
        "manual_loss_action",
        "enum",
        0.0,
        3.0,
        "manual control loss: 0 none, 1 hold, 2 return, 3 land",
        integer=True,
    ),
    ParamSpec(
        "BAT1_CAPACITY", "battery", "capacity_mah", "mAh", 10.0, 100000.0, "battery capacity"
    ),
    ParamSpec(
        "BAT1_R_INTERNAL",
        "battery",
        "internal_resistance_ohm",
        "Ohm",
        0.0,
        1.0,
        "battery internal resistance",
    ),
    ParamSpec("BAT_LOW_THR", "battery", "low_fraction", "norm", 0.05, 0.5, "low battery level"),
    ParamSpec(
        "BAT_CRIT_THR", "battery", "critical_fraction", "norm", 0.01, 0.3, "critical battery level"
    ),
    ParamSpec("POS_K1", "position", "k1_per_s", "1/s", 0.1, 10.0, "position error gain"),
    ParamSpec("POS_K2", "position", "k2_per_s", "1/s", 0.1, 10.0, "velocity error gain"),
    ParamSpec(
        "POS_GAMMA1", "position", "gamma1_per_s2", "1/s^2", 0.0, 5.0, "position integral gain"
    ),
    ParamSpec(
        "POS_LAMBDA1", "position", "lambda1_per_s", "1/s", 0.0, 50.0, "disturbance adaptation rate"
    ),
    ParamSpec("POS_TILT_MAX", "position", "tilt_max_rad", "rad", 0.05, 1.2, "tilt limit"),
    ParamSpec(
        "POS_APPR_SPD",
        "position",
        "approach_speed_max_mps",
        "m/s",
        0.2,
        15.0,
        "pull toward a far reference",
    ),
    ParamSpec("ATT_K3", "attitude", "k3_per_s", "1/s", 1.0, 60.0, "attitude error gain"),
    ParamSpec("ATT_K4", "attitude", "k4_per_s", "1/s", 1.0, 80.0, "body-rate error gain"),
    ParamSpec(
        "ATT_GAMMA2", "attitude", "gamma2_per_s2", "1/s^2", 0.0, 20.0, "attitude integral gain"
    ),
    ParamSpec(
        "ATT_LAMBDA2", "attitude", "lambda2_per_s", "1/s", 0.0, 200.0, "rotational adaptation rate"
    ),
    ParamSpec("FORM_BETA", "formation", "beta", "1/s^2", 0.0, 20.0, "consensus gain"),
    ParamSpec(
        "FORM_GAIN_U",
        "formation",
        "vehicle_gain_mps2",
        "m/s^2",
        0.0,
        50.0,
        "vehicle repulsion gain",
    ),
    ParamSpec(
        "FORM_GAIN_O",
        "formation",
        "obstacle_gain_mps2",
        "m/s^2",
        0.0,
        50.0,
        "obstacle repulsion gain",
    ),
    ParamSpec(
        "FORM_RU_MIN",
        "formation",
        "vehicle_zone.prohibited_m",
        "m",
        0.0,
        5.0,
        "r_u, vehicle prohibited radius",
    ),
    ParamSpec(
        "FORM_RU_MAX",
        "formation",
        "vehicle_zone.avoidance_m",
        "m",
        0.05,
        10.0,
        "R_u, vehicle avoidance radius",
    ),
    ParamSpec(
        "FORM_RO_MIN",
        "formation",
        "obstacle_zone.prohibited_m",
        "m",
        0.0,
        5.0,
        "r_o, obstacle prohibited width",
    ),
    ParamSpec(
        "FORM_RO_MAX",
        "formation",
        "obstacle_zone.avoidance_m",
        "m",
        0.05,
        10.0,
        "R_o, obstacle avoidance width",
    ),
    ParamSpec(
        "FORM_ACC_MAX",
        "formation",
        "accel_max_mps2",
        "m/s^2",
        0.1,
        20.0,
        "formation acceleration limit",
    ),
    ParamSpec(
        "FORM_SPD_MAX", "formation", "speed_max_mps", "m/s", 0.1, 20.0, "formation speed limit"
    ),
)
BY_NAME = {s.name: s for s in SPECS}
assert all(len(s.name) <= 16 for s in SPECS)


@dataclass(frozen=True)
class Tunables:
    """The parameter-backed values of one vehicle."""

    vehicle: VehicleParams
    autopilot: AutopilotParams
    formation: FormationGains
    battery: BatteryParams = field(default_factory=BatteryParams)


def _get(obj: Any, path: str) -> float:
    for part in path.split("."):
        obj = getattr(obj, part)
    return float(obj)


def get(t: Tunables, name: str) -> float:
    spec = BY_NAME[name]
    return _get(_group(t, spec.group), spec.field)


def _group(t: Tunables, group: str) -> Any:
    if group == "autopilot":
        return t.autopilot
    if group == "formation":
        return t.formation
    if group == "battery":
        return t.battery
    return getattr(t.vehicle, group)


class ParamError(ValueError):
    """A set that cannot be applied (unknown name, out of range, inconsistent)."""


def set_value(t: Tunables, name: str, value: float) -> Tunables:
    """Tunables with one parameter changed; ParamError if refused."""
    spec = BY_NAME.get(name)
    if spec is None:
        raise ParamError(f"unknown parameter {name!r}")
    if not (math.isfinite(value) and spec.lo <= value <= spec.hi):
        raise ParamError(f"{name} = {value} is outside {spec.lo}..{spec.hi} {spec.unit}")
    if spec.integer and value != int(value):
        raise ParamError(f"{name} = {value} is not a whole number")
    if spec.values and value not in spec.values:
        allowed = ", ".join(f"{v:g}" for v in spec.values)
        raise ParamError(f"{name} = {value:g} is not one of {allowed}")
    group = _group(t, spec.group)
    head, _, tail = spec.field.partition(".")
    try:
        if tail:  # a Zone inside FormationGains
            zone: Zone = getattr(group, head)
            new_zone = replace(zone, **{tail: value})
            new_group = replace(group, **{head: new_zone})
        else:
            new_group = replace(group, **{head: value})
    except ValueError as exc:  # e.g. r >= R
        raise ParamError(f"{name} = {value}: {exc}") from None
    if spec.group == "autopilot":
        return replace(t, autopilot=new_group)
    if spec.group == "formation":
        return replace(t, formation=new_group)
    if spec.group == "battery":
        return replace(t, battery=new_group)
    return replace(t, vehicle=replace(t.vehicle, **{spec.group: new_group}))

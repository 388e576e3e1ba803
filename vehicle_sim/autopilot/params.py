"""The autopilot's parameters (a frozen dataclass, one unit per field; the MAVLink names
are in vehicle_sim.autopilot.parameters, PX4's where PX4 has the parameter)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AutopilotParams:
    takeoff_alt_m: float = 2.5
    """MIS_TAKEOFF_ALT: takeoff height above home (PX4 sends NaN altitudes)."""
    climb_speed_mps: float = 1.0
    land_speed_mps: float = 0.6
    cruise_speed_mps: float = 2.0
    rtl_alt_m: float = 5.0
    offboard_timeout_s: float = 0.5
    """Without a fresh setpoint for this long, OFFBOARD falls back to HOLD."""
    disarm_after_land_s: float = 1.0
    """COM_DISARM_LAND: disarm this long after touching down in LAND."""
    disarm_preflight_s: float = 10.0
    """COM_DISARM_PRFLT: disarm if armed on the ground this long without taking off."""
    takeoff_done_tolerance_m: float = 0.1
    leader_loss_timeout_s: float = 2.0
    """COM_LDR_LOSS_T: formation flight without a fresh leader state this long
    (the ground station is gone) falls back to Hold (vehicle_sim.autopilot.failsafe)."""
    leader_land_timeout_s: float = 10.0
    """COM_LDR_LAND_T: still no leader this long after that Hold: Land."""
    neighbour_timeout_s: float = 1.0
    """FORM_NBR_TO: a neighbour whose state is older than this (mission time)
    leaves the consensus term; with no neighbour and no leader link left, the
    vehicle follows the leader state itself (vehicle_sim.autopilot.failsafe)."""
    acceptance_radius_m: float = 2.0
    """NAV_ACC_RAD: a mission waypoint without its own radius is reached this near."""
    alt_acceptance_m: float = 0.8
    """NAV_MC_ALT_RAD: and this near in altitude."""
    speed_max_mps: float = 12.0
    """MPC_XY_VEL_MAX: the highest speed DO_CHANGE_SPEED may ask."""
    mission_end_action: int = 0
    """MIS_END_ACT (ours; PX4 always holds): at the end of a mission 0 Hold there
    (in Mission mode), 1 Return, 2 Land."""
    fence_action: int = 2
    """GF_ACTION (PX4's numbers): on a breach 0 nothing, 1 warn, 2 Hold, 3 Return, 5 Land."""
    fence_max_hor_m: float = 0.0
    """GF_MAX_HOR_DIST: farthest allowed from home horizontally (0: no limit)."""
    fence_max_ver_m: float = 0.0
    """GF_MAX_VER_DIST: highest allowed above home (0: no limit)."""
    manual_speed_mps: float = 3.0
    """MPC_VEL_MANUAL: Position-mode speed at full stick (PX4 10; this airframe is small)."""
    manual_climb_mps: float = 1.5
    """MPC_Z_VEL_MAX_UP: Position-mode climb rate at full thrust stick."""
    manual_descent_mps: float = 1.0
    """MPC_Z_VEL_MAX_DN: Position-mode descent rate at zero thrust stick."""
    manual_yaw_rate_dps: float = 90.0
    """MPC_MAN_Y_MAX: Position-mode yaw rate at full yaw stick [deg/s]."""
    stick_deadzone: float = 0.1
    """MPC_HOLD_DZ: stick deflection about the centre read as centred (fraction)."""
    manual_loss_timeout_s: float = 0.5
    """COM_RC_LOSS_T: manual control is lost this long after the last MANUAL_CONTROL."""
    manual_loss_action: int = 2
    """NAV_RCL_ACT (PX4's numbers): on a loss in Position mode 0 hold (no failsafe),
    1 Hold, 2 Return, 3 Land."""

"""The failsafes checked every control period in every mode (pure, time injected): the
geofence breach and the loss of manual control. Stepped by vehicle_sim.onboard
.vehicle_tick after the mode logic, so the in-process runner and the vehicle process
both enforce them.

Geofence (vehicle_sim.autopilot.geofence for the geometry): the fence plan, GF_MAX_HOR_DIST
and GF_MAX_VER_DIST are checked at every period, armed or not (SYS_STATUS shows the
result). A breach acts once, when it begins while the vehicle is armed and in the air,
in any mode (Formation and Offboard included), with GF_ACTION (PX4's numbers):
0 nothing, 1 a warning, 2 Hold where the vehicle is (PX4 loiters at the position where it
found the breach; the vehicle stops within its braking distance and comes back to that
point, on the boundary), 3 Return, 5 Land. While the vehicle flies to where the action
sent it (the hold point, the landing point, Return's climb) the breach stays latched, as
PX4 latches it while loitering after a breach: hovering on the boundary is one breach.
As PX4's failsafe framework decides: a Return breach while already returning or landing,
and a Land breach while landing, only warn (the mode would restart or is already the
action); a Hold breach interrupts a Return or a Land. The action is the operator's to
undo: any mode change takes over (PX4 clears the geofence failsafe on a mode change),
and the breach acts again only after the vehicle has been back inside (or disarmed: a
vehicle armed outside acts once it is in the air). Each breach that
acts is counted (`FenceWatch.breaches`) and reported once in a STATUSTEXT
(vehicle_sim.autopilot.events), unless GF_ACTION is 0.

Manual control (vehicle_sim.autopilot.manual): in Position mode, armed and in the air, no
MANUAL_CONTROL for COM_RC_LOSS_T after one arrived is a loss; NAV_RCL_ACT (PX4's numbers)
decides: 0 keep holding in Position (no failsafe), 1 Hold, 2 Return, 3 Land. The sticks
are then forgotten (the loss acts once; a new stream and a mode change take over). The
other modes ignore the sticks, and their loss (PX4 with COM_RCL_EXCEPT set for them).
"""

from __future__ import annotations

from vehicle_sim.autopilot import geofence
from vehicle_sim.autopilot import modes as ap_mod
from vehicle_sim.autopilot.geofence import FenceWatch
from vehicle_sim.autopilot.modes import AutopilotParams, AutopilotState, Mode
from vehicle_sim.core.dynamics import RigidBodyState

NONE, WARN, HOLD, RETURN, LAND = 0, 1, 2, 3, 5
"""GF_ACTION values (PX4's; 4, flight termination, is not offered)."""
FENCE_ACTIONS = (NONE, WARN, HOLD, RETURN, LAND)
RCL_NONE, RCL_HOLD, RCL_RETURN, RCL_LAND = 0, 1, 2, 3
"""NAV_RCL_ACT values (PX4's)."""


def fence_enabled(ap: AutopilotState, p: AutopilotParams) -> bool:
    return not ap.fence.empty or p.fence_max_hor_m > 0.0 or p.fence_max_ver_m > 0.0


def _act(ap: AutopilotState, body: RigidBodyState, action: int, t_s: float,
         p: AutopilotParams) -> tuple[AutopilotState, int]:
    """The autopilot after a breach's action, and the action taken (WARN when the mode
    already is what the action would start)."""
    mode = ap.mode
    if action == HOLD:
        return ap_mod.hold_here(ap, body), HOLD
    if action == RETURN:
        if mode in (Mode.RTL, Mode.LAND):
            return ap, WARN
        out, r = ap_mod.set_mode(ap, body, Mode.RTL, t_s, p)
        return (out, RETURN) if r is ap_mod.Result.ACCEPTED else (ap, WARN)
    if action == LAND:
        if mode == Mode.LAND:
            return ap, WARN
        out, r = ap_mod.set_mode(ap, body, Mode.LAND, t_s, p)
        return (out, LAND) if r is ap_mod.Result.ACCEPTED else (ap, WARN)
    return ap, action


def geofence_step(
    ap: AutopilotState, body: RigidBodyState, t_s: float, p: AutopilotParams
) -> AutopilotState:
    """One period of the geofence rule (see the module docstring)."""
    w = ap.fence_watch
    if not fence_enabled(ap, p):
        if w.enabled or w.breached or w.acted:
            return ap._replace(fence_watch=FenceWatch(action=w.action, breaches=w.breaches))
        return ap
    reasons = geofence.breach(
        ap.fence, body.pos_enu_m, ap.home_enu_m, p.fence_max_hor_m, p.fence_max_ver_m
    )
    if w.latch_enu_m is not None:
        if ap.mode == w.latch_mode and ap.target_enu_m == w.latch_enu_m and ap.armed:
            if w.breached | reasons == w.breached:
                return ap  # flying where the breach's action sent it: latched
            return ap._replace(fence_watch=w._replace(breached=w.breached | reasons))
        w = w._replace(latch_enu_m=None, latch_mode="")
    if not reasons:
        if w.enabled and not w.breached and not w.acted:
            return ap
        return ap._replace(fence_watch=w._replace(enabled=True, breached=0, acted=False))
    flying = ap.armed and not body.landed
    if w.acted or not flying:
        acted = w.acted and ap.armed  # disarming ends the episode (PX4 clears on disarm)
        if w.enabled and w.breached == reasons and w.acted == acted:
            return ap
        return ap._replace(fence_watch=w._replace(enabled=True, breached=reasons, acted=acted))
    action = p.fence_action if p.fence_action in FENCE_ACTIONS else HOLD
    ap, taken = _act(ap, body, action, t_s, p)
    latch = ap.target_enu_m if taken in (HOLD, RETURN, LAND) else None
    watch = FenceWatch(True, reasons, True, taken, w.breaches + 1, latch, ap.mode.value)
    return ap._replace(fence_watch=watch)


def manual_loss_step(
    ap: AutopilotState, body: RigidBodyState, t_s: float, p: AutopilotParams
) -> AutopilotState:
    """One period of the manual-control loss rule (see the module docstring)."""
    sticks = ap.sticks
    if sticks is None or t_s - sticks.t_s <= p.manual_loss_timeout_s:
        return ap
    if ap.mode != Mode.POSITION or not ap.armed or body.landed:
        return ap
    ap = ap._replace(sticks=None, manual_losses=ap.manual_losses + 1)
    action = p.manual_loss_action
    if action == RCL_HOLD:
        return ap_mod.hold_here(ap, body)
    if action == RCL_RETURN:
        out, r = ap_mod.set_mode(ap, body, Mode.RTL, t_s, p)
        return out if r is ap_mod.Result.ACCEPTED else ap_mod.hold_here(ap, body)
    if action == RCL_LAND:
        out, _ = ap_mod.set_mode(ap, body, Mode.LAND, t_s, p)
        return out
    return ap


def step(
    ap: AutopilotState, body: RigidBodyState, t_s: float, p: AutopilotParams
) -> AutopilotState:
    """Both rules, manual control first (a breach's action wins the period)."""
    ap = manual_loss_step(ap, body, t_s, p)
    return geofence_step(ap, body, t_s, p)

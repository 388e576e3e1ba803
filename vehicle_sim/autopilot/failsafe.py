"""Failsafes of formation flight: leader loss and a degraded topology (pure).

Leader loss (the ground station, which publishes the virtual leader, died or
its link did): in formation flight, no fresh leader state for
`leader_loss_timeout_s` (COM_LDR_LOSS_T, 2 s) switches the vehicle to Hold at
its position; if the leader is still missing `leader_land_timeout_s`
(COM_LDR_LAND_T, 10 s) later, it lands (and disarms after landing). A leader
that comes back clears the watch but does not resume formation flight by
itself: the ground station (a restarted one, too) commands Mission again, as
PX4 leaves a failsafe mode only on a new command. A user who switches the
vehicle out of that Hold takes over; the landing is cancelled.

Degraded topology (a neighbour died or its link did): a neighbour whose last
state is older than `neighbour_timeout_s` (FORM_NBR_TO, 1 s) leaves the
consensus term; the formation law then runs on the neighbours that remain,
with their weights. A vehicle that so loses its only path to the leader (no
leader link of its own, no neighbour left) would integrate its reference
agent with no information at all and drift; instead it takes the leader
state (which every vehicle receives) with weight 1, i.e. it tracks its own
slot directly, until a neighbour is back. With neither a neighbour nor the
leader, leader loss above applies.

In lockstep the clock stops with the ground station, so there is no leader
loss to detect; a neighbour the ground station dropped (it stopped sending
heartbeats) is missing from the tick, and the degraded-topology rule applies
the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicle_sim.autopilot.modes import AutopilotParams, AutopilotState, Mode, set_mode
from vehicle_sim.core.dynamics import RigidBodyState

FALLBACK_LEADER_WEIGHT = 1.0


@dataclass(frozen=True)
class LeaderWatch:
    """Vehicle time at which the leader was declared lost (None: not lost)."""

    lost_since_s: float | None = None


def leader_failsafe(
    ap: AutopilotState,
    body: RigidBodyState,
    watch: LeaderWatch,
    leader_age_s: float,
    t_s: float,
    p: AutopilotParams,
) -> tuple[AutopilotState, LeaderWatch, str | None]:
    """The autopilot after the leader-loss rule; `leader_age_s` is the time since
    the last leader state arrived (or since formation flight began, if later).
    Returns a message for the operator when the rule acts."""
    if leader_age_s <= p.leader_loss_timeout_s:
        return ap, LeaderWatch(None), None
    if ap.mode == Mode.FORMATION:
        held, _ = set_mode(ap, body, Mode.HOLD, t_s, p)
        return held, LeaderWatch(t_s), "Leader lost: holding position"
    if (
        watch.lost_since_s is not None
        and ap.mode == Mode.HOLD
        and ap.armed
        and t_s - watch.lost_since_s >= p.leader_land_timeout_s
    ):
        landing, _ = set_mode(ap, body, Mode.LAND, t_s, p)
        return landing, LeaderWatch(None), "Leader still lost: landing"
    if watch.lost_since_s is not None and ap.mode != Mode.HOLD:
        return ap, LeaderWatch(None), None  # the user took over
    return ap, watch, None


def leader_weight(topology_weight: float, n_live_neighbours: int, leader_known: bool) -> float:
    """a_i0 as flown: the topology's, or FALLBACK_LEADER_WEIGHT for a vehicle
    cut off from the leader (no leader link, no live neighbour) that still
    receives the leader state."""
    if topology_weight == 0.0 and n_live_neighbours == 0 and leader_known:
        return FALLBACK_LEADER_WEIGHT
    return topology_weight

"""Failsafes (vehicle_sim.autopilot.failsafe): leader loss and a degraded topology, pure."""

from __future__ import annotations

from vehicle_sim.autopilot.failsafe import (
    FALLBACK_LEADER_WEIGHT,
    LeaderWatch,
    leader_failsafe,
    leader_weight,
)
from vehicle_sim.autopilot.modes import AutopilotParams, Mode, initial_autopilot
from vehicle_sim.core.dynamics import hover_state
from vehicle_sim.core.params import AirframeParams

P = AutopilotParams(leader_loss_timeout_s=2.0, leader_land_timeout_s=10.0)
BODY = hover_state((1.0, 2.0, 2.0), AirframeParams())


def _flying(mode: Mode):
    return initial_autopilot(BODY)._replace(armed=True, mode=mode)


def test_fresh_leader_changes_nothing() -> None:
    ap = _flying(Mode.FORMATION)
    out, watch, note = leader_failsafe(ap, BODY, LeaderWatch(), 1.9, 30.0, P)
    assert out == ap and watch == LeaderWatch() and note is None


def test_leader_loss_holds_then_lands() -> None:
    ap, watch, note = leader_failsafe(_flying(Mode.FORMATION), BODY, LeaderWatch(), 2.1, 30.0, P)
    assert ap.mode == Mode.HOLD and watch.lost_since_s == 30.0 and "holding" in (note or "")
    assert ap.ref_enu_m == BODY.pos_enu_m  # holds where it is
    ap, watch, note = leader_failsafe(ap, BODY, watch, 11.0, 39.0, P)
    assert ap.mode == Mode.HOLD and note is None  # 9 s after the Hold: not yet
    ap, watch, note = leader_failsafe(ap, BODY, watch, 12.1, 40.0, P)
    assert ap.mode == Mode.LAND and "landing" in (note or "") and watch == LeaderWatch()


def test_a_returning_leader_clears_the_watch_but_does_not_resume() -> None:
    ap, watch, _ = leader_failsafe(_flying(Mode.FORMATION), BODY, LeaderWatch(), 3.0, 30.0, P)
    ap, watch, note = leader_failsafe(ap, BODY, watch, 0.1, 35.0, P)
    assert ap.mode == Mode.HOLD and watch == LeaderWatch() and note is None
    ap, watch, _ = leader_failsafe(ap, BODY, watch, 50.0, 80.0, P)
    assert ap.mode == Mode.HOLD  # an ordinary Hold is not the failsafe's: no landing


def test_a_user_who_takes_over_cancels_the_landing() -> None:
    ap, watch, _ = leader_failsafe(_flying(Mode.FORMATION), BODY, LeaderWatch(), 3.0, 30.0, P)
    ap = ap._replace(mode=Mode.POSITION)
    ap2, watch, note = leader_failsafe(ap, BODY, watch, 30.0, 50.0, P)
    assert ap2.mode == Mode.POSITION and watch == LeaderWatch() and note is None


def test_other_modes_ignore_the_leader() -> None:
    for mode in (Mode.OFFBOARD, Mode.POSITION, Mode.LAND, Mode.RTL):
        ap = _flying(mode)
        assert leader_failsafe(ap, BODY, LeaderWatch(), 100.0, 30.0, P)[0] == ap


def test_cut_off_vehicle_follows_the_leader_itself() -> None:
    assert leader_weight(0.0, 0, True) == FALLBACK_LEADER_WEIGHT
    assert leader_weight(0.0, 1, True) == 0.0  # a neighbour remains: consensus as usual
    assert leader_weight(0.0, 0, False) == 0.0  # no leader either: leader loss applies
    assert leader_weight(0.7, 0, True) == 0.7  # has its own leader link

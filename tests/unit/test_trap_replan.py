"""The trap escape plans its path again at most every REPLAN_MIN_S, also when the
path is used up: a search that cannot reach the slot may lead to where the
vehicle already is, and planning again on every tick (12 vehicles trapped at
once) held one sweep world for over 25 minutes."""

from __future__ import annotations

import pytest

import vehicle_sim.onboard as onboard
from vehicle_sim.formation.trap import REPLAN_MIN_S, REPLAN_S, TrapState
from vehicle_sim.onboard import onboard_config
from world import shapes
from world.obstacles import Obstacle, ObstacleMotion
from world.scenario import load_scenario

POS = (0.5, 0.0, 2.0)  # inside the cup, whose bottom is at x = 1.5
SLOT = (4.0, 0.0, 2.0)  # behind the bottom: not in sight


def _cup() -> Obstacle:
    v, f = shapes.u_cup(3.0, 4.0, 0.3, 4.0)  # opening toward -x
    return Obstacle("cup", v, f, ObstacleMotion((0.0, 0.0, 0.0)))


@pytest.mark.parametrize("path", [(POS,), ((0.0, 0.0, 2.0), POS)])
def test_a_path_is_planned_again_no_sooner_than_the_minimum(monkeypatch, path) -> None:
    cfg = onboard_config(load_scenario("paper-static"), "proposed")
    searches: list[float] = []
    real = onboard.plan_path

    def counted(*args, **kwargs):
        searches.append(args[1] if len(args) > 1 else kwargs["t_s"])
        return real(*args, **kwargs)

    monkeypatch.setattr(onboard, "plan_path", counted)
    planned_t_s = 10.0
    trap = TrapState(trapped=True, path_enu_m=path, planned_t_s=planned_t_s)
    obstacles = [_cup()]
    used_up = len(path) == 1
    for dt_s in (0.01, 0.2, 0.9 * REPLAN_MIN_S):
        same = onboard._escape_plan(
            trap, planned_t_s + dt_s, POS, SLOT, (0.0, 0.0, 0.0), obstacles, cfg
        )
        assert same is trap and searches == []
    later = REPLAN_MIN_S * 1.01 if used_up else REPLAN_S * 1.01
    again = onboard._escape_plan(
        trap, planned_t_s + later, POS, SLOT, (0.0, 0.0, 0.0), obstacles, cfg
    )
    assert again.trapped and again.planned_t_s == pytest.approx(planned_t_s + later)
    assert len(searches) == 1


def test_a_used_up_path_of_a_failed_search_waits_the_full_replan_period(monkeypatch) -> None:
    """A search that could not reach the slot led to the reachable point nearest it:
    there, searching again after REPLAN_MIN_S would cost the most (the whole budget)
    and find the same, so it waits REPLAN_S."""
    cfg = onboard_config(load_scenario("paper-static"), "proposed")
    searches: list[float] = []
    real = onboard.plan_path

    def counted(*args, **kwargs):
        searches.append(args[1])
        return real(*args, **kwargs)

    monkeypatch.setattr(onboard, "plan_path", counted)
    trap = TrapState(trapped=True, path_enu_m=(POS,), planned_t_s=10.0, reason="enclosed")
    for dt_s in (1.01 * REPLAN_MIN_S, 0.5 * REPLAN_S, 0.99 * REPLAN_S):
        assert onboard._escape_plan(trap, 10.0 + dt_s, POS, SLOT, (0, 0, 0), [_cup()], cfg) is trap
    assert searches == []
    onboard._escape_plan(trap, 10.0 + 1.01 * REPLAN_S, POS, SLOT, (0, 0, 0), [_cup()], cfg)
    assert len(searches) == 1

"""The parameter table (pure): names, ranges, and sets that reach the dataclasses."""

from __future__ import annotations

import pytest

from vehicle_sim.autopilot import parameters as prm
from vehicle_sim.autopilot.modes import AutopilotParams
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.formation.law import FormationGains

BASE = prm.Tunables(VehicleParams(), AutopilotParams(), FormationGains())


def test_every_parameter_reads_its_field_and_fits_mavlink():
    assert len({s.name for s in prm.SPECS}) == len(prm.SPECS)
    for spec in prm.SPECS:
        assert len(spec.name) <= 16 and spec.name.isascii() and spec.unit
        value = prm.get(BASE, spec.name)
        assert spec.lo <= value <= spec.hi, spec.name  # defaults are inside their range


def test_a_set_changes_exactly_its_field():
    t = prm.set_value(BASE, "POS_K1", 3.0)
    assert (
        t.vehicle.position.k1_per_s == 3.0
        and t.vehicle.position.k2_per_s == BASE.vehicle.position.k2_per_s
    )
    t = prm.set_value(t, "FORM_RO_MAX", 1.8)
    assert t.formation.obstacle_zone.avoidance_m == 1.8
    t = prm.set_value(t, "MIS_TAKEOFF_ALT", 3.5)
    assert t.autopilot.takeoff_alt_m == 3.5 and prm.get(t, "POS_K1") == 3.0


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("POS_K1", -1.0),
        ("POS_K1", float("nan")),
        ("MIS_TAKEOFF_ALT", 1e6),
        ("NO_SUCH", 1.0),
        ("FORM_RU_MIN", 2.0),
    ],  # r_u above R_u (0.95 m): an inconsistent zone
)
def test_refused_sets(name, value):
    with pytest.raises(prm.ParamError):
        prm.set_value(BASE, name, value)


def test_battery_parameters_reach_the_battery_model():
    t = prm.set_value(BASE, "BAT1_CAPACITY", 500.0)
    assert t.battery.capacity_mah == 500.0 and prm.get(t, "BAT1_CAPACITY") == 500.0
    t = prm.set_value(t, "BAT_LOW_THR", 0.3)
    assert t.battery.low_fraction == 0.3
    with pytest.raises(prm.ParamError):  # critical above low: inconsistent
        prm.set_value(BASE, "BAT_CRIT_THR", 0.2)
    assert prm.get(BASE, "COM_OF_LOSS_T") == AutopilotParams().offboard_timeout_s

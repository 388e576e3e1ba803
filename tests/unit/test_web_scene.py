"""The browser view's pure parts (gcs/web/*): the TOML writer, separation and
alert levels, trails, and how browser input is read. The browser itself and the
replay are tests/process/test_web_view.py."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from gcs.web.control import toml_dumps
from gcs.web.scene import TrailBuffer, alert_levels, separation_m
from protocol.mavlink import mavlink2
from world.scenario import SCENARIO_DIR, builtin_scenarios

ROOT = Path(__file__).resolve().parents[2]
m = mavlink2


# --- pure parts -------------------------------------------------------------------
@pytest.mark.parametrize("name", builtin_scenarios())
def test_toml_writer_round_trips_every_builtin_scenario(name: str) -> None:
    data = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())
    assert tomllib.loads(toml_dumps(data)) == data


def test_toml_writer_escapes_strings_and_nests_tables() -> None:
    data = {
        "a": 'quo"te\\ and\nnewline',
        "t": {"x": 1.5, "inner": {"y": [1, 2]}},
        "arr": [{"k": True}],
    }
    assert tomllib.loads(toml_dumps(data)) == data


def test_separation_and_alert_levels() -> None:
    pos = np.array([[0.0, 0.0, 2.0], [0.5, 0.0, 2.0], [5.0, 0.0, 2.0], [np.nan] * 3])
    sep = separation_m(pos)
    assert sep[:3] == pytest.approx([0.5, 0.5, 4.5])
    clearance = np.array([np.inf, np.inf, 0.2, np.inf])
    levels = alert_levels(sep, clearance, 0.7, 0.06, 0.25)
    assert levels.tolist() == [2, 2, 1, 0]  # too close, too close, in a prohibited zone, no data
    assert alert_levels(sep, np.array([0.0, 9, 9, 9]), 0.1, 0.06, 0.25).tolist()[0] == 2


def test_trail_keeps_one_point_per_period_and_clears_when_time_goes_back() -> None:
    tr = TrailBuffer(1, points=4, period_s=1.0)
    for t in (0.0, 0.5, 1.0, 2.0, 2.5):
        tr.add(t, np.array([[t, 0.0, 0.0]]))
    assert tr.points[0, :, 0].tolist() == [0.0, 1.0, 2.0, 2.5]  # newest point follows
    tr.add(1.0, np.array([[9.0, 0.0, 0.0]]))
    assert np.isnan(tr.points[0, :-2, 0]).all()
    assert tr.points[0, -2:, 0].tolist() == [9.0, 9.0]


# --- helpers for the end-to-end tests ------------------------------------------------
def test_browser_input_is_read_leniently_and_bounded() -> None:
    from gcs.web.panel import MAX_STEP_S, _step_ticks, _vehicle_number

    assert _vehicle_number("3") == 3
    for bad in ("", "x", "1e999", None, "3.5"):
        assert _vehicle_number(bad) == 0  # Land one reports "no vehicle 0"
    assert _step_ticks("0.1", 0.01) == 10 and _step_ticks(0.01, 0.01) == 1
    for bad in ("nan", "inf", "-1", str(MAX_STEP_S * 2), "abc", 0.0):
        with pytest.raises(ValueError):
            _step_ticks(bad, 0.01)


def test_a_guarded_callback_counts_its_failure_and_returns() -> None:
    from protocol.faults import InputFaults

    lines: list[str] = []
    faults = InputFaults("gcs web", lines.append, lambda: 0.0)

    def boom(_event: object) -> None:
        raise OverflowError("cannot convert float infinity to integer")

    assert faults.guarded("web step", boom)(object()) is None
    assert faults.guarded("web ok", lambda x: x + 1)(1) == 2
    assert faults.as_dict() == {"web step: OverflowError": 1}
    assert "infinity" in lines[0]

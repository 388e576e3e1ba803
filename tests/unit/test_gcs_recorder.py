"""The ground station's recorder (pure, no sockets): a sample without a
`FORM_AVD` message has no flag set, the vehicles send one only when a flag is."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as m

from gcs.recorder import TelemetryRecorder
from world.scenario import load_scenario


def test_a_sample_without_form_avd_has_no_flag_set() -> None:
    scn = load_scenario("paper-dynamic")
    rec = TelemetryRecorder(n_vehicles=scn.n_vehicles)
    for ms in (0, 20, 40):  # lockstep: keyed by the vehicle's time_boot_ms
        rec.add(1, m.MAVLink_local_position_ned_message(ms, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0))
        rec.add(1, m.MAVLink_debug_vect_message(b"DHAT", ms * 1000, 0.1, 0.2, 0.3))
    rec.add(1, m.MAVLink_named_value_int_message(20, b"FORM_AVD", 0b101))
    arrays = rec.arrays(scn, vids=[1])
    assert arrays["t"].tolist() == [0.0, 0.02, 0.04]
    assert arrays["avoiding"][:, 0].tolist() == [False, True, False]
    assert arrays["prohibited_obstacle"][:, 0].tolist() == [False, True, False]
    assert not arrays["prohibited_vehicle"].any()
    assert arrays["dist_hat_mps2"][:, 0].tolist() == [[0.1, 0.2, 0.3]] * 3


def test_real_time_flags_merge_into_the_next_grid_sample() -> None:
    scn = load_scenario("paper-dynamic")
    rec = TelemetryRecorder(n_vehicles=scn.n_vehicles)
    for ms in (0, 20, 40, 60):  # real time: keyed by the mission time at arrival
        rec.add(1, m.MAVLink_local_position_ned_message(ms, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0), ms)
    rec.add(1, m.MAVLink_named_value_int_message(999, b"FORM_AVD", 0b010), 25)
    rec.add(1, m.MAVLink_named_value_int_message(999, b"FORM_AVD", 0b001), 31)
    rec.resample(20, 60)
    arrays = rec.arrays(scn, vids=[1])
    assert arrays["avoiding"][:, 0].tolist() == [False, False, True, False]
    assert arrays["prohibited_vehicle"][:, 0].tolist() == [False, False, True, False]

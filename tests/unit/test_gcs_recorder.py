"""The ground station's recorder (pure, no sockets): a sample without a
`FORM_AVD` message has no flag set, the vehicles send one only when a flag is."""

from __future__ import annotations

import numpy as np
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
    arrays = rec.trajectory(scn, vids=[1]).arrays()
    assert arrays["t"].tolist() == [0.0, 0.02, 0.04]
    assert arrays["avoiding"][:, 0].tolist() == [False, True, False]
    assert arrays["prohibited_obstacle"][:, 0].tolist() == [False, True, False]
    assert not arrays["prohibited_vehicle"].any()
    assert arrays["dist_hat_mps2"][:, 0].tolist() == [[0.1, 0.2, 0.3]] * 3


def test_real_time_flags_merge_into_the_next_grid_sample() -> None:
    scn = load_scenario("paper-dynamic")
    rec = TelemetryRecorder(n_vehicles=scn.n_vehicles)
    boot0 = 7000  # the vehicle's own clock ran 7 s before the mission clock started
    for ms in (0, 20, 40, 60):  # real time: the mission time at arrival, 3 ms after
        rec.add(1, _pos(boot0 + ms), ms + 3)
    rec.add(1, m.MAVLink_named_value_int_message(boot0 + 22, b"FORM_AVD", 0b010), 28)
    rec.add(1, m.MAVLink_named_value_int_message(boot0 + 28, b"FORM_AVD", 0b001), 31)
    rec.resample(20, 60)
    arrays = rec.trajectory(scn, vids=[1]).arrays()
    # on the mission clock a sample is its own time plus the quickest delivery
    # (3 ms): the first grid time, 0, precedes every sample
    assert arrays["t"].tolist() == [0.02, 0.04, 0.06]
    assert arrays["avoiding"][:, 0].tolist() == [False, True, False]
    assert arrays["prohibited_vehicle"][:, 0].tolist() == [False, True, False]


def _pos(boot_ms: int, x: float = 0.0) -> m.MAVLink_local_position_ned_message:
    return m.MAVLink_local_position_ned_message(boot_ms, x, 2.0, -3.0, 0.0, 0.0, 0.0)


def test_real_time_samples_keep_their_own_time_when_read_late_or_in_bursts() -> None:
    """The same telemetry delivered cleanly or read in bursts (a busy ground
    station) records the same trajectory: each sample keeps the time it was
    taken, not the time it was read."""
    scn = load_scenario("paper-dynamic")
    rng = np.random.default_rng(3)
    clean, bursty = TelemetryRecorder(1), TelemetryRecorder(1)
    boot0, read_at = 4321, 0
    for k in range(200):
        ms = 20 * k
        clean.add(1, _pos(boot0 + ms, x=0.01 * k), ms + 2)
        if k % 10 == 0:  # a burst: the station read its socket up to 300 ms late
            read_at = ms + 2 + int(rng.integers(0, 300))
        bursty.add(1, _pos(boot0 + ms, x=0.01 * k), max(read_at, ms + 2))
    for rec in (clean, bursty):
        rec.resample(20, 3980)
    a = clean.trajectory(scn, vids=[1]).pos_enu_m
    b = bursty.trajectory(scn, vids=[1]).pos_enu_m
    np.testing.assert_array_equal(a, b)


def test_a_restarted_vehicle_gets_an_offset_of_its_own() -> None:
    scn = load_scenario("paper-dynamic")
    rec = TelemetryRecorder(1)
    for k in range(50):  # first process: its clock at 9 s when the mission started
        rec.add(1, _pos(9000 + 20 * k, x=1.0), 20 * k + 1)
    for k in range(50):  # restarted at mission time 2 s: its clock starts at 0
        rec.add(1, _pos(20 * k, x=2.0), 2000 + 20 * k + 1)
    rec.resample(20, 2980)
    x = rec.trajectory(scn, vids=[1]).pos_enu_m[:, 0, 1]  # ENU y is NED x
    assert (x[:99] == 1.0).all() and (x[101:] == 2.0).all()

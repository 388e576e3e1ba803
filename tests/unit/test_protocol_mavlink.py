"""MAVLink conventions: ids, PX4 custom modes, bytewise params, golden HEARTBEAT."""

from __future__ import annotations

import math
import os
import struct

import hypothesis.strategies as st
import pytest
from hypothesis import given, settings

from protocol.mavlink import (
    AUTOPILOT_COMPID,
    AUTOPILOT_TYPE,
    GCS_COMPID,
    GCS_SYSID,
    RESERVED_SYSIDS,
    VEHICLE_TYPE,
    PX4AutoSubMode,
    PX4MainMode,
    PX4Mode,
    check_vehicle_sysid,
    decode_px4_custom_mode,
    heartbeat_base_mode,
    mavlink2,
    mavsdk_flight_mode,
    mode_name,
    new_parser,
    param_bytes,
    param_decode,
    param_encode,
    param_id_str,
    param_set_message,
    param_value_bytes,
    param_value_message,
    parse_datagram,
    px4_custom_mode,
    px4_mode_from_do_set_mode,
)
from protocol.signing import make_parser, pack

m = mavlink2
INT_TYPES = {
    m.MAV_PARAM_TYPE_UINT8: (0, 2**8 - 1),
    m.MAV_PARAM_TYPE_INT8: (-(2**7), 2**7 - 1),
    m.MAV_PARAM_TYPE_UINT16: (0, 2**16 - 1),
    m.MAV_PARAM_TYPE_INT16: (-(2**15), 2**15 - 1),
    m.MAV_PARAM_TYPE_UINT32: (0, 2**32 - 1),
    m.MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
}
INT32 = m.MAV_PARAM_TYPE_INT32
REAL32 = m.MAV_PARAM_TYPE_REAL32


def wire_round_trip(
    msg: mavlink2.MAVLink_message, force_mavlink1: bool = False
) -> mavlink2.MAVLink_message:
    """Pack as vehicle 1 would, parse as a ground station would."""
    tx = m.MAVLink(None, srcSystem=1, srcComponent=AUTOPILOT_COMPID)
    rx = m.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
    out = rx.parse_buffer(msg.pack(tx, force_mavlink1=force_mavlink1))
    assert out is not None and len(out) == 1
    return out[0]


# ---------------------------------------------------------------- dialect and ids


def test_dialect_is_mavlink2_common() -> None:
    assert os.environ["MAVLINK20"] == "1"
    assert m.__name__ == "pymavlink.dialects.v20.common"
    assert float(m.WIRE_PROTOCOL_VERSION) == 2.0


def test_ids() -> None:
    assert AUTOPILOT_COMPID == m.MAV_COMP_ID_AUTOPILOT1 == 1
    assert GCS_SYSID == 250 and GCS_COMPID == m.MAV_COMP_ID_MISSIONPLANNER
    assert {0, 245, 250, 255} == RESERVED_SYSIDS
    assert VEHICLE_TYPE == m.MAV_TYPE_QUADROTOR and AUTOPILOT_TYPE == m.MAV_AUTOPILOT_PX4


def test_vehicle_sysids() -> None:
    for vid in range(1, 245):
        assert check_vehicle_sysid(vid) == vid
    for bad in [0, 245, 246, 250, 255, 256, -1, True, 1.0, "3"]:
        with pytest.raises(ValueError):
            check_vehicle_sysid(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="reserved"):
        check_vehicle_sysid(GCS_SYSID)


def test_heartbeat_base_mode() -> None:
    assert heartbeat_base_mode(False) == m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED == 1
    assert heartbeat_base_mode(True) == 129


# ---------------------------------------------------------------- PX4 modes


def test_px4_mode_numbers() -> None:
    assert [(e.name, e.value) for e in PX4MainMode] == [
        ("MANUAL", 1), ("ALTCTL", 2), ("POSCTL", 3), ("AUTO", 4),
        ("ACRO", 5), ("OFFBOARD", 6), ("STABILIZED", 7),
    ]  # fmt: skip
    assert [(e.name, e.value) for e in PX4AutoSubMode] == [
        ("READY", 1), ("TAKEOFF", 2), ("LOITER", 3), ("MISSION", 4), ("RTL", 5), ("LAND", 6),
        ("EXTERNAL1", 11),
    ]  # fmt: skip
    assert PX4Mode.FORMATION.custom_mode == 4 << 16 | 11 << 24 == 0x0B040000
    assert PX4Mode.HOLD.custom_mode == 4 << 16 | 3 << 24 == 0x03040000 == 50593792
    assert PX4Mode.OFFBOARD.custom_mode == 6 << 16
    assert px4_custom_mode(4, 6) == 0x06040000


def test_custom_mode_round_trip_for_every_main_and_sub() -> None:
    for main in range(256):
        for sub in range(256):
            cm = px4_custom_mode(main, sub)
            assert 0 <= cm <= 0xFFFFFFFF
            assert decode_px4_custom_mode(cm) == (main, sub)
            assert decode_px4_custom_mode(cm | 0xBEEF) == (main, sub)  # reserved bits ignored


def test_custom_mode_refusals() -> None:
    for main, sub in [(256, 0), (-1, 0), (1, 256), (True, 0), (1.0, 0)]:
        with pytest.raises(ValueError):
            px4_custom_mode(main, sub)  # type: ignore[arg-type]
    for cm in [-1, 2**32, 1.5]:
        with pytest.raises(ValueError):
            decode_px4_custom_mode(cm)  # type: ignore[arg-type]


def test_mode_names_are_the_ones_qgc_and_mavsdk_use() -> None:
    expected = {
        PX4Mode.MANUAL: ("Manual", "MANUAL"),
        PX4Mode.ALTCTL: ("Altitude", "ALTCTL"),
        PX4Mode.POSCTL: ("Position", "POSCTL"),
        PX4Mode.READY: ("Ready", "READY"),
        PX4Mode.TAKEOFF: ("Takeoff", "TAKEOFF"),
        PX4Mode.HOLD: ("Hold", "HOLD"),
        PX4Mode.MISSION: ("Mission", "MISSION"),
        PX4Mode.FORMATION: ("Formation", "UNKNOWN"),  # a PX4 external mode: no MAVSDK member
        PX4Mode.RTL: ("Return", "RETURN_TO_LAUNCH"),
        PX4Mode.LAND: ("Land", "LAND"),
        PX4Mode.OFFBOARD: ("Offboard", "OFFBOARD"),
        PX4Mode.STABILIZED: ("Stabilized", "STABILIZED"),
    }
    assert set(expected) == set(PX4Mode)
    for mode, (qgc, mavsdk) in expected.items():
        assert mode_name(mode.main, mode.sub) == mode.display_name == qgc
        assert mavsdk_flight_mode(mode.main, mode.sub) == mavsdk
        assert PX4Mode.from_main_sub(*decode_px4_custom_mode(mode.custom_mode)) is mode
    assert mode_name(4, 9) == "Unknown" and mavsdk_flight_mode(4, 0) == "UNKNOWN"
    assert mode_name(99, 0) == "Unknown"
    assert mode_name(6, 3) == "Offboard"  # sub ignored outside AUTO, as MAVSDK does


def test_pymavlink_decodes_our_modes_as_mavproxy_shows_them() -> None:
    """An independent decoder of the PX4 layout (MAVProxy's mode display)."""
    from pymavlink import mavutil

    shown = {
        PX4Mode.MANUAL: "MANUAL",
        PX4Mode.ALTCTL: "ALTCTL",
        PX4Mode.POSCTL: "POSCTL",
        PX4Mode.READY: "UNKNOWN",  # pymavlink has no name for AUTO.READY
        PX4Mode.TAKEOFF: "TAKEOFF",
        PX4Mode.HOLD: "LOITER",
        PX4Mode.MISSION: "MISSION",
        PX4Mode.FORMATION: "UNKNOWN",  # pymavlink has no name for PX4's external modes
        PX4Mode.RTL: "RTL",
        PX4Mode.LAND: "LAND",
        PX4Mode.OFFBOARD: "OFFBOARD",
        PX4Mode.STABILIZED: "STABILIZED",
    }
    for mode, name in shown.items():
        hb = m.MAVLink_heartbeat_message(
            VEHICLE_TYPE, AUTOPILOT_TYPE, heartbeat_base_mode(True), mode.custom_mode, 4, 3
        )
        assert mavutil.mode_string_v10(wire_round_trip(hb)) == name
        if name in mavutil.px4_map:
            _, main, sub = mavutil.px4_map[name]
            assert (main, sub) == (mode.main, mode.sub)


def test_do_set_mode_requests() -> None:
    nan = math.nan
    assert px4_mode_from_do_set_mode(129, 4, 3) is PX4Mode.HOLD  # MAVSDK hold()
    assert px4_mode_from_do_set_mode(129, 6, 0) is PX4Mode.OFFBOARD  # MAVSDK offboard start
    assert px4_mode_from_do_set_mode(1, 6, nan) is PX4Mode.OFFBOARD
    assert (
        px4_mode_from_do_set_mode(129, 4, 6) is PX4Mode.LAND
    )  # MAVProxy "long DO_SET_MODE 129 4 6"
    assert px4_mode_from_do_set_mode(129, 3, 0) is PX4Mode.POSCTL
    for p in [(128, 4, 3), (129, 4.5, 3), (129, 4, 3.5), (129, 5, 0), (129, 4, 9), (nan, 4, 3),
              (129, nan, 0), (129, math.inf, 0), (129, 4, math.inf), (-1, 4, 3), (129.5, 4, 3),
              (257, 4, 3), (129, -4, 3)]:  # fmt: skip
        assert px4_mode_from_do_set_mode(*p) is None, p


# ---------------------------------------------------------------- golden HEARTBEAT

HEARTBEAT_GOLDEN = bytes.fromhex("fd0900002a010100000000000403020c810403273d")


def test_golden_heartbeat() -> None:
    mav = m.MAVLink(None, srcSystem=1, srcComponent=AUTOPILOT_COMPID)
    mav.seq = 42
    hb = m.MAVLink_heartbeat_message(
        type=VEHICLE_TYPE,
        autopilot=AUTOPILOT_TYPE,
        base_mode=heartbeat_base_mode(armed=True),
        custom_mode=PX4Mode.HOLD.custom_mode,
        system_status=m.MAV_STATE_ACTIVE,
        mavlink_version=3,
    )
    assert hb.pack(mav) == HEARTBEAT_GOLDEN
    parsed = m.MAVLink(None).parse_buffer(HEARTBEAT_GOLDEN)
    assert parsed is not None and len(parsed) == 1
    back = parsed[0]
    assert back.get_type() == "HEARTBEAT"
    assert (back.get_srcSystem(), back.get_srcComponent(), back.get_seq()) == (1, 1, 42)
    assert back.type == m.MAV_TYPE_QUADROTOR and back.autopilot == m.MAV_AUTOPILOT_PX4
    assert back.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    assert back.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert mode_name(*decode_px4_custom_mode(back.custom_mode)) == "Hold"


def test_pack_gives_each_frame_the_links_next_sequence_number() -> None:
    for key in (None, bytes(range(32))):
        mav = make_parser(key, 1, AUTOPILOT_COMPID)
        mav.seq = 254
        beat = m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, AUTOPILOT_TYPE, 0, 0, 0, 3)
        frames = [pack(mav, beat) for _ in range(3)]
        assert [f[4] for f in frames] == [254, 255, 0]  # byte 4 of a MAVLink 2 frame
        back = m.MAVLink(None)
        back.robust_parsing = True
        assert [msg.get_seq() for msg in back.parse_buffer(b"".join(frames)) or []] == [254, 255, 0]


# ---------------------------------------------------------------- parameters


def test_param_ids() -> None:
    assert param_id_str("MIS_TAKEOFF_ALT") == "MIS_TAKEOFF_ALT"
    assert param_id_str("A" * 16) == "A" * 16
    assert param_id_str(b"MPC_XY_CRUISE\x00\x00\x00") == "MPC_XY_CRUISE"
    assert param_id_str(b"B" * 16) == "B" * 16
    for bad in ["", "A" * 17, "HÖHE", "A\x00B", "TAB\t", b"\xff\xfe", b"\x00ABC", 5]:
        with pytest.raises(ValueError):
            param_id_str(bad)  # type: ignore[arg-type]


@st.composite
def int_params(draw: st.DrawFn) -> tuple[int, int]:
    ptype = draw(st.sampled_from(sorted(INT_TYPES)))
    lo, hi = INT_TYPES[ptype]
    return draw(st.integers(lo, hi)), ptype


@settings(max_examples=400, deadline=None)
@given(int_params())
def test_int_params_round_trip_exactly_through_the_wire(value_type: tuple[int, int]) -> None:
    value, ptype = value_type
    raw = param_bytes(value, ptype)
    assert len(raw) == 4 and param_decode(raw, ptype) == value
    for msg in (
        param_value_message("SIM_X", value, ptype, 3, 1),
        param_set_message(1, 1, "SIM_X", value, ptype),
    ):
        back = wire_round_trip(msg)
        assert param_value_bytes(back) == raw
        assert param_decode(param_value_bytes(back), ptype) == value
        assert back.param_type == ptype and back.param_id == "SIM_X"
    try:
        f = param_encode(value, ptype)
    except ValueError:  # a signalling-NaN pattern: only the exact messages carry it
        assert ptype in (INT32, m.MAV_PARAM_TYPE_UINT32)
    else:
        assert param_decode(f, ptype) == value


def test_small_ints_live_in_the_low_bytes() -> None:
    assert param_bytes(-1, m.MAV_PARAM_TYPE_INT8) == b"\xff\x00\x00\x00"
    assert param_bytes(0x1234, m.MAV_PARAM_TYPE_UINT16) == b"\x34\x12\x00\x00"
    assert param_bytes(-1, INT32) == b"\xff\xff\xff\xff"
    # padding is ignored on decode, whichever convention the sender used
    assert param_decode(b"\xff\xff\xff\xff", m.MAV_PARAM_TYPE_INT8) == -1
    assert param_decode(b"\xff\xff\xff\xff", m.MAV_PARAM_TYPE_UINT8) == 255
    assert param_decode(b"\xfe\xff\x12\x34", m.MAV_PARAM_TYPE_INT16) == -2
    assert param_encode(1234, INT32) == struct.unpack("<f", struct.pack("<i", 1234))[0]


@pytest.mark.parametrize("value", [-1, 0x7FC00001, 2**31 - 1, 1234, 0, -(2**31)])
def test_nan_pattern_int32_survive_pymavlink_param_value(value: int) -> None:
    """The plain pymavlink path: a float built by param_encode, packed and unpacked."""
    f = param_encode(value, INT32)
    msg = m.MAVLink_param_value_message(
        param_id=b"SIM_TEST_INT", param_value=f, param_type=INT32, param_count=1, param_index=0
    )
    back = wire_round_trip(msg)
    assert param_decode(back.param_value, INT32) == value
    assert param_decode(param_value_bytes(back), INT32) == value


@pytest.mark.parametrize("value", [-5_000_000, -8_388_607, -4_194_305, 0x7F800001, 0x7FBFFFFF])
def test_signalling_nan_patterns_need_the_exact_messages(value: int) -> None:
    raw = struct.pack("<i", value)
    assert struct.pack("<f", struct.unpack("<f", raw)[0]) != raw  # a Python float loses it
    with pytest.raises(ValueError, match="signalling-NaN"):
        param_encode(value, INT32)
    for msg in (
        param_value_message("SIM_TEST_INT", value, INT32, 1, 0),
        param_set_message(1, 1, "SIM_TEST_INT", value, INT32),
    ):
        back = wire_round_trip(msg)
        assert param_value_bytes(back) == raw
        assert param_decode(param_value_bytes(back), INT32) == value
        assert param_decode(back.param_value, INT32) != value  # pymavlink's float has lost it
    # neighbours of the range are ordinary quiet NaNs or numbers
    assert param_decode(param_encode(-8_388_608, INT32), INT32) == -8_388_608
    assert param_decode(param_encode(-4_194_304, INT32), INT32) == -4_194_304


def test_exact_messages_survive_mavlink1_and_signing() -> None:
    back = wire_round_trip(param_value_message("X", -5_000_000, INT32, 1, 0), force_mavlink1=True)
    assert param_decode(param_value_bytes(back), INT32) == -5_000_000
    key = bytes(range(32))
    tx = m.MAVLink(None, srcSystem=1, srcComponent=1)
    tx.signing.secret_key, tx.signing.sign_outgoing, tx.signing.link_id = key, True, 1
    tx.signing.timestamp = 1000
    rx = m.MAVLink(None)
    rx.signing.secret_key = key
    parsed = rx.parse_buffer(param_value_message("X", -5_000_000, INT32, 1, 0).pack(tx))
    assert parsed is not None and parsed[0].get_signed()
    assert param_decode(param_value_bytes(parsed[0]), INT32) == -5_000_000


def test_param_value_bytes_of_a_built_message_and_others() -> None:
    built = m.MAVLink_param_value_message(b"X", 1.5, REAL32, 1, 0)
    assert param_value_bytes(built) == struct.pack("<f", 1.5)
    # trailing-zero truncation: a zero float with an empty id still yields 4 bytes
    zero = wire_round_trip(m.MAVLink_param_set_message(0, 0, b"", 0.0, 0))
    assert param_value_bytes(zero) == b"\x00\x00\x00\x00"
    with pytest.raises(ValueError):
        param_value_bytes(m.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3))


@settings(max_examples=200, deadline=None)
@given(st.floats(width=32, allow_nan=False, allow_infinity=False))
def test_real32_round_trip(value: float) -> None:
    f = param_encode(value, REAL32)
    assert f == value and param_decode(f, REAL32) == value
    back = wire_round_trip(param_value_message("MPC_XY_CRUISE", value, REAL32, 1, 0))
    assert back.param_value == value
    assert param_decode(param_value_bytes(back), REAL32) == value


def test_real32_rounds_to_float32_and_refuses_non_finite() -> None:
    assert param_encode(0.1, REAL32) == struct.unpack("<f", struct.pack("<f", 0.1))[0]
    for bad in [math.nan, math.inf, 1e39, True, "1.0"]:
        with pytest.raises(ValueError):
            param_encode(bad, REAL32)  # type: ignore[arg-type]
    assert math.isnan(param_decode(math.nan, REAL32))  # decoding is faithful


def test_param_refusals() -> None:
    for ptype, (lo, hi) in INT_TYPES.items():
        for bad in (lo - 1, hi + 1):
            with pytest.raises(ValueError, match="does not fit"):
                param_encode(bad, ptype)
        with pytest.raises(ValueError, match="must be an int"):
            param_encode(1.0, ptype)
        with pytest.raises(ValueError, match="bool"):
            param_encode(True, ptype)
    for ptype in (m.MAV_PARAM_TYPE_INT64, m.MAV_PARAM_TYPE_UINT64, m.MAV_PARAM_TYPE_REAL64, 0, 99):
        with pytest.raises(ValueError, match="4-byte"):
            param_encode(1, ptype)
        with pytest.raises(ValueError, match="4-byte"):
            param_decode(1.0, ptype)
    with pytest.raises(ValueError, match="3 bytes, expected 4"):
        param_decode(b"\x00\x00\x00", INT32)
    with pytest.raises(ValueError):
        param_value_message("NAME_TOO_LONG_FOR_MAV", 1, INT32, 1, 0)


def test_a_garbage_datagram_cannot_swallow_the_next_frames() -> None:
    """A bogus MAVLink 2 header announcing 255 bytes must not eat later datagrams."""
    tx, rx = new_parser(7, 1), new_parser()
    frame = m.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(tx)
    msgs, bad = parse_datagram(rx, bytes([0xFD, 255, 0, 0, 0, 1, 1, 0, 0, 0]))
    assert msgs == [] and bad
    msgs, bad = parse_datagram(rx, frame)
    assert [x.get_type() for x in msgs] == ["HEARTBEAT"] and not bad
    assert msgs[0].get_srcSystem() == 7


@settings(max_examples=300)
@given(st.binary(min_size=0, max_size=400))
def test_random_datagrams_never_raise_and_leave_the_parser_clean(junk: bytes) -> None:
    tx, rx = new_parser(3, 1), new_parser()
    parse_datagram(rx, junk)
    msgs, bad = parse_datagram(rx, m.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(tx))
    assert len(msgs) == 1 and not bad

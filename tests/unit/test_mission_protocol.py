"""The mission microservice's state machine (vehicle_sim.autopilot.mission_protocol) on a
fake clock: every rule of its docstring, and hypothesis over random valid sequences of
uploads, downloads and clears of the three plan types by two partners with lost and
duplicated messages, asserting the protocol's invariants (one final ACK decision per upload,
a download returns what was uploaded, ids change exactly when content changes, nothing
raises on any message)."""

from __future__ import annotations

import math
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import mavlink_ext as ext
from protocol.mavlink import mavlink2, new_parser, parse_datagram
from vehicle_sim.autopilot import mission_protocol as mp
from vehicle_sim.autopilot.mission_items import FENCE, MISSION, RALLY, plan_id

m = mavlink2
A = (0, 200, 190)  # (link, sysid, compid) of client A
B = (1, 201, 190)
LAT, LON = 473977420, 85455940


def _from(msg: Any, partner: tuple[int, int, int]) -> Any:
    """`msg` as the vehicle receives it from `partner` (packed and parsed)."""
    got, bad = parse_datagram(new_parser(), msg.pack(new_parser(partner[1], partner[2])))
    assert not bad and len(got) == 1
    return got[0]


def _wp(
    seq: int, t: int = MISSION, cmd: int = 16, z: float = 10.0, p1: float = 0.0, **kw: Any
) -> Any:
    frame = kw.pop("frame", m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    x, y = kw.pop("x", LAT + seq), kw.pop("y", LON)
    p2 = kw.pop("p2", 0.0)
    return m.MAVLink_mission_item_int_message(
        1, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, math.nan, x, y, z, t
    )


class Client:
    def __init__(self, server: mp.MissionServer, partner: tuple[int, int, int]) -> None:
        self.s, self.p = server, partner

    def send(self, msg: Any, t: float = 0.0) -> list[Any]:
        outs = self.s.handle(_from(msg, self.p), self.p[0], t)
        assert all(o.link == self.p[0] for o in outs)  # answers go back on the link asked on
        return [o.msg for o in outs]

    def upload(self, items: list[Any], t: int = MISSION) -> Any:
        out = self.send(m.MAVLink_mission_count_message(1, 1, len(items), t))
        while out and out[0].get_type() == "MISSION_REQUEST_INT":
            out = self.send(items[out[0].seq])
        assert len(out) == 1 and out[0].get_type() == "MISSION_ACK"
        return out[0]

    def download(self, t: int = MISSION) -> list[Any]:
        (count,) = self.send(m.MAVLink_mission_request_list_message(1, 1, t))
        assert count.get_type() == "MISSION_COUNT" and count.mission_type == t
        items = [
            self.send(m.MAVLink_mission_request_int_message(1, 1, s, t))[0]
            for s in range(count.count)
        ]
        self.send(m.MAVLink_mission_ack_message(1, 1, 0, t))
        return items


def _fields(msg: Any) -> tuple:
    return (msg.seq, msg.frame, msg.command, msg.x, msg.y, msg.z, msg.param1, msg.mission_type)


def test_upload_download_clear_and_ids():
    s = mp.MissionServer()
    a = Client(s, A)
    items = [_wp(i) for i in range(10)]
    ack = a.upload(items)
    assert (
        ack.type == m.MAV_MISSION_ACCEPTED
        and ack.target_system == 200
        and ack.target_component == 190
    )
    assert ack.opaque_id == s.ids[MISSION] == plan_id(s.plans[MISSION]) != 0
    assert [_fields(x) for x in a.download()] == [_fields(_from(x, A)) for x in items]
    assert s.take_changes() == {MISSION}
    assert a.upload(items).opaque_id == ack.opaque_id and s.take_changes() == set()  # same content
    (clear,) = a.send(m.MAVLink_mission_clear_all_message(1, 1, MISSION))
    assert clear.type == m.MAV_MISSION_ACCEPTED and s.plans[MISSION] == () and s.ids[MISSION] == 0


def test_count_zero_clears_and_too_many_is_no_space():
    s = mp.MissionServer()
    a = Client(s, A)
    a.upload([_wp(0)])
    assert a.upload([]).type == m.MAV_MISSION_ACCEPTED and s.plans[MISSION] == ()
    (ack,) = a.send(m.MAVLink_mission_count_message(1, 1, 501, MISSION))
    assert ack.type == m.MAV_MISSION_NO_SPACE and s.upload is None


def test_bad_items_end_the_upload_with_their_code_and_keep_the_plan():
    cases = [
        (_wp(0, cmd=m.MAV_CMD_DO_SET_SERVO), m.MAV_MISSION_UNSUPPORTED),
        (_wp(0, frame=m.MAV_FRAME_LOCAL_NED), m.MAV_MISSION_UNSUPPORTED_FRAME),
        (_wp(0, x=91 * 10**7), m.MAV_MISSION_INVALID_PARAM5_X),
        (_wp(0, y=-181 * 10**7), m.MAV_MISSION_INVALID_PARAM6_Y),
        (_wp(0, z=math.inf), m.MAV_MISSION_INVALID_PARAM7),
        (_wp(0, p1=-1.0), m.MAV_MISSION_INVALID_PARAM1),
        (_wp(0, p2=-3.0), m.MAV_MISSION_INVALID_PARAM2),
        (
            _wp(0, cmd=m.MAV_CMD_DO_JUMP, p1=7.0, frame=m.MAV_FRAME_MISSION),
            m.MAV_MISSION_INVALID_PARAM1,
        ),
        (_wp(0, cmd=m.MAV_CMD_NAV_RALLY_POINT), m.MAV_MISSION_UNSUPPORTED),
    ]
    for item, code in cases:
        s = mp.MissionServer()
        a = Client(s, A)
        good = a.upload([_wp(0), _wp(1)])
        out = a.send(m.MAVLink_mission_count_message(1, 1, 2, MISSION))
        (ack,) = a.send(item)
        assert ack.get_type() == "MISSION_ACK" and ack.type == code, (item, ack)
        assert s.ids[MISSION] == good.opaque_id and len(s.plans[MISSION]) == 2 and s.upload is None
        assert out[0].seq == 0


def test_fence_polygon_groups_must_add_up():
    s = mp.MissionServer()
    a = Client(s, A)
    inc = m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    poly = [_wp(i, FENCE, inc, p1=4.0, frame=m.MAV_FRAME_GLOBAL_INT) for i in range(4)]
    assert a.upload(poly, FENCE).type == m.MAV_MISSION_ACCEPTED
    short = [_wp(i, FENCE, inc, p1=4.0, frame=m.MAV_FRAME_GLOBAL_INT) for i in range(3)]
    assert a.upload(short, FENCE).type == m.MAV_MISSION_INVALID_PARAM1
    rally = [_wp(0, RALLY, m.MAV_CMD_NAV_RALLY_POINT)]
    assert a.upload(rally, RALLY).type == m.MAV_MISSION_ACCEPTED
    assert len(s.plans[FENCE]) == 4 and len(s.plans[RALLY]) == 1 and len(s.plans[MISSION]) == 0


def test_out_of_sequence_item_is_dropped_and_the_expected_one_requested_again():
    s = mp.MissionServer()
    a = Client(s, A)
    a.send(m.MAVLink_mission_count_message(1, 1, 3, MISSION))
    (req,) = a.send(_wp(2))
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    a.send(_wp(0))
    (req,) = a.send(_wp(0))  # a duplicate of the one before
    assert req.seq == 1


def test_timeouts_250_ms_five_retries_then_cancelled():
    s = mp.MissionServer()
    a = Client(s, A)
    a.send(m.MAVLink_mission_count_message(1, 1, 2, MISSION), t=10.0)
    assert s.poll(10.0 + 0.249) == []
    sent = []
    t = 10.0
    for _ in range(mp.MAX_RETRIES):
        t += mp.ITEM_TIMEOUT_S
        (out,) = s.poll(t)
        sent.append(out.msg)
    assert all(x.get_type() == "MISSION_REQUEST_INT" and x.seq == 0 for x in sent)
    (end,) = s.poll(t + mp.ITEM_TIMEOUT_S)
    assert end.msg.get_type() == "MISSION_ACK" and end.msg.type == m.MAV_MISSION_OPERATION_CANCELLED
    assert s.upload is None and s.poll(t + 5.0) == []
    assert math.isclose(t + mp.ITEM_TIMEOUT_S - 10.0, 1.5)


def test_an_item_resets_the_retry_count():
    s = mp.MissionServer()
    a = Client(s, A)
    a.send(m.MAVLink_mission_count_message(1, 1, 3, MISSION), t=0.0)
    for k in range(1, 5):
        s.poll(k * 0.25)
    a.send(_wp(0), t=1.1)
    for k in range(1, 6):
        (out,) = s.poll(1.1 + k * 0.25)
        assert out.msg.get_type() == "MISSION_REQUEST_INT" and out.msg.seq == 1


def test_another_partner_is_refused_while_an_upload_runs_and_reads_go_on():
    s = mp.MissionServer()
    a, b = Client(s, A), Client(s, B)
    a.send(m.MAVLink_mission_count_message(1, 1, 2, MISSION))
    (refusal,) = b.send(m.MAVLink_mission_count_message(1, 1, 1, MISSION))
    assert refusal.type == m.MAV_MISSION_DENIED and refusal.target_system == 201
    (refusal,) = b.send(m.MAVLink_mission_clear_all_message(1, 1, FENCE))
    assert refusal.type == m.MAV_MISSION_DENIED
    assert b.download() == []  # reads are answered during the upload
    a.send(_wp(0))
    assert a.send(_wp(1))[0].type == m.MAV_MISSION_ACCEPTED
    assert len(b.download()) == 2


def test_lost_final_ack_is_answered_again_and_cancel_ends_silently():
    s = mp.MissionServer()
    a = Client(s, A)
    ack = a.upload([_wp(0), _wp(1)])
    (again,) = a.send(_wp(1))
    assert (again.type, again.opaque_id) == (ack.type, ack.opaque_id)
    a.send(m.MAVLink_mission_count_message(1, 1, 2, MISSION))
    assert (
        a.send(m.MAVLink_mission_ack_message(1, 1, m.MAV_MISSION_OPERATION_CANCELLED, MISSION))
        == []
    )
    assert s.upload is None and s.ids[MISSION] == ack.opaque_id


def test_deprecated_request_and_float_items():
    s = mp.MissionServer()
    a = Client(s, A)
    a.send(m.MAVLink_mission_count_message(1, 1, 1, MISSION))
    item = m.MAVLink_mission_item_message(
        1,
        1,
        0,
        m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        16,
        0,
        1,
        0,
        0,
        0,
        math.nan,
        47.5,
        8.5,
        12.0,
        MISSION,
    )
    assert a.send(item)[0].type == m.MAV_MISSION_ACCEPTED
    (got,) = a.send(m.MAVLink_mission_request_message(1, 1, 0, MISSION))
    assert got.get_type() == "MISSION_ITEM_INT" and (got.x, got.y) == (475000000, 85000000)
    (bad,) = a.send(m.MAVLink_mission_request_int_message(1, 1, 5, MISSION))
    assert bad.type == m.MAV_MISSION_INVALID_SEQUENCE


# --------------------------------------------------------------- hypothesis

_TYPES = st.sampled_from([MISSION, FENCE, RALLY])


def _valid_items(t: int, n: int, salt: int) -> list[Any]:
    if t == MISSION:
        return [_wp(i, MISSION, 16, z=5.0 + salt) for i in range(n)]
    if t == RALLY:
        return [_wp(i, RALLY, m.MAV_CMD_NAV_RALLY_POINT, z=salt) for i in range(n)]
    return [
        _wp(
            i,
            FENCE,
            m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
            p1=1.0 + salt,
            frame=m.MAV_FRAME_GLOBAL_INT,
        )
        for i in range(n)
    ]


_OPS = st.lists(
    st.tuples(
        st.sampled_from(["upload", "download", "clear", "garbage"]),
        _TYPES,
        st.integers(0, 6),
        st.integers(0, 3),
        st.sampled_from([A, B]),
        st.lists(st.floats(0, 1), min_size=8, max_size=8),
    ),
    max_size=12,
)


@settings(max_examples=150, deadline=None)
@given(_OPS, st.floats(0.0, 0.5))
def test_random_sequences_keep_the_protocol_invariants(ops, loss):
    s = mp.MissionServer()
    t = 0.0
    truth = {k: () for k in (MISSION, FENCE, RALLY)}
    ids = {k: 0 for k in truth}
    for op, typ, n, salt, who, dice in ops:
        before = dict(truth)
        c = Client(s, who)
        t += 1.0
        if op == "upload":
            items = _valid_items(typ, n, salt)
            acks = _lossy_upload(s, c, items, typ, t, loss, dice)
            assert len({(a.type, a.opaque_id) for a in acks}) <= 1  # one decision
            assert all(a.mission_type == typ for a in acks)
            if acks and acks[-1].type == m.MAV_MISSION_ACCEPTED:
                truth[typ] = tuple(_fields(_from(x, who)) for x in items)
            t += 5.0
            s.poll(t)
        elif op == "clear":
            (ack,) = c.send(m.MAVLink_mission_clear_all_message(1, 1, typ), t)
            assert ack.type == m.MAV_MISSION_ACCEPTED
            truth[typ] = ()
        elif op == "garbage":
            c.send(m.MAVLink_mission_ack_message(1, 1, 0, typ), t)
            c.send(_wp(n, typ), t)
            c.send(m.MAVLink_mission_request_int_message(1, 1, n, typ), t)
        for k in truth:
            assert tuple(_fields(x) for x in Client(s, A).download(k)) == truth[k]
            new_id = s.ids[k]
            assert new_id == plan_id(s.plans[k]) and (new_id == 0) == (truth[k] == ())
            assert (new_id != ids[k]) == (truth[k] != before[k])  # exactly when content changed
            ids[k] = new_id


def _lossy_upload(s, c, items, typ, t, loss, dice) -> list[Any]:
    """An upload where each of our sends may be lost or duplicated (dice), retried on
    timeout like a client does; returns the ACKs received."""
    acks: list[Any] = []
    i = 0

    def roll() -> float:
        nonlocal i
        i += 1
        return dice[i % len(dice)]

    out = c.send(m.MAVLink_mission_count_message(1, 1, len(items), typ), t)
    for _ in range(60):
        acks += [x for x in out if x.get_type() == "MISSION_ACK"]
        reqs = [x for x in out if x.get_type() == "MISSION_REQUEST_INT"]
        if acks and not reqs:
            break
        t += 0.1
        if reqs and roll() >= loss:
            msg = items[reqs[-1].seq]
            out = c.send(msg, t)
            if roll() < loss:  # duplicated
                out += c.send(msg, t)
        else:
            out = [o.msg for o in s.poll(t + 0.2)]
            t += 0.2
    return acks


def test_nothing_raises_on_any_mission_message_with_any_fields():
    s = mp.MissionServer()
    for cls in (
        m.MAVLink_mission_count_message,
        m.MAVLink_mission_request_list_message,
        m.MAVLink_mission_request_int_message,
        m.MAVLink_mission_clear_all_message,
        ext.MAVLink_mission_ack_message,
    ):
        for t in (0, 1, 2, 3, 254, 255):
            args = [1, 1, 3, t] if cls is not m.MAVLink_mission_request_list_message else [1, 1, t]
            if cls is m.MAVLink_mission_clear_all_message:
                args = [1, 1, t]
            s.handle(_from(cls(*args), A), 0, 0.0)
    bad = m.MAVLink_mission_item_int_message(
        1,
        1,
        0,
        77,
        65535,
        9,
        9,
        math.nan,
        math.inf,
        -math.inf,
        1e38,
        -(2**31),
        2**31 - 1,
        math.nan,
        0,
    )
    s.handle(_from(bad, A), 0, 0.0)
    s.handle(_from(m.MAVLink_mission_count_message(1, 1, 1, MISSION), A), 0, 0.0)
    (ack,) = s.handle(_from(bad, A), 0, 0.0)
    assert ack.msg.type == m.MAV_MISSION_UNSUPPORTED

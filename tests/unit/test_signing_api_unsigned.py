"""--api-unsigned-loopback at the parser (protocol.signing, allow_unsigned): a
signing link that also takes unsigned messages still signs what it sends and
still refuses wrong signatures and replays. Pure: frames built in memory."""

from __future__ import annotations

from protocol.mavlink import mavlink2, new_parser, parse_datagram
from protocol.signing import EPOCH_2015_UNIX_S, SignedParser, make_parser, pack

m = mavlink2
KEY = bytes(range(32))
NOW = EPOCH_2015_UNIX_S + 12 * 365 * 86400.0


def _arm(sender: m.MAVLink) -> bytes:
    return m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(sender)


def test_unsigned_is_taken_in_and_counted_the_rest_as_strict_as_ever() -> None:
    api = make_parser(KEY, 1, 1, lambda: NOW, link_id=0, allow_unsigned=True)
    assert isinstance(api, SignedParser)
    mavsdk = new_parser(245, 190)  # MAVSDK cannot sign
    for _ in range(3):
        msgs, bad = parse_datagram(api, _arm(mavsdk))
        assert [x.get_type() for x in msgs] == ["COMMAND_LONG"] and not bad
    assert api.unsigned_accepted == 3
    # signed with another key: refused, not taken as "unsigned"
    assert parse_datagram(api, _arm(SignedParser(bytes(32), 250, 190, lambda: NOW))) == ([], True)
    # signed with the key: accepted once, a replay refused
    frame = _arm(SignedParser(KEY, 250, 190, lambda: NOW))
    assert len(parse_datagram(api, frame)[0]) == 1
    assert parse_datagram(api, frame) == ([], True)
    # an old stream (a recording replayed): refused
    assert parse_datagram(api, _arm(SignedParser(KEY, 251, 190, lambda: NOW - 600))) == ([], True)
    assert api.rejected == {"unsigned": 0, "bad_signature": 1, "replay": 2}
    assert api.unsigned_accepted == 3


def test_what_such_a_link_sends_is_signed() -> None:
    api = make_parser(KEY, 1, 1, lambda: NOW, allow_unsigned=True)
    frame = pack(api, m.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    assert frame[0] == 0xFD and frame[2] & 0x01  # MAVLink 2, signed
    strict = SignedParser(KEY, 250, 190, lambda: NOW)
    assert len(parse_datagram(strict, frame)[0]) == 1


def test_without_the_flag_unsigned_is_refused() -> None:
    gcs_link = make_parser(KEY, 1, 1, lambda: NOW, link_id=1)
    assert parse_datagram(gcs_link, _arm(new_parser(245, 190))) == ([], True)
    assert gcs_link.rejected["unsigned"] == 1 and gcs_link.unsigned_accepted == 0

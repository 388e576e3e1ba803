"""MAVLink 2 signing (protocol.signing): key files and the parser's rules, pure."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from protocol.mavlink import mavlink2, new_parser, parse_datagram
from protocol.signing import (
    EPOCH_2015_UNIX_S,
    SignedParser,
    SigningKeyError,
    key_from_passphrase,
    load_key,
    signing_timestamp,
    write_key,
)

m = mavlink2
KEY = bytes(range(32))
NOW = EPOCH_2015_UNIX_S + 12 * 365 * 86400.0  # some time in 2027


def _arm(sender: m.MAVLink) -> bytes:
    return m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(sender)


def _vehicle(clock: list[float]) -> SignedParser:
    return SignedParser(KEY, 1, 1, lambda: clock[0])


def test_signed_messages_with_the_key_are_accepted_in_order() -> None:
    clock = [NOW]
    rx, tx = _vehicle(clock), SignedParser(KEY, 250, 190, lambda: clock[0])
    for _ in range(3):
        msgs, bad = parse_datagram(rx, _arm(tx))
        assert [x.get_type() for x in msgs] == ["COMMAND_LONG"] and not bad
    assert rx.rejected == {"unsigned": 0, "bad_signature": 0, "replay": 0}


def test_unsigned_wrong_key_and_replayed_messages_are_rejected_and_counted() -> None:
    clock = [NOW]
    rx = _vehicle(clock)
    assert parse_datagram(rx, _arm(new_parser(250, 190))) == ([], True)
    assert parse_datagram(rx, _arm(SignedParser(bytes(32), 250, 190, lambda: NOW))) == ([], True)
    tx = SignedParser(KEY, 250, 190, lambda: clock[0])
    frame = _arm(tx)
    assert len(parse_datagram(rx, frame)[0]) == 1
    assert parse_datagram(rx, frame) == ([], True)  # the same frame again: a replay
    assert rx.rejected == {"unsigned": 1, "bad_signature": 1, "replay": 1}


def test_a_new_stream_more_than_a_minute_old_is_a_replay() -> None:
    rx = _vehicle([NOW])
    old = SignedParser(KEY, 250, 190, lambda: NOW - 120.0)
    assert parse_datagram(rx, _arm(old)) == ([], True)
    recent = SignedParser(KEY, 251, 190, lambda: NOW - 30.0)
    assert len(parse_datagram(rx, _arm(recent))[0]) == 1
    assert rx.rejected["replay"] == 1


def test_a_forged_future_timestamp_does_not_lock_out_the_real_sender() -> None:
    clock = [NOW]
    rx = _vehicle(clock)
    forger = SignedParser(bytes(32), 250, 190, lambda: NOW + 86400.0)  # wrong key, far future
    assert parse_datagram(rx, _arm(forger)) == ([], True)
    genuine = SignedParser(KEY, 250, 190, lambda: clock[0])
    assert len(parse_datagram(rx, _arm(genuine))[0]) == 1
    assert rx.rejected["bad_signature"] == 1


def test_outgoing_timestamps_follow_the_wall_clock_and_never_go_back() -> None:
    clock = [NOW]
    tx = _vehicle(clock)
    assert tx.signing.timestamp == signing_timestamp(NOW)
    clock[0] = NOW + 10.0
    tx.refresh_clock()
    assert tx.signing.timestamp == signing_timestamp(NOW + 10.0)
    clock[0] = NOW
    tx.refresh_clock()
    assert tx.signing.timestamp == signing_timestamp(NOW + 10.0)


def test_key_files(tmp_path: Path) -> None:
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    raw.chmod(0o600)
    assert load_key(raw) == KEY
    hexed = tmp_path / "hex.key"
    assert write_key(hexed, KEY) == KEY
    assert os.stat(hexed).st_mode & 0o777 == 0o600
    assert load_key(hexed) == KEY
    with pytest.raises(SigningKeyError, match="exists already"):
        write_key(hexed)
    fresh = tmp_path / "fresh.key"
    key = write_key(fresh)
    assert len(key) == 32 and key != KEY and load_key(fresh) == key
    # MAVProxy's `signing key simsecret` key is sha256("simsecret")
    assert key_from_passphrase("simsecret").hex() == (
        "99fa2a2d5973e681f401edb35f21fcc6dbb7adb9584080ad1bd1955f09320b30"
    )


def test_key_files_refused_with_the_file_named(tmp_path: Path) -> None:
    open_key = tmp_path / "open.key"
    open_key.write_bytes(KEY)
    open_key.chmod(0o644)
    with pytest.raises(SigningKeyError, match=r"open\.key.*accessible to others.*chmod 600"):
        load_key(open_key)
    short = tmp_path / "short.key"
    short.write_bytes(b"abc")
    short.chmod(0o600)
    with pytest.raises(SigningKeyError, match=r"short\.key.*32 raw bytes or 64 hex"):
        load_key(short)
    with pytest.raises(SigningKeyError, match=r"missing\.key.*cannot read"):
        load_key(tmp_path / "missing.key")

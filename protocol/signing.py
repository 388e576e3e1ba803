"""MAVLink 2 message signing: the key file, and parsers that enforce it.

A key is a 32-byte secret shared by the vehicles and the ground station
(mavlink.io/en/guide/message_signing.html). `--signing-key FILE` reads it from
a file that holds either the 32 raw bytes or 64 hexadecimal characters, and
that no one but its owner may read (mode 600, like an ssh key): a key readable
by others is refused. `swarm-sitl keygen FILE` writes a fresh one. MAVProxy's
`signing key PASSPHRASE` uses sha256(PASSPHRASE) as the key, so
`key_from_passphrase` gives the file that lets MAVProxy talk to our vehicles.

With a key, a link's parser accepts a message only if
- it is signed with this key (the 48-bit SHA-256 signature matches), and
- its 48-bit timestamp (10 us units since 2015-01-01 00:00 UTC) is newer than
  the last one accepted from the same (link id, system, component) stream, and
  a new stream's first timestamp is at most one minute older than ours
  (replays are refused).
Unsigned, wrongly signed and replayed messages come out of the parser as
rejections, counted by kind in `SignedParser.rejected`.

`allow_unsigned=True` (a vehicle's API link with `--api-unsigned-loopback`,
for MAVSDK, which cannot sign) takes unsigned messages in as well, counted in
`SignedParser.unsigned_accepted`; signed ones are checked as always, so a
wrong signature or a replay is still refused, and what the link sends is still
signed. Whoever can send to such a link can command the vehicle unsigned: the
command line allows it only on a link bound to a loopback address.

pymavlink's own check records a stream's timestamp before it compares the
signature, so one forged frame with a far-future timestamp would lock out the
genuine sender; `SignedParser` checks the signature first and only then moves
the stream's timestamp.

The signing clock is the wall clock by necessity (the protocol's replay window
is in real time); the caller passes it in (`now_unix_s`).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Final

from protocol.mavlink import mavlink2, new_parser

KEY_BYTES: Final = 32
EPOCH_2015_UNIX_S: Final = 1_420_070_400
REPLAY_WINDOW_10US: Final = 60 * 100_000
"""A new stream may start at most one minute behind our own timestamp."""


class SigningKeyError(ValueError):
    """A key file that cannot be used; the message names the file and why."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


def signing_timestamp(now_unix_s: float) -> int:
    """The MAVLink signing timestamp (10 us units since 2015-01-01) at a Unix time."""
    return max(0, int((now_unix_s - EPOCH_2015_UNIX_S) * 100_000))


def key_from_passphrase(passphrase: str) -> bytes:
    """The key MAVProxy's `signing key PASSPHRASE` uses."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key(path: str | Path) -> bytes:
    """The 32-byte secret in `path` (raw or hex); SigningKeyError otherwise."""
    p = Path(path)
    try:
        st = p.stat()
        data = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(p, f"cannot read the signing key ({exc.strerror})") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningKeyError(
            p,
            f"the signing key is accessible to others (mode {stat.S_IMODE(st.st_mode):o}); "
            f"run: chmod 600 {p}",
        )
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningKeyError(
        p, f"a signing key is {KEY_BYTES} raw bytes or {2 * KEY_BYTES} hex characters"
    )


def write_key(path: str | Path, key: bytes | None = None) -> bytes:
    """Write `key` (a fresh random one by default) as hex to a new mode-600 file."""
    p = Path(path)
    key = secrets.token_bytes(KEY_BYTES) if key is None else key
    if len(key) != KEY_BYTES:
        raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise SigningKeyError(p, "exists already; not overwriting a key") from None
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return key


class SignedParser(mavlink2.MAVLink):
    """A MAVLink 2 parser/packer that signs what it packs and accepts only
    messages signed with its key, newer than the last of their stream."""

    def __init__(
        self,
        key: bytes,
        sysid: int,
        compid: int,
        now_unix_s: Callable[[], float],
        link_id: int = 0,
        allow_unsigned: bool = False,
    ) -> None:
        super().__init__(None, srcSystem=sysid, srcComponent=compid)
        self.allow_unsigned = allow_unsigned
        self.unsigned_accepted = 0
        self.robust_parsing = True
        self.now_unix_s = now_unix_s
        self._last_check_failed = False
        self.signing.secret_key = key
        self.signing.link_id = link_id
        self.signing.sign_outgoing = True
        self.signing.timestamp = signing_timestamp(now_unix_s())
        self.signing.allow_unsigned_callback = self._unsigned
        self.rejected: dict[str, int] = {"unsigned": 0, "bad_signature": 0, "replay": 0}

    def _unsigned(self, mav: object, msg_id: int) -> bool:
        # pymavlink asks this for unsigned frames and for frames whose check
        # failed; check_signature below has already counted the latter
        if self._last_check_failed:
            self._last_check_failed = False
            return False
        if self.allow_unsigned:
            self.unsigned_accepted += 1
            return True
        self.rejected["unsigned"] += 1
        return False

    def refresh_clock(self) -> None:
        """Keep the outgoing timestamp on the wall clock (it never goes back)."""
        self.signing.timestamp = max(self.signing.timestamp, signing_timestamp(self.now_unix_s()))

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        assert key is not None
        expected = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            self.rejected["bad_signature"] += 1
            self._last_check_failed = True
            return False
        timestamp = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream)
        self.refresh_clock()
        too_old = (
            timestamp <= last
            if last is not None
            else timestamp + REPLAY_WINDOW_10US < self.signing.timestamp
        )
        if too_old:
            self.rejected["replay"] += 1
            self._last_check_failed = True
            return False
        self.signing.stream_timestamps[stream] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True


def pack(parser: mavlink2.MAVLink, msg: mavlink2.MAVLink_message) -> bytes:
    """`msg` packed by `parser` with the link's next sequence number (signed, on
    the wall clock, if it is a SignedParser).

    pymavlink advances the sequence in `MAVLink.send`, not in `pack`; without
    this step every frame went out with sequence 0, and a client that counts
    gaps in it (pymavlink's `mav_loss`, MAVProxy's link report, QGroundControl's
    link quality) saw a link losing 255 of every 256 messages."""
    if isinstance(parser, SignedParser):
        parser.refresh_clock()
    data = bytes(msg.pack(parser))
    parser.seq = (parser.seq + 1) % 256
    return data


def make_parser(
    key: bytes | None,
    sysid: int = 0,
    compid: int = 0,
    now_unix_s: Callable[[], float] | None = None,
    link_id: int = 0,
    allow_unsigned: bool = False,
) -> mavlink2.MAVLink:
    """A signing parser with a key (`allow_unsigned`: unsigned messages too),
    the plain robust parser without one."""
    if key is None:
        return new_parser(sysid, compid)
    import time

    return SignedParser(key, sysid, compid, now_unix_s or time.time, link_id, allow_unsigned)

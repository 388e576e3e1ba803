"""One MAVLink 2 endpoint over UDP: a bound local port, a remote to send to.

The network layer only: pymavlink's `MAVLink` object packs and parses, this
class owns the socket. Like PX4 SITL, a link sends to a configured remote and
also answers whoever last talked to it (so a client on another port works).
Malformed datagrams are counted and dropped, never raised.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import Any

from protocol.impair import DelayLine, Impairment
from protocol.mavlink import parse_datagram
from protocol.signing import SignedParser, make_parser, pack

RCVBUF_BYTES = 1 << 20
"""Receive buffer asked of the kernel (it may grant less): the loop reads once a
tick, and a burst (a parameter download, a flood) must not overflow in between."""
MAX_DATAGRAMS_PER_RECEIVE = 200
"""Per link and call (once or twice a tick): 20,000 datagrams/s at 100 Hz, far
above any client's needs; beyond it a flood waits in (and overflows) the
socket buffer instead of stealing the control loop's time."""
MAX_DATAGRAM_BYTES = 1472
"""Several messages share one datagram (`send_batch`) up to this size: an
Ethernet MTU's UDP payload, so a link across machines never fragments."""
MAX_PEERS = 4
"""Learned reply addresses kept per link (a flood from many ports cannot grow it)."""


def udp_socket(local: tuple[str, int]) -> socket.socket:
    """A link's UDP socket, bound to `local`, non-blocking. Without SO_REUSEADDR:
    a second process on the same port (a vehicle started twice) is refused, not
    given half the traffic."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
    try:
        sock.bind(local)
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    return sock


class UdpMavLink:
    def __init__(
        self,
        sock: Any,
        remote: tuple[str, int],
        sysid: int,
        compid: int,
        signing_key: bytes | None = None,
        link_id: int = 0,
        impairment: Impairment | None = None,
        accept_unsigned: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """`sock`: the bound socket (`udp_socket`, or a test's stand-in with
        recvfrom / sendto / fileno / close); `UdpMavLink.open` binds one.
        With `signing_key`, everything sent is signed (MAVLink 2 link id
        `link_id`) and only messages signed with that key are taken in
        (`accept_unsigned`: unsigned ones too, protocol.signing).
        `impairment` drops and delays incoming datagrams (protocol.impair) on
        `clock`."""
        self._line: DelayLine[tuple[bytes, tuple[str, int]]] | None = (
            DelayLine(impairment) if impairment is not None and impairment.active else None
        )
        self.sock = sock
        self.clock = clock
        self.remote = remote
        # the configured remote plus the few addresses that talked to us last
        self.peers: list[tuple[str, int]] = [remote]
        self.mav = make_parser(
            signing_key, sysid, compid, link_id=link_id, allow_unsigned=accept_unsigned
        )
        self.bad_datagrams = 0
        self.sent = 0

    @classmethod
    def open(cls, local: tuple[str, int], remote: tuple[str, int], *args: Any, **kwargs: Any) -> UdpMavLink:
        """A link on a UDP socket bound to `local` (OSError if it cannot be)."""
        return cls(udp_socket(local), remote, *args, **kwargs)

    def fileno(self) -> int:
        return self.sock.fileno()

    @property
    def holds_delayed(self) -> bool:
        """Datagrams may come due with none arriving (an impairment's delay line)."""
        return self._line is not None

    def signing_rejections(self) -> dict[str, int]:
        """Messages refused for signing, by kind (empty without a key)."""
        return dict(self.mav.rejected) if isinstance(self.mav, SignedParser) else {}

    @property
    def unsigned_accepted(self) -> int:
        """Unsigned messages taken in on a signing link that accepts them."""
        return self.mav.unsigned_accepted if isinstance(self.mav, SignedParser) else 0

    def send(self, msg: Any) -> None:
        self._sendto(pack(self.mav, msg))

    def send_batch(self, msgs: list[Any]) -> None:
        """The messages of one tick in as few datagrams as fit (as PX4 does):
        one syscall instead of several, here and at the receiver."""
        chunks: list[bytes] = []
        size = 0
        for msg in msgs:
            data = pack(self.mav, msg)
            if chunks and size + len(data) > MAX_DATAGRAM_BYTES:
                self._sendto(b"".join(chunks))
                chunks, size = [], 0
            chunks.append(data)
            size += len(data)
        if chunks:
            self._sendto(b"".join(chunks))

    def _sendto(self, data: bytes) -> None:
        for peer in self.peers:
            try:
                self.sock.sendto(data, peer)
                self.sent += 1
            except OSError:
                pass  # nobody listening there yet (ICMP refused): not an error for UDP

    def receive(self) -> list[tuple[Any, tuple[str, int]]]:
        """The complete messages waiting on the socket (up to
        MAX_DATAGRAMS_PER_RECEIVE datagrams), with their sender addresses."""
        out: list[tuple[Any, tuple[str, int]]] = []
        for data, addr in self._datagrams():
            good, bad = parse_datagram(self.mav, data)
            if bad:
                self.bad_datagrams += 1
            if good and addr not in self.peers:
                self.peers.append(addr)
                if len(self.peers) > MAX_PEERS + 1:
                    del self.peers[1]  # forget the oldest learned peer, keep the remote
            out.extend((m, addr) for m in good)
        return out

    def _datagrams(self) -> list[tuple[bytes, tuple[str, int]]]:
        got = []
        for _ in range(MAX_DATAGRAMS_PER_RECEIVE):  # a flood cannot stall the tick
            try:
                got.append(self.sock.recvfrom(65535))
            except OSError:  # BlockingIOError (nothing more), or an ICMP error
                break
        if self._line is None:
            return got
        now = self.clock()
        for item in got:
            self._line.push(now, item)
        return self._line.due(now)

    def close(self) -> None:
        self.sock.close()

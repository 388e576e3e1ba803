"""A vehicle's MAVLink link (vehicle_sim.node.mav_link) around a stand-in
socket and a fake clock: what it learns of its peers, how it batches, what it
counts, and the impairment's delay on the injected clock."""

from __future__ import annotations

from collections import deque
from typing import Any

from protocol.impair import Impairment
from protocol.mavlink import mavlink2 as m
from protocol.mavlink import new_parser, parse_datagram
from vehicle_sim.node.mav_link import MAX_DATAGRAM_BYTES, MAX_PEERS, UdpMavLink

REMOTE = ("127.0.0.1", 14541)


class FakeSocket:
    def __init__(self) -> None:
        self.inbox: deque[tuple[bytes, tuple[str, int]]] = deque()
        self.out: list[tuple[bytes, tuple[str, int]]] = []

    def recvfrom(self, _n: int) -> tuple[bytes, tuple[str, int]]:
        if not self.inbox:
            raise BlockingIOError
        return self.inbox.popleft()

    def sendto(self, data: bytes, addr: tuple[str, int]) -> None:
        self.out.append((data, addr))

    def fileno(self) -> int:
        return -1

    def close(self) -> None:
        pass


def _beat(sysid: int = 255) -> bytes:
    msg = m.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    return bytes(msg.pack(m.MAVLink(None, srcSystem=sysid, srcComponent=190)))


def test_peers_are_learned_and_bounded_and_the_remote_is_kept() -> None:
    sock = FakeSocket()
    link = UdpMavLink(sock, REMOTE, 1, 1)
    for port in range(20000, 20010):
        sock.inbox.append((_beat(), ("127.0.0.1", port)))
    got = link.receive()
    assert len(got) == 10
    assert link.peers[0] == REMOTE and len(link.peers) == MAX_PEERS + 1
    assert link.peers[1:] == [("127.0.0.1", p) for p in range(20006, 20010)]  # the newest


def test_garbage_is_counted_and_never_learned_as_a_peer() -> None:
    sock = FakeSocket()
    link = UdpMavLink(sock, REMOTE, 1, 1)
    sock.inbox.append((b"\xfd\x09garbage", ("10.0.0.9", 1)))
    assert link.receive() == [] and link.bad_datagrams == 1 and link.peers == [REMOTE]


def test_a_batch_is_split_where_a_datagram_would_pass_the_mtu() -> None:
    sock = FakeSocket()
    link = UdpMavLink(sock, REMOTE, 1, 1)
    msgs = [m.MAVLink_statustext_message(6, b"x" * 50) for _ in range(40)]
    link.send_batch(msgs)
    assert len(sock.out) > 1 and all(len(d) <= MAX_DATAGRAM_BYTES for d, _ in sock.out)
    parser = new_parser()
    assert sum(len(parse_datagram(parser, d)[0]) for d, _ in sock.out) == 40


def test_an_impaired_link_delivers_late_on_its_clock() -> None:
    now = [0.0]
    sock = FakeSocket()
    imp = Impairment(0.0, 0.2, seed=1)
    link = UdpMavLink(sock, REMOTE, 1, 1, impairment=imp, clock=lambda: now[0])
    sock.inbox.append((_beat(), ("127.0.0.1", 20000)))
    assert link.receive() == []  # not yet
    now[0] = 0.19
    assert link.receive() == []
    now[0] = 0.21
    got: list[Any] = link.receive()
    assert [msg.get_type() for msg, _ in got] == ["HEARTBEAT"]

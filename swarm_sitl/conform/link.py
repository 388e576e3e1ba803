"""The conformance client's transport: ENDPOINT strings and the socket behind one.

Forms (pymavlink's mavutil meanings, our own socket code):

    udpin:HOST:PORT   bind HOST:PORT and listen; replies go to the address last heard from
    udp:HOST:PORT     the same (as in mavutil)
    udpout:HOST:PORT  send to HOST:PORT (we speak first), replies come to our ephemeral port
    tcp:HOST:PORT     connect to a TCP server (e.g. ArduPilot SITL's 5760)

Own code rather than mavutil: mavutil switches one process-wide dialect, parses
a UDP datagram as a continuation of the previous one (protocol.mavlink
.parse_datagram starts each datagram afresh) and turns socket errors into
retries. Frames are parsed and packed by pymavlink.

Every problem with the endpoint itself (its form, an unknown host, a port out of
range, a bind or connect that fails) is an `EndpointError` with one line.
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass
from typing import Any, Literal

from protocol.mavlink import parse_datagram

Kind = Literal["udpin", "udpout", "tcp"]
_KINDS: dict[str, Kind] = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp"}
FORMS = "udpin:HOST:PORT, udp:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT"


class EndpointError(Exception):
    """An endpoint that cannot be used: one line for the user."""


@dataclass(frozen=True)
class Endpoint:
    kind: Kind
    host: str
    port: int
    text: str


def parse_endpoint(text: str) -> Endpoint:
    """`udpin:0.0.0.0:14540` -> Endpoint; EndpointError naming what is wrong."""
    scheme, sep, rest = text.partition(":")
    kind = _KINDS.get(scheme.lower()) if sep else None
    if kind is None:
        raise EndpointError(f"endpoint {text!r}: expected {FORMS}")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host or not port_text:
        raise EndpointError(f"endpoint {text!r}: expected {scheme}:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise EndpointError(f"endpoint {text!r}: port {port_text!r} is not a number") from None
    if not 1 <= port <= 65535:
        raise EndpointError(f"endpoint {text!r}: port {port} is outside 1..65535")
    return Endpoint(kind, host.strip("[]"), port, text)


def _resolve(ep: Endpoint) -> tuple[str, int]:
    try:
        infos = socket.getaddrinfo(ep.host, ep.port, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise EndpointError(f"endpoint {ep.text!r}: cannot resolve {ep.host!r} ({exc})") from None
    host, port = infos[0][4][:2]
    return str(host), int(port)


class Link:
    """One open endpoint: whole MAVLink frames in, packed frames out."""

    def __init__(self, ep: Endpoint, parser: Any) -> None:
        self.endpoint = ep
        self.parser = parser
        self.peer: tuple[str, int] | None = None
        addr = _resolve(ep)
        try:
            if ep.kind == "tcp":
                self.sock = socket.create_connection(addr, timeout=5.0)
                self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self.peer = addr
            else:
                self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                if ep.kind == "udpin":
                    self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                    self.sock.bind(addr)
                else:
                    self.peer = addr
        except OSError as exc:
            verb = {"tcp": "connect to", "udpin": "bind", "udpout": "open"}[ep.kind]
            raise EndpointError(
                f"endpoint {ep.text!r}: cannot {verb} {addr[0]}:{addr[1]} ({exc.strerror or exc})"
            ) from None
        self.sock.setblocking(False)
        self.bad_datagrams = 0

    def send(self, data: bytes) -> bool:
        """Send a packed frame; False if there is nobody to send to yet (udpin)."""
        if self.peer is None:
            return False
        try:
            if self.endpoint.kind == "tcp":
                self.sock.sendall(data)
            else:
                self.sock.sendto(data, self.peer)
        except (BlockingIOError, ConnectionRefusedError):
            return False  # UDP: an ICMP refusal of an earlier datagram; TCP: buffer full
        except OSError as exc:
            raise EndpointError(f"endpoint {self.endpoint.text!r}: send failed ({exc})") from None
        return True

    def receive(self, timeout_s: float) -> list[Any]:
        """The messages that arrive within timeout_s (returns at the first batch)."""
        import select

        deadline = time.monotonic() + max(timeout_s, 0.0)
        while True:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.sock], [], [], max(left, 0.0))
            if not ready:
                return []
            msgs = self._read()
            if msgs or left <= 0.0:
                return msgs

    def _read(self) -> list[Any]:
        out: list[Any] = []
        while True:
            try:
                if self.endpoint.kind == "tcp":
                    data = self.sock.recv(65536)
                    if not data:
                        raise EndpointError(f"endpoint {self.endpoint.text!r}: connection closed")
                    out.extend(
                        m
                        for m in self.parser.parse_buffer(data) or []
                        if m.get_type() != "BAD_DATA"
                    )
                    continue
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:
                continue  # udpout: nobody listens there (yet)
            except OSError as exc:
                raise EndpointError(
                    f"endpoint {self.endpoint.text!r}: receive failed ({exc})"
                ) from None
            msgs, bad = parse_datagram(self.parser, data)
            self.bad_datagrams += bad
            if msgs and self.endpoint.kind == "udpin":
                self.peer = (addr[0], addr[1])
            out.extend(msgs)

    def close(self) -> None:
        self.sock.close()

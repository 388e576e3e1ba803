"""Opening zenoh sessions the one way this project does it: explicit `tcp/`
endpoints, multicast scouting and gossip off (Docker and most labs have no
multicast; tests run side by side on loopback).

The ground station runs the router inside its process (`router_config`), so
there is no daemon to install; vehicles are clients (`client_config`).
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import time
from collections.abc import Callable, Sequence

import zenoh


def _base(mode: str) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    return cfg


def router_config(listen: Sequence[str]) -> zenoh.Config:
    cfg = _base("router")
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    return cfg


def client_config(connect: Sequence[str]) -> zenoh.Config:
    cfg = _base("client")
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return cfg


def open_session(
    cfg: zenoh.Config | Callable[[], zenoh.Config],
    retry_for_s: float = 0.0,
    should_stop: Callable[[], bool] = lambda: False,
) -> zenoh.Session:
    """Open a session; with `retry_for_s`, keep trying (a client may start before
    its router) until it connects, the time is up, or `should_stop()`."""
    deadline = time.monotonic() + retry_for_s
    while True:
        try:
            return zenoh.open(cfg() if callable(cfg) else cfg)
        except zenoh.ZError:
            if time.monotonic() > deadline or should_stop():
                raise
            time.sleep(0.2)


class WakingSubscriber:
    """A zenoh subscriber whose arrivals also wake `select()`.

    zenoh delivers on its own threads; the callback only appends the payload
    bytes to a thread-safe queue and writes one byte to a pipe, so a
    single-threaded loop can wait on MAVLink sockets and zenoh together, with
    no polling interval in the way (this is what makes lockstep fast).
    """

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self._queue: queue.SimpleQueue[tuple[float, bytes]] = queue.SimpleQueue()
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._queue.put((time.monotonic(), sample.payload.to_bytes()))
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self._w, b"\0")

    def fileno(self) -> int:
        return self._r

    def drain(self) -> list[bytes]:
        """Everything that arrived since the last call, oldest first."""
        return [data for _, data in self.drain_stamped()]

    def drain_stamped(self) -> list[tuple[float, bytes]]:
        """The same with the CLOCK_MONOTONIC time each sample arrived."""
        with contextlib.suppress(BlockingIOError, OSError):
            while os.read(self._r, 4096):
                pass
        out = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return out

    def undeclare(self) -> None:
        with contextlib.suppress(Exception):
            self._sub.undeclare()
        for fd in (self._r, self._w):
            with contextlib.suppress(OSError):
                os.close(fd)

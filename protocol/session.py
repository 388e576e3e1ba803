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
from typing import Any

import zenoh

from protocol.impair import DelayLine, Impairment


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


SINGLE_WORKER_RUNTIME = (
    "(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), "
    "rx: (handover: app), net: (handover: app))"
)
"""zenoh's runtimes (application, accept, transmit, receive, network) on one
tokio worker thread, in zenoh's ZENOH_RUNTIME syntax. By default each has its
own pool (about seven threads in a client); a vehicle exchanges a few hundred
small samples a second, and many vehicle processes on few cores then spend
their time waking each other's idle threads."""


def use_single_worker_runtime() -> bool:
    """Run this process's zenoh on one worker thread (SINGLE_WORKER_RUNTIME),
    unless ZENOH_RUNTIME is set already (the user's choice wins). zenoh reads
    it when the first session opens: call this before. Returns whether the
    setting is ours."""
    if "ZENOH_RUNTIME" in os.environ:
        return False
    os.environ["ZENOH_RUNTIME"] = SINGLE_WORKER_RUNTIME
    return True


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


RING_SLOTS = 64
"""A polled subscription's default ring size (samples held between polls)."""


class Mailbox:
    """Zenoh subscribers that feed one queue and wake `select()` through one pipe.

    zenoh delivers on its own threads; each callback only appends (tag, arrival
    CLOCK_MONOTONIC time, payload bytes) to a thread-safe queue and writes one
    byte to a pipe, so a single-threaded loop can wait on MAVLink sockets and
    zenoh together with no polling interval in the way (this is what makes
    lockstep fast), and takes in everything with one `drain()`, whatever the
    number of keys. Decoding is the owner's business (protocol.payloads).

    A *polled* subscription has no callback: zenoh keeps its samples in a ring
    and `drain()` takes them, so none of our threads wakes (and takes the GIL)
    per sample. That is for a loop that polls at a steady rate anyway and
    wants the latest samples of a stream (real time); such samples wake
    neither `fileno()` nor `wait()`, their arrival time is the time they were
    taken in, and the oldest are dropped when the ring is full.
    """

    def __init__(
        self,
        session: zenoh.Session,
        impairment: Impairment | None = None,
        wake_pipe: bool = True,
    ) -> None:
        """`impairment`: drop and delay what arrives (protocol.impair), for tests
        and experiments over a bad network; None is a clean link. `wake_pipe`:
        False for an owner that never waits on `fileno()` (a real-time vehicle
        polls once a tick), which spares a write and a read syscall per sample."""
        self.session = session
        self._wake = wake_pipe
        self._line: DelayLine[tuple[str, float, bytes]] | None = (
            DelayLine(impairment) if impairment is not None and impairment.active else None
        )
        self._queue: queue.SimpleQueue[tuple[str, float, bytes]] = queue.SimpleQueue()
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)
        self._subs: dict[str, zenoh.Subscriber[Any]] = {}
        self._polled: list[tuple[str, zenoh.Subscriber[Any]]] = []

    def subscribe(self, tag: str, key: str, polled: bool = False, slots: int = RING_SLOTS) -> None:
        """Deliver samples on `key` (a key expression) under `tag`; `polled`: held
        in a ring of `slots` samples until the next drain (see the class)."""
        self.unsubscribe(tag)
        if polled:
            sub = self.session.declare_subscriber(key, zenoh.handlers.RingChannel(slots))
            self._subs[tag] = sub
            self._polled.append((tag, sub))
            return
        put, w, wake = self._queue.put, self._w, self._wake

        def on_sample(sample: zenoh.Sample) -> None:
            put((tag, time.monotonic(), sample.payload.to_bytes()))
            if wake:
                with contextlib.suppress(BlockingIOError, OSError):
                    os.write(w, b"\0")

        self._subs[tag] = self.session.declare_subscriber(key, on_sample)

    def unsubscribe(self, tag: str) -> None:
        sub = self._subs.pop(tag, None)
        self._polled = [(t, s) for t, s in self._polled if t != tag]
        if sub is not None:
            with contextlib.suppress(Exception):
                sub.undeclare()

    def tags(self) -> list[str]:
        return list(self._subs)

    def fileno(self) -> int:
        return self._r

    def drain(self) -> list[tuple[str, float, bytes]]:
        """Everything that arrived since the last call, oldest first."""
        if self._wake:
            with contextlib.suppress(BlockingIOError, OSError):
                while os.read(self._r, 65536):
                    pass
        return self._take([])

    def wait(self, timeout_s: float) -> list[tuple[str, float, bytes]]:
        """What arrives within `timeout_s` (at least one item, or [] at the
        timeout), blocking on the queue itself: one futex wake-up per sample and
        no pipe or select() syscalls, for a loop that waits on zenoh alone (the
        lockstep ground station between ticks). The pipe is left for the next
        drain() to empty."""
        try:
            first = self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return self._take([])  # delayed items may have come due
        return self._take([first])

    def _take(self, out: list[tuple[str, float, bytes]]) -> list[tuple[str, float, bytes]]:
        get = self._queue.get_nowait
        while True:
            try:
                out.append(get())
            except queue.Empty:
                break
        if self._polled:
            now = time.monotonic()
            for tag, sub in self._polled:
                while (sample := sub.try_recv()) is not None:
                    out.append((tag, now, sample.payload.to_bytes()))
        if self._line is None:
            return out
        for item in out:
            self._line.push(item[1], item)
        return self._line.due(time.monotonic())

    def close(self) -> None:
        for tag in list(self._subs):
            self.unsubscribe(tag)
        for fd in (self._r, self._w):
            with contextlib.suppress(OSError):
                os.close(fd)

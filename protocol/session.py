"""Opening zenoh sessions the one way this project does it: explicit `tcp/`
endpoints, multicast scouting and gossip off (Docker and most labs have no
multicast; tests run side by side on loopback).

The ground station runs the router inside its process (`router_config`), so
there is no daemon to install; vehicles are clients (`client_config`).
"""

from __future__ import annotations

import json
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

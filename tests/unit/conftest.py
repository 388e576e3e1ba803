"""The unit tier: pure and fake-clock tests. Nothing here may start a process
or open a socket (or a zenoh session); this fixture makes any attempt fail
loudly, so the tier's promise is checked on every run, not only stated."""

from __future__ import annotations

import socket
import subprocess
from typing import Any

import pytest


def _refuse(what: str) -> Any:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError(f"a unit test tried to {what}: move it to tests/process/")

    return refuse


@pytest.fixture(autouse=True)
def _no_processes_or_sockets(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(subprocess.Popen, "__init__", _refuse("start a process"))
    monkeypatch.setattr(socket.socket, "__init__", _refuse("open a socket"))
    try:
        import zenoh
    except ImportError:  # pragma: no cover
        return
    monkeypatch.setattr(zenoh, "open", _refuse("open a zenoh session"))

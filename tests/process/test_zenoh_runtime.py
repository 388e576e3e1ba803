"""zenoh's threads in our processes (protocol.session.use_single_worker_runtime):
a vehicle process connected to a router runs zenoh on one tokio worker, and a
ZENOH_RUNTIME of the user's is left as it is."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest
from sitl import CLI, child_process

from protocol.ports import PortPlan, free_port_offset
from protocol.session import (
    SINGLE_WORKER_RUNTIME,
    open_session,
    router_config,
    use_single_worker_runtime,
)

ZENOH_POOLS = ("app-", "acc-", "tx-", "rx-", "net-")


def test_the_setting_is_made_only_where_the_user_made_none(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("ZENOH_RUNTIME", raising=False)
    assert use_single_worker_runtime()
    assert os.environ["ZENOH_RUNTIME"] == SINGLE_WORKER_RUNTIME
    monkeypatch.setenv("ZENOH_RUNTIME", "(app: (worker_threads: 2))")
    assert not use_single_worker_runtime()
    assert os.environ["ZENOH_RUNTIME"] == "(app: (worker_threads: 2))"


def _zenoh_threads(pid: int) -> list[str]:
    names = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            comm = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
        except OSError:
            continue  # the thread ended meanwhile
        if comm.startswith(ZENOH_POOLS):
            names.append(comm)
    return sorted(names)


def _threads_once_connected(env: dict[str, str], tmp_path: Path) -> list[str]:
    """zenoh's threads in a vehicle process once its session is open."""
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    router = open_session(router_config([plan.zenoh_endpoint]))
    log = tmp_path / "vehicle.log"
    args = [*CLI, "vehicle", "--id", "1", "--port-offset", str(offset), "--fleet", f"zr{offset}"]
    try:
        with child_process(args, log, env) as proc:
            deadline = time.monotonic() + 60.0
            # its start line, which names the zenoh endpoint, follows the session's opening
            while f"zenoh {plan.zenoh_endpoint}" not in log.read_text():
                assert proc.poll() is None, log.read_text()
                assert time.monotonic() < deadline, "the vehicle did not start"
                time.sleep(0.1)
            time.sleep(1.0)  # its runtime's threads are all started by now
            assert proc.poll() is None, log.read_text()
            return _zenoh_threads(proc.pid)
    finally:
        router.close()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_vehicle_runs_zenoh_on_one_worker_thread(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    threads = _threads_once_connected(env, tmp_path)
    # the one worker, and at most one thread of its pool's for blocking calls;
    # zenoh's defaults add the accept, transmit, receive and network pools
    assert threads and all(t.startswith("app-") for t in threads), threads
    assert len(threads) <= 2, threads


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_users_zenoh_runtime_is_kept(tmp_path: Path) -> None:
    env = {**os.environ, "ZENOH_RUNTIME": "(app: (worker_threads: 3))"}
    threads = _threads_once_connected(env, tmp_path)
    assert len([t for t in threads if t.startswith("app-")]) >= 3, threads  # its three workers
    assert any(not t.startswith("app-") for t in threads), threads  # and zenoh's other pools

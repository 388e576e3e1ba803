"""The child-process supervisor, on real processes.

Requirement (`swarm-sitl launch`): on Ctrl-C or SIGTERM every child is stopped
within 5 s, leaving no process and no bound port behind; a child that ignores
SIGTERM is SIGKILLed; a child that exits by itself is reported with its code.

Every check of "nothing left" reads /proc (Linux-only, as the helpers are):
a pid counts as alive unless it is gone or a zombie (orphans may wait a moment
for init to reap them).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm_sitl.proc_table import listening_ports, pids_in_group
from swarm_sitl.procs import (
    ChildSpec,
    StopRequested,
    Supervisor,
    install_signal_handlers,
)

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable

# Binds a UDP port, starts a grandchild that inherits the socket (so the port
# stays bound until the whole group is gone), prints "PORT GRANDCHILD_PID".
UDP_CHILD = """
import socket, subprocess, time
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
grandchild = subprocess.Popen(["sleep", "600"], pass_fds=[sock.fileno()])
print(sock.getsockname()[1], grandchild.pid, flush=True)
time.sleep(600)
"""

IGNORES_TERM = """
import signal, time
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("ready", flush=True)
time.sleep(600)
"""

# The child itself dies on SIGTERM, but its helper ignores it (SIG_IGN survives exec).
HELPER_IGNORES_TERM = """
import signal, subprocess, time
signal.signal(signal.SIGTERM, signal.SIG_IGN)
helper = subprocess.Popen(["sleep", "600"])
signal.signal(signal.SIGTERM, signal.SIG_DFL)
print(helper.pid, flush=True)
time.sleep(600)
"""

DRIVER = """
import json, os, sys
from swarm_sitl.procs import ChildSpec, StopRequested, Supervisor, install_signal_handlers

def main() -> int:
    pids_path = sys.argv[1]
    sup = Supervisor()
    try:
        with sup, install_signal_handlers(sup):
            for i in range(3):
                sup.start(ChildSpec(f"sleeper-{i}", ["sleep", "600"]))
            with open(pids_path + ".tmp", "w") as f:
                json.dump([c.pid for c in sup.children], f)
            os.replace(pids_path + ".tmp", pids_path)
            while True:
                print("unexpected exit", sup.wait_any(None), flush=True)
    except StopRequested as stop:
        report = sup.stop()  # already done on leaving the block: the stored report
        print(json.dumps({"signal": stop.signum, "killed": list(report.killed)}), flush=True)
        return stop.exit_code

sys.exit(main())
"""


def alive(pid: int) -> bool:
    """Running or sleeping, not gone and not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_bytes()
    except OSError:
        return False
    return stat[stat.rindex(b")") + 2 :].split()[0] not in (b"Z", b"X")


def read_lines(path: Path, n: int, timeout_s: float = 10.0) -> list[str]:
    """The first `n` complete lines of a child's log, waiting for them."""
    deadline = time.monotonic() + timeout_s
    while True:
        text = path.read_text() if path.exists() else ""
        lines = text.splitlines()
        if len(lines) >= n and text.endswith("\n"):
            return lines[:n]
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} has {text!r} after {timeout_s} s")
        time.sleep(0.02)


def python_child(name: str, script: str, tmp_path: Path) -> ChildSpec:
    return ChildSpec(name, [PY, "-c", script], log_path=tmp_path / f"{name}.log")


@pytest.fixture
def sup() -> Iterator[Supervisor]:
    """A supervisor that is stopped even when the test fails."""
    with Supervisor() as supervisor:
        yield supervisor


def test_stop_ends_children_grandchildren_and_frees_ports(sup: Supervisor, tmp_path: Path) -> None:
    children = [sup.start(python_child(f"vehicle-{i}", UDP_CHILD, tmp_path)) for i in range(5)]
    ports, grandchildren = [], []
    for child in children:
        assert child.spec.log_path is not None
        port, grandchild = map(int, read_lines(child.spec.log_path, 1)[0].split())
        ports.append(port)
        grandchildren.append(grandchild)
        assert child.running
        assert set(pids_in_group(child.pgid)) == {child.pid, grandchild}
        assert port in listening_ports(child.pid)
        assert port in listening_ports(grandchild)  # inherited: only a group stop frees it
    assert len(set(ports)) == 5

    t0 = time.monotonic()
    report = sup.stop()
    wall_s = time.monotonic() - t0

    assert wall_s < 5.0 and report.elapsed_s < 5.0
    assert report.clean and report.exited == tuple(c.name for c in children)
    assert all(code == -signal.SIGTERM for code in report.returncodes.values())
    for child, grandchild in zip(children, grandchildren, strict=True):
        assert not alive(child.pid) and not alive(grandchild)
        assert pids_in_group(child.pgid) == []
    for port in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", port))  # raises EADDRINUSE if anything still holds it


def test_sigterm_ignorers_are_killed_on_one_shared_deadline(
    sup: Supervisor, tmp_path: Path
) -> None:
    stubborn = [sup.start(python_child(f"stubborn-{i}", IGNORES_TERM, tmp_path)) for i in range(2)]
    polite = sup.start(ChildSpec("polite", ["sleep", "600"]))
    with_helper = sup.start(python_child("with-helper", HELPER_IGNORES_TERM, tmp_path))
    for child in stubborn:
        assert child.spec.log_path is not None
        assert read_lines(child.spec.log_path, 1) == ["ready"]  # SIG_IGN is in place
    assert with_helper.spec.log_path is not None
    helper = int(read_lines(with_helper.spec.log_path, 1)[0])

    report = sup.stop(timeout_s=1.0)

    # Three groups outlived the deadline; one deadline for all, not one per child.
    assert 1.0 <= report.elapsed_s < 2.0
    assert report.killed == ("stubborn-0", "stubborn-1", "with-helper")
    assert report.exited == ("polite",)
    assert report.survivors == () and not report.clean
    assert report.returncodes == {
        "stubborn-0": -signal.SIGKILL,
        "stubborn-1": -signal.SIGKILL,
        "polite": -signal.SIGTERM,
        "with-helper": -signal.SIGTERM,  # the child obeyed; its helper did not
    }
    for pid in [*(c.pid for c in stubborn), polite.pid, with_helper.pid, helper]:
        assert not alive(pid)


@pytest.mark.parametrize(
    ("signum", "exit_code"), [(signal.SIGINT, 130), (signal.SIGTERM, 0)], ids=["SIGINT", "SIGTERM"]
)
def test_supervisor_process_stops_its_children_on_signal(
    tmp_path: Path, signum: int, exit_code: int
) -> None:
    """Exit-code convention: 130 after SIGINT (shell's "interrupted"), 0 after SIGTERM."""
    driver_py = tmp_path / "driver.py"
    driver_py.write_text(textwrap.dedent(DRIVER))
    pids_path = tmp_path / "pids.json"
    env = os.environ | {
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    }
    # Its own session, like a launcher in a terminal: signalling its group is
    # what Ctrl-C does to the foreground job.
    driver = subprocess.Popen(
        [PY, str(driver_py), str(pids_path)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 10.0
        while not pids_path.exists():
            assert driver.poll() is None, driver.communicate()
            assert time.monotonic() < deadline, "driver did not start its children"
            time.sleep(0.02)
        pids = json.loads(pids_path.read_text())
        assert len(pids) == 3 and all(alive(pid) for pid in pids)

        t0 = time.monotonic()
        os.killpg(driver.pid, signum)
        out, err = driver.communicate(timeout=5.0)
        assert time.monotonic() - t0 < 5.0
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait()
    assert driver.returncode == exit_code, err.decode()
    assert json.loads(out) == {"signal": signum, "killed": []}
    assert b"Traceback" not in err, err.decode()
    assert not any(alive(pid) for pid in pids)


def test_poll_reports_each_exit_once_with_its_code(sup: Supervisor) -> None:
    quitter = sup.start(
        ChildSpec(
            "quitter",
            [PY, "-c", "import os, sys; sys.exit(int(os.environ['EXIT_CODE']))"],
            env=os.environ | {"EXIT_CODE": "3"},
        )
    )
    sup.start(ChildSpec("crasher", ["sh", "-c", "kill -KILL $$"]))
    sleeper = sup.start(ChildSpec("sleeper", ["sleep", "600"]))

    exited: dict[str, int] = {}
    deadline = time.monotonic() + 10.0
    while len(exited) < 2 and time.monotonic() < deadline:
        exited.update(sup.wait_any(timeout_s=1.0))
    assert exited == {"quitter": 3, "crasher": -signal.SIGKILL}
    assert quitter.returncode == 3 and not quitter.running
    assert sleeper.running
    assert sup.poll() == [] and sup.wait_any(timeout_s=0.05) == []
    report = sup.stop()
    assert report.clean and report.returncodes["sleeper"] == -signal.SIGTERM


def test_signal_handlers_raise_in_wait_and_are_restored(sup: Supervisor) -> None:
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers can only be installed from the main thread")
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    seen: list[int] = []
    child = sup.start(ChildSpec("sleeper", ["sleep", "600"]))
    with (
        pytest.raises(StopRequested) as stop,
        install_signal_handlers(sup, on_stop=seen.append),
    ):
        os.kill(os.getpid(), signal.SIGTERM)
        while sup.stop_requested is None:  # the Python-level handler runs between bytecodes
            time.sleep(0.001)
        os.kill(os.getpid(), signal.SIGINT)  # absorbed: the first signal decides
        sup.wait_any(timeout_s=5.0)
    assert stop.value.signum == signal.SIGTERM and stop.value.exit_code == 0
    assert seen == [signal.SIGTERM]
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    assert not alive(child.pid)  # stopped on leaving the block
    with pytest.raises(StopRequested):
        sup.start(ChildSpec("late", ["sleep", "600"]))


def test_exit_codes_names_and_one_shot() -> None:
    assert StopRequested(signal.SIGINT).exit_code == 130
    assert StopRequested(signal.SIGTERM).exit_code == 0
    assert StopRequested(signal.SIGHUP).exit_code == 128 + signal.SIGHUP
    with pytest.raises(ValueError, match="argv"):
        ChildSpec("empty", [])
    with Supervisor() as sup:
        sup.start(ChildSpec("a", ["sleep", "600"]))
        with pytest.raises(ValueError, match="already started"):
            sup.start(ChildSpec("a", ["true"]))
        first = sup.stop()
        assert sup.stop() is first
        with pytest.raises(RuntimeError, match="stopped"):
            sup.start(ChildSpec("b", ["true"]))

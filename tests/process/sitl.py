"""What the real-process tests share: the repository's CLI, a shortened
paper scenario, finding a child process, and `Listener`, a plain MAVLink
endpoint (pymavlink's parser on a raw socket) that reads a vehicle link on its
own thread, independently of the client under test."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from protocol.mavlink import mavlink2, new_parser, param_id_str, parse_datagram

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "swarm_sitl.cli"]
m = mavlink2


def short_paper_dynamic(tmp_path: Path, duration_s: float) -> Path:
    """paper-dynamic cut to `duration_s`, mesh paths made absolute."""
    src = (ROOT / "world" / "scenarios" / "paper-dynamic.toml").read_text()
    assert "duration_s = 100.0" in src
    src = src.replace("duration_s = 100.0", f"duration_s = {duration_s}")
    src = src.replace('mesh = "', f'mesh = "{ROOT}/world/meshes/')
    path = tmp_path / f"dynamic-{duration_s:.0f}s.toml"
    path.write_text(src)
    return path


def pid_of(*tokens: str) -> int:
    """The live process whose command line holds every token (never the launcher)."""
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmd = [c.decode() for c in (entry / "cmdline").read_bytes().split(b"\0")]
            except OSError:
                continue
            if all(t in cmd for t in tokens) and "launch" not in cmd:
                return int(entry.name)
    raise AssertionError(f"no process with {tokens}")


class Listener:
    """A plain MAVLink endpoint (pymavlink's parser on a raw UDP socket) bound where
    a vehicle link sends, read by a thread:
    the latest message of each kind from the vehicle, every PARAM_VALUE, and the
    sequence of (armed, custom_mode) states its heartbeats showed. Like every
    ground station it answers the vehicle's heartbeats with its own (1 Hz), which
    is what starts a vehicle's API-link streams."""

    def __init__(
        self, port: int, vehicle_sysid: int, heartbeat: bool = True, keep: tuple[str, ...] = ()
    ) -> None:
        """`heartbeat=False`: a silent listener (sends nothing unless asked); `keep`:
        message kinds of which every one is kept, in order (`kept[kind]`)."""
        self.vid = vehicle_sysid
        self.heartbeat = heartbeat
        self._last_beat_s = -1e9
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.1)
        self._rx = new_parser()
        self._tx = new_parser(201, 190)  # a system id no other client here uses
        self.latest: dict[str, Any] = {}
        self.params: dict[str, Any] = {}
        self.modes: list[tuple[bool, int]] = []
        self.kept: dict[str, list[Any]] = {kind: [] for kind in keep}
        self.peer: tuple[str, int] | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            except OSError:
                return
            msgs, _ = parse_datagram(self._rx, data)
            for msg in msgs:
                if msg.get_srcSystem() != self.vid or msg.get_srcComponent() != 1:
                    continue
                kind = msg.get_type()
                self.peer = addr
                if self.heartbeat and time.monotonic() - self._last_beat_s >= 1.0:
                    self._last_beat_s = time.monotonic()
                    self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, 8, 0, 0, 4, 3))
                self.latest[kind] = msg
                if kind in self.kept:
                    self.kept[kind].append(msg)
                if kind == "PARAM_VALUE":
                    self.params[param_id_str(msg.param_id)] = msg
                elif kind == "HEARTBEAT":
                    state = (bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED), msg.custom_mode)
                    if not self.modes or self.modes[-1] != state:
                        self.modes.append(state)

    def wait(self, kind: str, cond: Callable[[Any], bool], timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        msg = None
        while time.monotonic() < deadline:
            msg = self.latest.get(kind)
            if msg is not None and cond(msg):
                return msg
            time.sleep(0.02)
        raise AssertionError(f"listener: no matching {kind} in {timeout_s} s, last {msg}")

    def send(self, msg: Any) -> None:
        assert self.peer is not None, "the vehicle has not been heard yet"
        with self._lock:
            self.sock.sendto(msg.pack(self._tx), self.peer)

    def read_param(self, name: str, timeout_s: float = 10.0) -> float:
        """The value the vehicle holds now (PARAM_REQUEST_READ by name, retried)."""
        deadline = time.monotonic() + timeout_s
        self.params.pop(name, None)
        while time.monotonic() < deadline:
            self.send(m.MAVLink_param_request_read_message(self.vid, 1, name.encode(), -1))
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                if name in self.params:
                    return float(self.params[name].param_value)
                time.sleep(0.02)
        raise AssertionError(f"listener: no PARAM_VALUE {name} in {timeout_s} s")

    def local_ned_m(self) -> tuple[float, float, float]:
        p = self.latest["LOCAL_POSITION_NED"]
        return (p.x, p.y, p.z)

    def all_params(self, timeout_s: float = 20.0) -> dict[str, float]:
        """The vehicle's whole parameter set (PARAM_REQUEST_LIST, missing indices
        read one by one), checked for a consistent count and indices 0..count-1."""
        self.params.clear()
        self.send(m.MAVLink_param_request_list_message(self.vid, 1))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            got = dict(self.params)
            counts = {p.param_count for p in got.values()}
            if got and len(counts) == 1 and len(got) == counts.pop():
                assert sorted(p.param_index for p in got.values()) == list(range(len(got)))
                return {name: float(p.param_value) for name, p in got.items()}
            time.sleep(0.5)
            if got:
                seen = {p.param_index for p in got.values()}
                count = next(iter(got.values())).param_count
                for i in sorted(set(range(count)) - seen):
                    self.send(m.MAVLink_param_request_read_message(self.vid, 1, b"", i))
        raise AssertionError(f"listener: parameter list incomplete ({len(self.params)})")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.sock.close()


def stop_process(proc: subprocess.Popen[Any], timeout_s: float = 30.0) -> None:
    """Terminate (then kill) a child and reap it."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@contextmanager
def child_process(
    args: list[str], log: Path, env: dict[str, str] | None = None
) -> Iterator[subprocess.Popen[bytes]]:
    """A child process (output to `log`; `env`: its environment, None this
    one's), terminated and reaped however the test ends."""
    with log.open("wb") as out:
        proc = subprocess.Popen(args, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT)
        try:
            yield proc
        finally:
            stop_process(proc)


def launch_cmd(scenario: Path, out: Path, *args: str) -> list[str]:
    """`swarm-sitl launch SCENARIO --out OUT ARGS...` as this repository runs it."""
    return [*CLI, "launch", str(scenario), "--out", str(out), *args]


def run_launch(
    scenario: Path, out: Path, *args: str, timeout_s: float = 600.0
) -> subprocess.CompletedProcess[str]:
    """A launch run to its end; it must exit 0 (the output's tail otherwise)."""
    proc = subprocess.run(
        launch_cmd(scenario, out, *args),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc


def start_launch(
    scenario: Path, out: Path, *args: str, new_session: bool = False
) -> subprocess.Popen[str]:
    """A launch running in the background, its output (stdout and stderr) on
    `stdout` as text lines; `new_session`: in a session of its own."""
    return subprocess.Popen(
        launch_cmd(scenario, out, *args),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=new_session,
    )

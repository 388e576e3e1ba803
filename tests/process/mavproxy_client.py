"""MAVProxy as a child process, driven through its stdin as a user types at
its prompt, for the client tests (tests/test_clients_mavproxy.py) and the
signing tests (tests/test_signing_processes.py)."""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sitl import stop_process

CLIENT_MODULES = "param,mode,arm,cmdlong,misc"
"""What the client tests load (no console, map or other GUI module)."""


class MavProxy:
    """MAVProxy as a child process: commands go to its stdin, its output is read
    line by line by a thread (kept in `lines`, and in `log`)."""

    def __init__(self, master: str, state_dir: Path, modules: str = CLIENT_MODULES) -> None:
        """`modules`: MAVProxy modules to load (`--load-module`)."""
        self.state_dir = state_dir
        self.lines: list[str] = []
        self.after = 0
        self.ended_on_eof = False
        self._q: queue.Queue[str] = queue.Queue()
        args = [
            sys.executable,
            "-m",
            "MAVProxy.mavproxy",
            f"--master={master}",
            f"--state-basedir={state_dir}",
            "--default-modules=",  # no console, map or other GUI module
            f"--load-module={modules}",
        ]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}  # lines as they are printed
        self.proc = subprocess.Popen(
            args,
            cwd=state_dir,  # its state files land here
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._q.put(line.rstrip("\n"))

    def _pull(self, timeout_s: float) -> None:
        try:
            self.lines.append(self._q.get(timeout=timeout_s))
        except queue.Empty:
            return
        while not self._q.empty():
            self.lines.append(self._q.get_nowait())

    def mark(self) -> int:
        """A cursor: `expect` after it sees only what came later."""
        self._pull(0.0)
        return len(self.lines)

    def send(self, command: str) -> int:
        at = self.mark()
        assert self.proc.stdin is not None and self.proc.poll() is None, "MAVProxy exited"
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return at

    def expect(self, pattern: str, since: int, timeout_s: float) -> re.Match[str]:
        """The first output line after cursor `since` matching `pattern`; the cursor
        just past it is left in `after` (to expect what must come later)."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        start = since
        while True:
            for i in range(start, len(self.lines)):
                found = rx.search(self.lines[i])
                if found:
                    self.after = i + 1
                    return found
            start = max(start, len(self.lines))
            if time.monotonic() > deadline:
                tail = "\n".join(self.lines[-40:])
                raise AssertionError(f"MAVProxy printed no {pattern!r} in {timeout_s} s:\n{tail}")
            self._pull(0.1)

    def seen(self, pattern: str, since: int, timeout_s: float) -> bool:
        """Whether an output line after cursor `since` matches within `timeout_s`."""
        try:
            self.expect(pattern, since, timeout_s)
        except AssertionError:
            return False
        return True

    def close(self) -> None:
        """End of input: MAVProxy exits on EOF (`ended_on_eof`); stopped if it does not."""
        try:
            if self.proc.stdin is not None and self.proc.poll() is None:
                self.proc.stdin.close()
            self.proc.wait(timeout=20)
            self.ended_on_eof = True
        except (OSError, subprocess.TimeoutExpired):
            pass
        stop_process(self.proc, 20.0)
        self._reader.join(timeout=5)
        (self.state_dir / "mavproxy-output.txt").write_text("\n".join(self.lines) + "\n")


@contextmanager
def mavproxy(master: str, state_dir: Path, modules: str = CLIENT_MODULES) -> Iterator[MavProxy]:
    """A MAVProxy child, closed however the test ends."""
    mp = MavProxy(master, state_dir, modules)
    try:
        yield mp
    finally:
        mp.close()

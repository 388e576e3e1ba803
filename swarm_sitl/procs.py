"""A child-process supervisor: start named children, watch them, stop them all.

The reusable part of `swarm-sitl launch`, which runs one ground station and N
vehicle processes and, on Ctrl-C or SIGTERM, must stop every child within 5 s,
leaving no process and no bound port behind. Nothing here knows what the
children do.

- Every child is started with `start_new_session=True`, so it leads its own
  session and process group. Ctrl-C in the terminal then reaches only the
  supervisor (the terminal's foreground group), which stops the children itself,
  and a child's own helpers (grandchildren in the same group) are stopped with it.
- `Supervisor.stop` sends SIGTERM to every group, waits for all of them against
  one shared deadline, SIGKILLs the groups still alive, reaps everything and
  returns a `StopReport`.
- `install_signal_handlers` turns SIGINT/SIGTERM into a stop request. The
  handler only records the signal; `Supervisor.wait_any` and `Supervisor.start`
  raise `StopRequested` at a safe point in the main thread. An exception raised
  from inside the handler could land between `Popen` returning and the child
  being registered and leak exactly the process we must not leak.

Exit-code convention (`StopRequested.exit_code`): a program that stops because of
SIGTERM exits 0 (it was asked to stop and did so cleanly, as systemd and
`docker stop` expect); on SIGINT it exits 130 (128 + SIGINT, the shell's
"interrupted by the user", so `swarm-sitl launch ... && next` does not go on);
any other signal gives 128 + its number.

Limits: a child that moves itself into another process group or session
escapes `stop`; a supervisor killed by SIGKILL cannot stop anything (its
children then live on in their own sessions). The Supervisor is meant to be used
from one thread, normally the main one.

`pids_in_group` and `listening_ports` read /proc and are Linux-only. The
supervisor uses `/proc` only to tell zombies from live processes when it is
available; the tests use both helpers to prove that nothing is left behind.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType, TracebackType
from typing import IO, Any

from swarm_sitl.proc_table import PROC, _live_pgids

log = logging.getLogger(__name__)

POLL_INTERVAL_S = 0.02  # how often waits look at the children; stop latency is about this
KILL_WAIT_S = 1.0  # after SIGKILL, how long to wait for the kernel to remove the groups
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

# What signal.signal accepts and returns (None: a handler not installed from Python).
_Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None


@dataclass(frozen=True)
class ChildSpec:
    """What to run.

    `env` is the child's whole environment, as in `subprocess.Popen` (`None`
    inherits ours; add variables with `os.environ | {...}`). stdout and stderr
    both go to `log_path` (truncated at start, parent folders created) or, when
    it is `None`, to the supervisor's own. stdin is always /dev/null: a child in
    its own session must not read the terminal. Python children writing to a log
    file should get `PYTHONUNBUFFERED=1` to make the log live.
    """

    name: str
    argv: list[str]
    env: dict[str, str] | None = None
    cwd: str | None = None
    log_path: Path | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("ChildSpec.name must not be empty")
        if not self.argv:
            raise ValueError(f"ChildSpec {self.name!r}: argv must not be empty")


class Child:
    """One started child: its spec, its `Popen`, and whether its group is gone."""

    def __init__(self, spec: ChildSpec, popen: subprocess.Popen[bytes]) -> None:
        self.spec = spec
        self.popen = popen
        self.pid: int = popen.pid
        # start_new_session: the child leads its own group, so pgid == pid.
        self.pgid: int = popen.pid
        self.group_gone = False  # once True, never signal pgid again: the number may be reused
        self.exit_reported = False

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def returncode(self) -> int | None:
        """The leader's exit status (reaping it if it ended), `None` while it runs.

        Negative -N means killed by signal N (the `subprocess` convention).
        """
        return self.popen.poll()

    @property
    def running(self) -> bool:
        """Whether the child itself (not its helpers) is still running."""
        return self.returncode is None

    def __repr__(self) -> str:
        return f"Child(name={self.name!r}, pid={self.pid}, returncode={self.popen.returncode})"


@dataclass(frozen=True)
class StopReport:
    """The outcome of `Supervisor.stop`.

    exited: children whose whole group ended before the deadline (on SIGTERM, or
        earlier on their own); killed: groups still alive at the deadline, which
        got SIGKILL; survivors: groups still present `KILL_WAIT_S` after SIGKILL
        (a process stuck in the kernel; empty in practice). Names in start order.
    """

    exited: tuple[str, ...]
    killed: tuple[str, ...]
    survivors: tuple[str, ...]
    returncodes: dict[str, int | None]
    elapsed_s: float

    @property
    def clean(self) -> bool:
        """No child needed SIGKILL."""
        return not self.killed and not self.survivors


class StopRequested(BaseException):
    """A stop signal arrived; raised by `Supervisor.wait_any` and `Supervisor.start`.

    A BaseException, like KeyboardInterrupt, so that a broad `except Exception`
    in a launcher loop does not swallow the user's Ctrl-C.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """0 for SIGTERM, 130 for SIGINT, 128 + signum otherwise (module docstring)."""
        if self.signum == signal.SIGTERM:
            return 0
        return 128 + self.signum

    def __str__(self) -> str:
        return f"stop requested by {signal.Signals(self.signum).name}"


class Supervisor:
    """Starts children, reports the ones that exit, and stops them all.

    A context manager: leaving the `with` block always calls `stop()`. One-shot:
    after `stop()` no child can be started. `clock` and `sleep` are injected for
    tests and for callers that run on another time base.
    """

    def __init__(
        self,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        poll_interval_s: float = POLL_INTERVAL_S,
    ) -> None:
        self._clock = clock
        self._sleep = sleep
        self._poll_interval_s = poll_interval_s
        self._children: list[Child] = []
        self._stop_signum: int | None = None
        self._report: StopReport | None = None

    # -- context manager ---------------------------------------------------------

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # -- starting and watching ---------------------------------------------------

    @property
    def children(self) -> tuple[Child, ...]:
        """Every child started so far, in start order."""
        return tuple(self._children)

    @property
    def stop_requested(self) -> int | None:
        """The signal that requested a stop, or `None`."""
        return self._stop_signum

    def request_stop(self, signum: int) -> None:
        """Record a stop request. Safe to call from a signal handler (one assignment)."""
        if self._stop_signum is None:
            self._stop_signum = signum

    def raise_if_stop_requested(self) -> None:
        if self._stop_signum is not None:
            raise StopRequested(self._stop_signum)

    def start(self, spec: ChildSpec) -> Child:
        """Start `spec` in its own session and process group.

        Raises StopRequested if a stop was requested (no new children during
        shutdown), RuntimeError after `stop()`, ValueError for a duplicate name,
        and OSError from Popen (e.g. the program does not exist).
        """
        self.raise_if_stop_requested()
        if self._report is not None:
            raise RuntimeError("Supervisor already stopped")
        if any(c.name == spec.name for c in self._children):
            raise ValueError(f"a child named {spec.name!r} was already started")
        log_file: IO[bytes] | None = None
        if spec.log_path is not None:
            spec.log_path.parent.mkdir(parents=True, exist_ok=True)
            log_file = spec.log_path.open("wb")
        try:
            popen = subprocess.Popen(
                spec.argv,
                env=spec.env,
                cwd=spec.cwd,
                stdin=subprocess.DEVNULL,
                stdout=log_file,
                stderr=subprocess.STDOUT if log_file is not None else None,
                start_new_session=True,
            )
        finally:
            if log_file is not None:
                log_file.close()  # the child holds its own copy of the descriptor
        child = Child(spec, popen)
        self._children.append(child)
        log.debug("started %s (pid %d): %s", spec.name, child.pid, spec.argv)
        return child

    def poll(self) -> list[tuple[str, int]]:
        """Children that exited since the last `poll`/`wait_any`, with return codes.

        Each exit is reported once. Only the child itself counts: helpers it
        left behind in its group are stopped by `stop()`.
        """
        exited: list[tuple[str, int]] = []
        for child in self._children:
            code = child.returncode
            if code is not None and not child.exit_reported:
                child.exit_reported = True
                exited.append((child.name, code))
        # Forget groups as soon as they are empty, so that `stop` never signals
        # a process-group number the kernel has since given to someone else.
        self._live_groups(c for c in self._children if not c.running and not c.group_gone)
        return exited

    def wait_any(self, timeout_s: float | None) -> list[tuple[str, int]]:
        """Wait until a child exits (returns what `poll` returns) or `timeout_s` passes ([]).

        `None` waits forever. Raises StopRequested as soon as a stop is
        requested, so it can be the main loop's only sleep.
        """
        deadline = None if timeout_s is None else self._clock() + timeout_s
        while True:
            self.raise_if_stop_requested()
            exited = self.poll()
            if exited:
                return exited
            step_s = self._poll_interval_s
            if deadline is not None:
                remaining_s = deadline - self._clock()
                if remaining_s <= 0:
                    return []
                step_s = min(step_s, remaining_s)
            self._sleep(step_s)

    # -- stopping ------------------------------------------------------------------

    def stop(self, timeout_s: float = 5.0) -> StopReport:
        """SIGTERM every group, wait until `timeout_s` (one deadline for all), SIGKILL the rest.

        Groups are signalled in reverse start order (the ground station, started
        first, goes last). Takes at most `timeout_s + KILL_WAIT_S` plus one poll
        interval. Idempotent: later calls return the first report.
        """
        if self._report is not None:
            return self._report
        if timeout_s < 0:
            raise ValueError(f"timeout_s must be >= 0, got {timeout_s}")
        t0 = self._clock()
        pending = self._live_groups(reversed(self._children))
        for child in pending:
            self._signal_group(child, signal.SIGTERM)
        pending = self._wait_groups(pending, t0 + timeout_s)
        killed = pending
        for child in killed:
            log.warning(
                "%s (pid %d) did not stop in %.1f s: SIGKILL", child.name, child.pid, timeout_s
            )
            self._signal_group(child, signal.SIGKILL)
        survivors = self._wait_groups(killed, self._clock() + KILL_WAIT_S)
        for child in survivors:
            log.error("%s (pid %d): processes left after SIGKILL", child.name, child.pid)

        def names(group: list[Child]) -> tuple[str, ...]:
            return tuple(c.name for c in self._children if c in group)  # start order

        self._report = StopReport(
            exited=tuple(c.name for c in self._children if c not in killed),
            killed=names(killed),
            survivors=names(survivors),
            returncodes={c.name: c.returncode for c in self._children},
            elapsed_s=self._clock() - t0,
        )
        return self._report

    def _wait_groups(self, pending: list[Child], deadline: float) -> list[Child]:
        """Poll until every group in `pending` is gone or `deadline`; the ones left."""
        while pending:
            pending = self._live_groups(pending)
            remaining_s = deadline - self._clock()
            if not pending or remaining_s <= 0:
                break
            self._sleep(min(self._poll_interval_s, remaining_s))
        return pending

    def _live_groups(self, children: Iterable[Child]) -> list[Child]:
        """The children whose process group still has a live process; reaps leaders.

        A running leader means a live group. Otherwise `killpg(pgid, 0)` tells
        an empty group (ESRCH); a group that still answers may hold only zombies
        that nobody reaps yet (orphans wait for init), which /proc tells apart.
        """
        alive: list[Child] = []
        to_scan: list[Child] = []
        for child in children:
            if child.group_gone:
                continue
            if child.running:
                alive.append(child)
                continue
            try:
                os.killpg(child.pgid, 0)
            except ProcessLookupError:
                child.group_gone = True
                continue
            except PermissionError:
                pass  # a member we may not signal; it exists, and we cannot do better
            to_scan.append(child)
        if to_scan:
            live = _live_pgids() if PROC.is_dir() else None
            for child in to_scan:
                if live is None or child.pgid in live:
                    alive.append(child)
                else:
                    child.group_gone = True
        return alive

    def _signal_group(self, child: Child, signum: int) -> None:
        if child.group_gone:
            return
        try:
            os.killpg(child.pgid, signum)
        except ProcessLookupError:
            child.group_gone = True
        except PermissionError as exc:
            log.error("cannot signal %s (pgid %d): %s", child.name, child.pgid, exc)


@contextlib.contextmanager
def install_signal_handlers(
    supervisor: Supervisor,
    on_stop: Callable[[int], None] | None = None,
    signals: Iterable[int] = STOP_SIGNALS,
) -> Iterator[Supervisor]:
    """Turn SIGINT/SIGTERM into `supervisor.request_stop` while the block runs.

    The handler does no work: it records the signal, and `wait_any`/`start`
    raise StopRequested in the main thread. `on_stop(signum)` is called once, on
    the first signal, from inside the handler: use it only to wake a loop that
    is not sleeping in `wait_any` (set a flag, `loop.call_soon_threadsafe`), never
    for I/O or locks. Later signals are absorbed: `stop` is bounded anyway.

    On exit the supervisor is stopped while the handlers are still installed,
    so a second Ctrl-C cannot break off the shutdown halfway; then the previous
    handlers are restored. Must be entered from the main thread (as
    `signal.signal` requires).
    """

    def handler(signum: int, frame: FrameType | None) -> None:
        first = supervisor.stop_requested is None
        supervisor.request_stop(signum)
        if first and on_stop is not None:
            on_stop(signum)

    previous: dict[int, _Handler] = {}

    def restore() -> None:
        for signum, old in previous.items():
            # None: a handler installed outside Python; the default is the best we can do.
            signal.signal(signum, old if old is not None else signal.SIG_DFL)

    try:
        for signum in signals:
            previous[signum] = signal.signal(signum, handler)
    except BaseException:
        restore()  # e.g. not the main thread: leave everything as it was
        raise
    try:
        yield supervisor
    finally:
        try:
            supervisor.stop()
        finally:
            restore()

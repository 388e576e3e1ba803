"""Linux /proc helpers: live processes and their groups, and the ports a
process holds. The supervisor (swarm_sitl.procs) uses them to tell zombies
from live processes; the tests use them to prove that nothing is left behind.
Linux-only (elsewhere PROC does not exist and the supervisor does without)."""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from pathlib import Path

PROC = Path("/proc")


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """(state, pgrp) of `pid` from /proc/PID/stat, or None if it is gone."""
    try:
        raw = (PROC / str(pid) / "stat").read_bytes()
    except OSError:
        return None
    # "pid (comm) state ppid pgrp ...": comm may hold spaces and parentheses.
    fields = raw[raw.rindex(b")") + 2 :].split()
    return fields[0].decode(), int(fields[2])


def _live_processes() -> Iterator[tuple[int, int]]:
    """(pid, pgrp) of every live (not zombie, not dead) process visible in /proc."""
    for entry in os.listdir(PROC):
        if not entry.isdigit():
            continue
        stat = _proc_stat(int(entry))
        if stat is not None and stat[0] not in ("Z", "X"):
            yield int(entry), stat[1]


def _live_pgids() -> set[int]:
    return {pgrp for _, pgrp in _live_processes()}


def pids_in_group(pgid: int) -> list[int]:
    """Live processes (zombies excluded) in process group `pgid`, sorted. Linux-only."""
    return sorted(pid for pid, pgrp in _live_processes() if pgrp == pgid)


def listening_ports(pid: int) -> set[int]:
    """Local ports of `pid`'s bound UDP sockets and listening TCP sockets. Linux-only.

    Matches the socket inodes among /proc/PID/fd with /proc/PID/net/{udp,tcp}[6]
    (the tables of the process's own network namespace). A process that is gone
    has no ports; one owned by another user raises PermissionError.
    """
    fd_dir = PROC / str(pid) / "fd"
    try:
        fds = os.listdir(fd_dir)
    except OSError as exc:
        if exc.errno in (errno.ENOENT, errno.ESRCH):
            return set()
        raise
    inodes: set[int] = set()
    for fd in fds:
        try:
            target = os.readlink(fd_dir / fd)
        except OSError:
            continue  # closed meanwhile
        if target.startswith("socket:["):
            inodes.add(int(target[len("socket:[") : -1]))
    ports: set[int] = set()
    for table in ("udp", "udp6", "tcp", "tcp6"):
        try:
            lines = (PROC / str(pid) / "net" / table).read_text().splitlines()[1:]
        except OSError:
            continue  # no IPv6, or the process just ended
        for line in lines:
            # sl local_address rem_address st tx:rx tr:when retrnsmt uid timeout inode ...
            fields = line.split()
            if len(fields) < 10 or int(fields[9]) not in inodes:
                continue
            if table.startswith("tcp") and fields[3] != "0A":  # 0A = TCP_LISTEN
                continue
            port = int(fields[1].rsplit(":", 1)[1], 16)
            if port:
                ports.add(port)
    return ports

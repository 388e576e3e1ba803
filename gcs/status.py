"""`DIR/station.json`: what the ground station is doing, for whoever watches the run.

The launcher reads it when its ground station ends, to say at what mission time
that happened and whether the results were written (swarm_sitl/launch.py). The
station writes it at each change of phase and at each second of mission time
(at most every WRITE_PERIOD_S of wall time: a fast lockstep or --speed),
atomically (a temporary file renamed over the old one), so
a reader never sees half a file, even of a station killed mid-write:

    {"pid": 1234, "phase": "mission", "clock": "realtime", "speed": 1.0,
     "duration_s": 25.0, "mission_t_s": 12.0, "mission_t0_mono_s": 81234.5,
     "results_written": false, "reason": "", "updated_unix_s": 1767225600.0}

Phases: "starting" (waiting for the vehicles, arming), "mission" (the mission
clock runs; in real time this also covers the landing after it), "results"
(writing them), "done" (written; `results_written` true), "keep-open" (done,
and the view stays up), "failed" (`reason` says why). `mission_t0_mono_s`, in
real time only: CLOCK_MONOTONIC (one clock for every process of the machine)
at mission time 0, so a reader tells the mission time of any moment as
(now - t0) * speed; in lockstep `mission_t_s` is the last second reported.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

STATUS_FILE = "station.json"
WRITE_PERIOD_S = 0.05
PHASES = ("starting", "mission", "results", "done", "keep-open", "failed")


@dataclass(frozen=True)
class StationStatus:
    pid: int
    phase: str
    clock: str
    speed: float
    duration_s: float
    mission_t_s: float | None = None
    mission_t0_mono_s: float | None = None
    results_written: bool = False
    reason: str = ""
    updated_unix_s: float = 0.0

    def mission_time_at(self, mono_s: float) -> float | None:
        """Mission time at CLOCK_MONOTONIC `mono_s` (real time), else the last one reported."""
        if self.mission_t0_mono_s is not None:
            return (mono_s - self.mission_t0_mono_s) * self.speed
        return self.mission_t_s


def read_status(path: Path) -> StationStatus | None:
    """The status in `path`, or None if there is none or it is not one."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        st = StationStatus(**data)
    except (OSError, ValueError, TypeError):
        return None
    if st.phase not in PHASES or not isinstance(st.results_written, bool):
        return None
    for value in (st.speed, st.duration_s, st.mission_t_s, st.mission_t0_mono_s):
        if value is not None and (not isinstance(value, int | float) or not math.isfinite(value)):
            return None
    return st


def write_status(path: Path, status: StationStatus) -> None:
    """Replace `path` with `status` in one rename (the file is whole or absent)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(asdict(status)), encoding="utf-8")
    os.replace(tmp, path)


class StatusFile:
    """The station's side: `phase()` at each change, `progress(t_s)` from the
    mission loop's progress callback (written at most every WRITE_PERIOD_S)."""

    def __init__(
        self,
        path: Path,
        clock: str,
        speed: float,
        duration_s: float,
        wall: Callable[[], float] = time.time,
        mono: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = path
        self._wall, self._mono = wall, mono
        self._next_s = -math.inf
        self.status = StationStatus(os.getpid(), "starting", clock, speed, duration_s)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._write()

    def _write(self) -> None:
        self.status = replace(self.status, updated_unix_s=self._wall())
        # a full or read-only disk must not stop the mission: the file is a courtesy
        with contextlib.suppress(OSError):
            write_status(self.path, self.status)

    def phase(self, phase: str, reason: str = "", results_written: bool | None = None) -> None:
        assert phase in PHASES, phase
        written = self.status.results_written if results_written is None else results_written
        self.status = replace(self.status, phase=phase, reason=reason, results_written=written)
        self._write()

    def progress(self, t_s: float) -> None:
        now = self._mono()
        t0 = now - t_s / self.status.speed if self.status.clock == "realtime" else None
        self.status = replace(self.status, phase="mission", mission_t_s=t_s, mission_t0_mono_s=t0)
        if now >= self._next_s:
            self._next_s = now + WRITE_PERIOD_S
            self._write()

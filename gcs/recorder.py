"""Trajectories rebuilt from the telemetry the ground station received over MAVLink.

Every vehicle stamps its messages with simulated time (`time_boot_ms`), so the
samples line up across vehicles whatever order the datagrams arrive in. The
arrays have the layout of `trajectory.npz` from the in-process runner, so the
same metrics, plots and report apply (results.trajectory, metrics, plots,
report).

Per sample and vehicle: LOCAL_POSITION_NED (position and velocity, about the
fleet origin), ATTITUDE_QUATERNION, and two NAMED_VALUE / DEBUG_VECT messages
the vehicles send for the formation: `FORM_AVD` (bit 0 avoiding, bit 1 within
r_u of a vehicle, bit 2 within r_o of an obstacle, merged since the previous
sample; sent only for a sample with a flag set, so a sample without one has
none) and `DHAT` (the translational disturbance estimate, m/s^2, ENU).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from protocol import frames
from protocol.named_values import DHAT_NAME, FORM_AVD_NAME
from results.trajectory import Trajectory
from world.scenario import Scenario

AVOID_NAME = FORM_AVD_NAME


RESTART_BACKSTEP_MS = 1000
"""A sample time this far behind the vehicle's latest means its clock started
again (a new process): its samples from then on get an offset of their own."""


def _stores() -> dict[int, dict[int, Any]]:
    return defaultdict(dict)


@dataclass
class _Segment:
    offset_ms: float = math.inf
    last_boot_ms: int = -(2**62)
    pos: dict[int, dict[int, Any]] = field(default_factory=_stores)
    vel: dict[int, dict[int, Any]] = field(default_factory=_stores)
    quat: dict[int, dict[int, Any]] = field(default_factory=_stores)
    avoid: dict[int, dict[int, int]] = field(default_factory=_stores)
    dhat: dict[int, dict[int, Any]] = field(default_factory=_stores)


def _sample_ms(msg: Any, kind: str) -> int | None:
    """A recorded message's sample time (the vehicle's time_boot_ms), or None
    for a message the recorder does not keep."""
    if kind in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"):
        return int(msg.time_boot_ms)
    if kind == "NAMED_VALUE_INT" and _name(msg.name) == AVOID_NAME:
        return int(msg.time_boot_ms)
    if kind == "DEBUG_VECT" and _name(msg.name) == DHAT_NAME:
        return int(msg.time_usec // 1000)
    return None


@dataclass
class TelemetryRecorder:
    n_vehicles: int
    pos: dict[int, dict[int, tuple[float, ...]]] = field(default_factory=lambda: defaultdict(dict))
    vel: dict[int, dict[int, tuple[float, ...]]] = field(default_factory=lambda: defaultdict(dict))
    quat: dict[int, dict[int, tuple[float, ...]]] = field(default_factory=lambda: defaultdict(dict))
    avoid: dict[int, dict[int, int]] = field(default_factory=lambda: defaultdict(dict))
    dhat: dict[int, dict[int, tuple[float, ...]]] = field(default_factory=lambda: defaultdict(dict))
    counts: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    reports: dict[int, dict[str, float]] = field(default_factory=lambda: defaultdict(dict))
    """Latest NAMED_VALUE_FLOAT of each name per vehicle (e.g. latency figures)."""
    _segments: dict[int, _Segment] = field(default_factory=dict)
    """Real time: each vehicle's samples since its clock last started, by
    sample time, and their offset to the mission clock."""

    def add(self, vid: int, msg: Any, arrival_ms: int | None = None) -> None:
        """Take in one message, keyed by the vehicle's own sample time
        (`time_boot_ms`: simulated time). In lockstep that is the mission
        time. In real time (`arrival_ms`: the mission time at arrival) each
        vehicle's samples are put on the mission clock by one offset per
        vehicle, the smallest arrival minus sample time seen (the clock
        offset plus the quickest delivery), when `resample` is called: so a
        ground station that reads its socket late, or in bursts, still records
        each sample at the time it was taken. A vehicle whose clock starts
        again (a restarted process) begins a new segment with its own offset."""
        kind = msg.get_type()
        self.counts[kind] += 1
        if kind == "NAMED_VALUE_FLOAT":
            self.reports[vid][_name(msg.name)] = float(msg.value)
            return
        boot_ms = _sample_ms(msg, kind)
        if boot_ms is None:
            return
        if arrival_ms is None:
            self._store(self, vid, msg, kind, boot_ms)
            return
        seg = self._segments.get(vid)
        if seg is not None and boot_ms < seg.last_boot_ms - RESTART_BACKSTEP_MS:
            self._flush(vid)  # the vehicle's clock started again
            seg = None
        if seg is None:
            seg = self._segments[vid] = _Segment()
        seg.offset_ms = min(seg.offset_ms, arrival_ms - boot_ms)
        seg.last_boot_ms = max(seg.last_boot_ms, boot_ms)
        self._store(seg, vid, msg, kind, boot_ms)

    @staticmethod
    def _store(to: Any, vid: int, msg: Any, kind: str, ms: int) -> None:
        if kind == "LOCAL_POSITION_NED":
            to.pos[vid][ms] = frames.ned_to_enu((msg.x, msg.y, msg.z))
            to.vel[vid][ms] = frames.ned_to_enu((msg.vx, msg.vy, msg.vz))
        elif kind == "ATTITUDE_QUATERNION":
            to.quat[vid][ms] = frames.q_ned_frd_to_enu_flu((msg.q1, msg.q2, msg.q3, msg.q4))
        elif kind == "NAMED_VALUE_INT":
            to.avoid[vid][ms] = to.avoid[vid].get(ms, 0) | int(msg.value)
        elif kind == "DEBUG_VECT":
            to.dhat[vid][ms] = (msg.x, msg.y, msg.z)

    def _flush(self, vid: int) -> None:
        """Move a real-time segment's samples onto the mission clock."""
        seg = self._segments.pop(vid, None)
        if seg is None:
            return
        off = int(seg.offset_ms)
        for mine, theirs in (
            (self.pos, seg.pos),
            (self.vel, seg.vel),
            (self.quat, seg.quat),
            (self.dhat, seg.dhat),
        ):
            for ms, value in theirs[vid].items():
                mine[vid][ms + off] = value
        for ms, flags in seg.avoid[vid].items():
            self.avoid[vid][ms + off] = self.avoid[vid].get(ms + off, 0) | flags

    def resample(self, period_ms: int, until_ms: int) -> None:
        """Real time: put every vehicle's samples on the mission clock, then on
        one grid (the latest sample at or before each grid time; avoidance
        flags merged over the grid step), so the arrays line up like a lockstep
        run's."""
        for vid in list(self._segments):
            self._flush(vid)
        grid = list(range(0, until_ms + 1, period_ms))
        for store in (self.pos, self.vel, self.quat, self.dhat):
            for vid, samples in store.items():
                store[vid] = _hold(samples, grid)
        for vid, flags in self.avoid.items():
            merged: dict[int, int] = {}
            for ms, value in flags.items():
                slot = min(grid[-1], max(0, -(-ms // period_ms) * period_ms))  # next grid time
                merged[slot] = merged.get(slot, 0) | value
            self.avoid[vid] = merged

    def sample_times_ms(
        self, until_ms: int | None = None, vids: list[int] | None = None
    ) -> list[int]:
        """Times at which every vehicle (of `vids`) reported its position (up to until_ms)."""
        vids = list(range(1, self.n_vehicles + 1)) if vids is None else vids
        sets = [set(self.pos[v]) for v in vids]
        times = sorted(set.intersection(*sets)) if sets and all(sets) else []
        return [t for t in times if until_ms is None or t <= until_ms]

    def trajectory(
        self, scn: Scenario, until_ms: int | None = None, vids: list[int] | None = None
    ) -> Trajectory:
        """The Trajectory of `vids` (default: every vehicle), columns in that
        order; a sample missing an attitude or an estimate is NaN there."""
        vids = list(range(1, self.n_vehicles + 1)) if vids is None else vids
        times = self.sample_times_ms(until_ms, vids)
        nan3, nan4 = (np.nan,) * 3, (np.nan,) * 4
        return Trajectory.build(
            scn,
            np.asarray(times, dtype=float) / 1000.0,
            vids,
            np.array([[self.pos[v][ms] for v in vids] for ms in times], dtype=float),
            np.array([[self.vel[v][ms] for v in vids] for ms in times], dtype=float),
            np.array([[self.quat[v].get(ms, nan4) for v in vids] for ms in times], dtype=float),
            np.array([[self.avoid[v].get(ms, 0) for v in vids] for ms in times], dtype=np.int64),
            np.array([[self.dhat[v].get(ms, nan3) for v in vids] for ms in times], dtype=float),
        )


def _hold(samples: dict[int, Any], grid: list[int]) -> dict[int, Any]:
    times = sorted(samples)
    out: dict[int, Any] = {}
    k = -1
    for g in grid:
        while k + 1 < len(times) and times[k + 1] <= g:
            k += 1
        if k >= 0:
            out[g] = samples[times[k]]
    return out


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")

"""Trajectories rebuilt from the telemetry the ground station received over MAVLink.

Every vehicle stamps its messages with simulated time (`time_boot_ms`), so the
samples line up across vehicles whatever order the datagrams arrive in. The
arrays have the layout of `trajectory.npz` from the in-process runner, so the
same metrics, plots and report apply (results.metrics, plots, report).

Per sample and vehicle: LOCAL_POSITION_NED (position and velocity, about the
fleet origin), ATTITUDE_QUATERNION, and two NAMED_VALUE / DEBUG_VECT messages
the vehicles send for the formation: `FORM_AVD` (bit 0 avoiding, bit 1 within
r_u of a vehicle, bit 2 within r_o of an obstacle, bit 3 the safety filter
changed the command, bit 4 trapped, bit 5 no safe command (braked), merged
since the previous sample; sent only for a sample with a flag set, so a sample without one has
none) and `DHAT` (the translational disturbance estimate, m/s^2, ENU).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from protocol import frames
from world.leader import slots_at
from world.scenario import Scenario

AVOID_NAME = "FORM_AVD"
DHAT_NAME = "DHAT"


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

    def add(self, vid: int, msg: Any, arrival_ms: int | None = None) -> None:
        """Take in one message. In lockstep samples are keyed by the vehicle's
        simulated `time_boot_ms`; in real time by the mission time at arrival
        (`arrival_ms`), as a ground station sees them."""
        kind = msg.get_type()
        self.counts[kind] += 1
        if kind == "NAMED_VALUE_FLOAT":
            self.reports[vid][text_name(msg.name)] = float(msg.value)
            return
        if arrival_ms is not None:
            self._add_at(vid, msg, kind, arrival_ms)
            return
        if kind == "LOCAL_POSITION_NED":
            ms = int(msg.time_boot_ms)
            self.pos[vid][ms] = frames.ned_to_enu((msg.x, msg.y, msg.z))
            self.vel[vid][ms] = frames.ned_to_enu((msg.vx, msg.vy, msg.vz))
        elif kind == "ATTITUDE_QUATERNION":
            self.quat[vid][int(msg.time_boot_ms)] = frames.q_ned_frd_to_enu_flu(
                (msg.q1, msg.q2, msg.q3, msg.q4)
            )
        elif kind == "NAMED_VALUE_INT" and text_name(msg.name) == AVOID_NAME:
            self.avoid[vid][int(msg.time_boot_ms)] = int(msg.value)
        elif kind == "DEBUG_VECT" and text_name(msg.name) == DHAT_NAME:
            self.dhat[vid][int(msg.time_usec // 1000)] = (msg.x, msg.y, msg.z)

    def _add_at(self, vid: int, msg: Any, kind: str, ms: int) -> None:
        if kind == "LOCAL_POSITION_NED":
            self.pos[vid][ms] = frames.ned_to_enu((msg.x, msg.y, msg.z))
            self.vel[vid][ms] = frames.ned_to_enu((msg.vx, msg.vy, msg.vz))
        elif kind == "ATTITUDE_QUATERNION":
            self.quat[vid][ms] = frames.q_ned_frd_to_enu_flu((msg.q1, msg.q2, msg.q3, msg.q4))
        elif kind == "NAMED_VALUE_INT" and text_name(msg.name) == AVOID_NAME:
            self.avoid[vid][ms] = self.avoid[vid].get(ms, 0) | int(msg.value)
        elif kind == "DEBUG_VECT" and text_name(msg.name) == DHAT_NAME:
            self.dhat[vid][ms] = (msg.x, msg.y, msg.z)

    def resample(self, period_ms: int, until_ms: int) -> None:
        """Real time: put every vehicle's samples on one grid (the latest sample at
        or before each grid time; avoidance flags merged over the grid step), so
        the arrays line up like a lockstep run's."""
        grid = list(range(0, until_ms + 1, period_ms))
        for store in (self.pos, self.vel, self.quat, self.dhat):
            for vid, samples in store.items():
                store[vid] = _hold(samples, grid)
        for vid, flags in self.avoid.items():
            merged: dict[int, int] = {}
            for ms, value in flags.items():
                slot = min(grid[-1], -(-ms // period_ms) * period_ms)  # next grid time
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

    def arrays(
        self, scn: Scenario, until_ms: int | None = None, vids: list[int] | None = None
    ) -> dict[str, np.ndarray]:
        """The trajectory.npz arrays of `vids` (default: every vehicle), columns in
        that order; `vehicle_ids` says which vehicle each column is."""
        vids = list(range(1, self.n_vehicles + 1)) if vids is None else vids
        times = self.sample_times_ms(until_ms, vids)
        n = len(vids)
        cols = [v - 1 for v in vids]
        t = np.asarray(times, dtype=float) / 1000.0
        pos = np.array([[self.pos[v][ms] for v in vids] for ms in times], dtype=float)
        vel = np.array([[self.vel[v][ms] for v in vids] for ms in times], dtype=float)
        nan4 = (np.nan,) * 4
        quat = np.array([[self.quat[v].get(ms, nan4) for v in vids] for ms in times], dtype=float)
        flags = np.array([[self.avoid[v].get(ms, 0) for v in vids] for ms in times], dtype=np.int64)
        nan3 = (np.nan,) * 3
        dhat = np.array([[self.dhat[v].get(ms, nan3) for v in vids] for ms in times], dtype=float)
        leaders = [scn.leader.at(x) for x in t]
        slots = [
            [slots_at(ls, scn.schedule.offsets_at(x))[c] for c in cols]
            for ls, x in zip(leaders, t, strict=True)
        ]
        poses = [[ob.pose_at(x) for ob in scn.obstacles] for x in t]
        m = len(scn.obstacles)
        out: dict[str, np.ndarray] = {
            "t": t,
            "pos_enu_m": pos.reshape(len(t), n, 3),
            "vel_enu_mps": vel.reshape(len(t), n, 3),
            "q_wxyz": quat.reshape(len(t), n, 4),
            "slot_enu_m": np.asarray(slots, dtype=float).reshape(len(t), n, 3),
            "leader_pos_enu_m": np.asarray([ls.pos_enu_m for ls in leaders], dtype=float).reshape(
                -1, 3
            ),
            "leader_vel_enu_mps": np.asarray(
                [ls.vel_enu_mps for ls in leaders], dtype=float
            ).reshape(-1, 3),
            "avoiding": (flags & 1).astype(bool).reshape(len(t), n),
            "prohibited_vehicle": (flags & 2).astype(bool).reshape(len(t), n),
            "prohibited_obstacle": (flags & 4).astype(bool).reshape(len(t), n),
            "safety_active": (flags & 8).astype(bool).reshape(len(t), n),
            "trapped": (flags & 16).astype(bool).reshape(len(t), n),
            "infeasible": (flags & 32).astype(bool).reshape(len(t), n),
            "dist_true_mps2": np.asarray(
                [[scn.disturbance.at(x)[0]] * n for x in t], dtype=float
            ).reshape(len(t), n, 3),
            "dist_hat_mps2": dhat.reshape(len(t), n, 3),
            "obstacle_pos_enu_m": np.asarray(
                [[p for p, _ in row] for row in poses], dtype=float
            ).reshape(len(t), m, 3),
            "obstacle_yaw_rad": np.asarray(
                [[y for _, y in row] for row in poses], dtype=float
            ).reshape(len(t), m),
            "obstacle_names": np.asarray([o.name for o in scn.obstacles], dtype=str),
            "vehicle_ids": np.asarray(vids, dtype=np.int64),
            "formation_switch_times_s": np.asarray(scn.schedule.switch_times_s(), dtype=float),
        }
        for k, ob in enumerate(scn.obstacles):
            out[f"obstacle_{k}_vertices_m"] = np.asarray(ob.vertices_m, dtype=float)
            out[f"obstacle_{k}_faces"] = np.asarray(ob.faces, dtype=np.int64)
        return out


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


def text_name(raw: Any) -> str:
    """A MAVLink name field as text (bytes or str, NUL padding dropped)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")

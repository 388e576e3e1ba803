"""The recorded trajectory of a run, typed and defined once.

Both the in-process runner (swarm_sitl.swarm) and the ground station's
recorder (gcs.recorder) build a `Trajectory` with `Trajectory.build`, from the
vehicles' samples and the scenario (the leader, the slots, the obstacle poses
and the true disturbance are evaluated from the scenario at the sample times,
so both give the same world for the same times). Metrics, plots, the report,
the replay and the browser view read it; `save` writes `trajectory.npz` and
`load` reads it back, an older file included; a file that lacks what a
trajectory needs gives one `TrajectoryError` naming the file and the arrays.

Shapes (T samples, N vehicles, M obstacles), ENU metres, m/s, m/s^2, radians;
quaternions `q_wxyz` body FLU to world ENU:

| array | shape | |
| --- | --- | --- |
| t | [T] | sample times, s |
| vehicle_ids | [N] | which vehicle each column is |
| pos_enu_m, vel_enu_mps, slot_enu_m | [T, N, 3] | body and slot x0 + l_i |
| q_wxyz | [T, N, 4] | NaN where no attitude arrived |
| agent_pos_enu_m | [T, N, 3] | the formation agent (in process only, else absent) |
| rotor_radps | [T, N, 4] | (in process only, else absent) |
| leader_pos_enu_m, leader_vel_enu_mps | [T, 3] | |
| avoiding, prohibited_vehicle, prohibited_obstacle | [T, N] bool | formation flags |
| safety_active, trapped, infeasible | [T, N] bool | the safety filter's flags (absent in older files) |
| dist_true_mps2, dist_hat_mps2 | [T, N, 3] | disturbance and its estimate (NaN: none) |
| obstacle_pos_enu_m, obstacle_yaw_rad | [T, M, 3], [T, M] | poses |
| obstacle_names, obstacle_K_vertices_m, obstacle_K_faces | [M], [V, 3], [F, 3] | meshes (body frame) |
| formation_switch_times_s | [K] | |
| safety_distance_m | scalar | the separation line of the plots |
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from protocol.named_values import FormAvd
from world.leader import slots_at
from world.scenario import SAFETY_DISTANCE_M, Scenario


class TrajectoryError(ValueError):
    """A trajectory file or mapping that cannot be used; the message names what."""


@dataclass(frozen=True)
class ObstacleMesh:
    name: str
    vertices_m: np.ndarray
    """[V, 3] in the obstacle's body frame."""
    faces: np.ndarray
    """[F, 3] vertex indices."""


_FLAGS = ("avoiding", "prohibited_vehicle", "prohibited_obstacle")
_OPTIONAL = ("agent_pos_enu_m", "rotor_radps")
_SAFETY_FLAGS = ("safety_active", "trapped", "infeasible")


@dataclass(frozen=True, eq=False)
class Trajectory:
    t: np.ndarray
    vehicle_ids: np.ndarray
    pos_enu_m: np.ndarray
    vel_enu_mps: np.ndarray
    q_wxyz: np.ndarray
    slot_enu_m: np.ndarray
    leader_pos_enu_m: np.ndarray
    leader_vel_enu_mps: np.ndarray
    avoiding: np.ndarray
    prohibited_vehicle: np.ndarray
    prohibited_obstacle: np.ndarray
    dist_true_mps2: np.ndarray
    dist_hat_mps2: np.ndarray
    obstacle_pos_enu_m: np.ndarray
    obstacle_yaw_rad: np.ndarray
    obstacles: tuple[ObstacleMesh, ...]
    formation_switch_times_s: np.ndarray
    safety_distance_m: float = SAFETY_DISTANCE_M
    agent_pos_enu_m: np.ndarray | None = None
    rotor_radps: np.ndarray | None = None
    safety_active: np.ndarray | None = None
    """[T, N] bool: the safety filter changed the command (None: not recorded)."""
    trapped: np.ndarray | None = None
    """[T, N] bool: in a concave trap, flying the way out."""
    infeasible: np.ndarray | None = None
    """[T, N] bool: no command met every safety constraint."""

    @property
    def n_samples(self) -> int:
        return len(self.t)

    @property
    def n_vehicles(self) -> int:
        return len(self.vehicle_ids)

    @property
    def obstacle_names(self) -> list[str]:
        return [o.name for o in self.obstacles]

    # --- building --------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        scn: Scenario,
        t: Sequence[float] | np.ndarray,
        vehicle_ids: Sequence[int],
        pos_enu_m: np.ndarray,
        vel_enu_mps: np.ndarray,
        q_wxyz: np.ndarray,
        flags: np.ndarray,
        dist_hat_mps2: np.ndarray,
        agent_pos_enu_m: np.ndarray | None = None,
        rotor_radps: np.ndarray | None = None,
    ) -> Trajectory:
        """A trajectory from the vehicles' samples (columns in `vehicle_ids`
        order); the world (leader, slots, obstacle poses, true disturbance) is
        the scenario's at the sample times. `flags` [T, N] int: bit 0 avoiding,
        bit 1 within r_u of a vehicle, bit 2 within r_o of an obstacle
        (protocol.mavlink's FORM_AVD bits)."""
        ts = np.asarray(t, dtype=float)
        n_t, ids = len(ts), np.asarray(vehicle_ids, dtype=np.int64)
        n, cols = len(ids), [int(v) - 1 for v in ids]
        leaders = [scn.leader.at(float(x)) for x in ts]
        every = [  # every vehicle's slot once per sample, then the columns asked
            slots_at(ls, scn.schedule.offsets_at(float(x)))
            for ls, x in zip(leaders, ts, strict=True)
        ]
        slots = [[row[c] for c in cols] for row in every]
        poses = [[ob.pose_at(float(x)) for ob in scn.obstacles] for x in ts]
        m = len(scn.obstacles)
        f = np.asarray(flags, dtype=np.int64).reshape(n_t, n)

        def arr(x: Any, shape: tuple[int, ...], dtype: Any = float) -> np.ndarray:
            return np.asarray(x, dtype=dtype).reshape(shape)

        return cls(
            t=ts,
            vehicle_ids=ids,
            pos_enu_m=arr(pos_enu_m, (n_t, n, 3)),
            vel_enu_mps=arr(vel_enu_mps, (n_t, n, 3)),
            q_wxyz=arr(q_wxyz, (n_t, n, 4)),
            slot_enu_m=arr(slots, (n_t, n, 3)),
            leader_pos_enu_m=arr([ls.pos_enu_m for ls in leaders], (n_t, 3)),
            leader_vel_enu_mps=arr([ls.vel_enu_mps for ls in leaders], (n_t, 3)),
            avoiding=(f & FormAvd.AVOIDING).astype(bool),
            prohibited_vehicle=(f & FormAvd.NEAR_VEHICLE).astype(bool),
            prohibited_obstacle=(f & FormAvd.NEAR_OBSTACLE).astype(bool),
            dist_true_mps2=arr([[scn.disturbance.at(float(x))[0]] * n for x in ts], (n_t, n, 3)),
            dist_hat_mps2=arr(dist_hat_mps2, (n_t, n, 3)),
            obstacle_pos_enu_m=arr([[p for p, _ in row] for row in poses], (n_t, m, 3)),
            obstacle_yaw_rad=arr([[y for _, y in row] for row in poses], (n_t, m)),
            obstacles=tuple(
                ObstacleMesh(
                    ob.name,
                    np.asarray(ob.vertices_m, dtype=float),
                    np.asarray(ob.faces, dtype=np.int64),
                )
                for ob in scn.obstacles
            ),
            formation_switch_times_s=np.asarray(scn.schedule.switch_times_s(), dtype=float),
            agent_pos_enu_m=None if agent_pos_enu_m is None else arr(agent_pos_enu_m, (n_t, n, 3)),
            rotor_radps=None if rotor_radps is None else arr(rotor_radps, (n_t, n, 4)),
            safety_active=(f & FormAvd.SAFETY_FILTER).astype(bool),
            trapped=(f & FormAvd.TRAPPED).astype(bool),
            infeasible=(f & FormAvd.INFEASIBLE).astype(bool),
        )

    # --- the npz file ----------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of trajectory.npz, by the names in the module docstring."""
        out: dict[str, np.ndarray] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "obstacles":
                out["obstacle_names"] = np.asarray([o.name for o in value], dtype=str)
                for k, o in enumerate(value):
                    out[f"obstacle_{k}_vertices_m"] = o.vertices_m
                    out[f"obstacle_{k}_faces"] = o.faces
            elif value is not None:
                out[f.name] = np.asarray(value)
        return out

    def save(self, path: Path) -> None:
        np.savez_compressed(path, **self.arrays())  # type: ignore[arg-type]

    @classmethod
    def load(cls, path: Path) -> Trajectory:
        """Read a trajectory.npz; TrajectoryError naming the file and what is
        missing or misshaped (an older file without the optional arrays loads)."""
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            raise TrajectoryError(f"{path}: not a readable trajectory.npz ({exc})") from None
        try:
            return cls.from_mapping(data)
        except TrajectoryError as exc:
            raise TrajectoryError(f"{path}: {exc}") from None

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> Trajectory:
        """From the arrays of a trajectory.npz (or a dict of them), checked.
        Obstacle arrays may be absent (a run without obstacles); so may
        q_wxyz, the disturbance arrays and the prohibited-zone flags of old
        files (NaN and False then)."""
        required = ("t", "pos_enu_m", "vel_enu_mps", "slot_enu_m", "leader_pos_enu_m")
        missing = [k for k in required if k not in data]
        if missing:
            raise TrajectoryError(f"missing arrays {', '.join(missing)}")
        t = np.asarray(data["t"], dtype=float).reshape(-1)
        pos = np.asarray(data["pos_enu_m"], dtype=float)
        if pos.ndim != 3 or pos.shape[0] != len(t) or pos.shape[2] != 3:
            raise TrajectoryError(f"pos_enu_m must be [T={len(t)}, N, 3], got {pos.shape}")
        n_t, n = pos.shape[:2]

        def vec(key: str, trailing: tuple[int, ...], fill: Any = np.nan) -> np.ndarray:
            if key not in data:
                return np.full((n_t, n, *trailing), fill)
            arr = np.asarray(data[key], dtype=type(fill) if isinstance(fill, bool) else float)
            if arr.shape != (n_t, n, *trailing):
                raise TrajectoryError(
                    f"{key} must have shape {(n_t, n, *trailing)}, got {arr.shape}"
                )
            return arr

        leader = np.asarray(data["leader_pos_enu_m"], dtype=float)
        if leader.shape != (n_t, 3):
            raise TrajectoryError(
                f"leader_pos_enu_m must have shape {(n_t, 3)}, got {leader.shape}"
            )
        ids = np.asarray(data.get("vehicle_ids", np.arange(1, n + 1)), dtype=np.int64).reshape(-1)
        if ids.shape != (n,):
            raise TrajectoryError(f"vehicle_ids must have shape {(n,)}, got {ids.shape}")
        opos, oyaw, obstacles = _obstacles_from(data, n_t)
        optional = {
            key: vec(key, (3,) if key == "agent_pos_enu_m" else (4,))
            for key in _OPTIONAL
            if key in data
        }
        optional.update({key: vec(key, (), False) for key in _SAFETY_FLAGS if key in data})
        return cls(
            t=t,
            vehicle_ids=ids,
            pos_enu_m=pos,
            vel_enu_mps=vec("vel_enu_mps", (3,)),
            q_wxyz=vec("q_wxyz", (4,)),
            slot_enu_m=vec("slot_enu_m", (3,)),
            leader_pos_enu_m=leader,
            leader_vel_enu_mps=np.asarray(
                data.get("leader_vel_enu_mps", np.full((n_t, 3), np.nan)), dtype=float
            ).reshape(n_t, 3),
            avoiding=vec("avoiding", (), False),
            prohibited_vehicle=vec("prohibited_vehicle", (), False),
            prohibited_obstacle=vec("prohibited_obstacle", (), False),
            dist_true_mps2=vec("dist_true_mps2", (3,)),
            dist_hat_mps2=vec("dist_hat_mps2", (3,)),
            obstacle_pos_enu_m=opos,
            obstacle_yaw_rad=oyaw,
            obstacles=tuple(obstacles),
            formation_switch_times_s=np.asarray(
                data.get("formation_switch_times_s", ()), dtype=float
            ).reshape(-1),
            safety_distance_m=float(
                np.asarray(data.get("safety_distance_m", SAFETY_DISTANCE_M)).reshape(-1)[0]
            ),
            **optional,
        )

    def select(self, keep: np.ndarray) -> Trajectory:
        """The same run at the samples `keep` (a [T] bool mask) only."""
        changes: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            per_sample = f.name not in ("vehicle_ids", "formation_switch_times_s")
            if isinstance(value, np.ndarray) and per_sample and len(value) == len(self.t):
                changes[f.name] = value[keep]
        return replace(self, **changes)


def _obstacles_from(
    data: Mapping[str, Any], n_t: int
) -> tuple[np.ndarray, np.ndarray, list[ObstacleMesh]]:
    """The obstacle poses [T, M, 3], yaws [T, M] and meshes of a trajectory.npz
    (empty for a run without obstacles), checked."""
    names = [str(x) for x in np.asarray(data.get("obstacle_names", ()), dtype=str).reshape(-1)]
    m = len(names)
    opos = np.asarray(data.get("obstacle_pos_enu_m", np.zeros((n_t, m, 3))), dtype=float)
    oyaw = np.asarray(data.get("obstacle_yaw_rad", np.zeros((n_t, m))), dtype=float)
    if opos.shape != (n_t, m, 3) or oyaw.shape != (n_t, m):
        raise TrajectoryError(
            f"obstacle pose arrays must be [T, M={m}, 3] and [T, M], "
            f"got {opos.shape} and {oyaw.shape}"
        )
    obstacles = []
    for k, name in enumerate(names):
        vk, fk = f"obstacle_{k}_vertices_m", f"obstacle_{k}_faces"
        if vk not in data or fk not in data:
            raise TrajectoryError(f"obstacle {name!r} has no {vk} / {fk}")
        obstacles.append(
            ObstacleMesh(
                name,
                np.asarray(data[vk], dtype=float).reshape(-1, 3),
                np.asarray(data[fk], dtype=np.int64).reshape(-1, 3),
            )
        )
    return opos, oyaw, obstacles

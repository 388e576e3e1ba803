"""Schemas of every zenoh payload, encoded with msgspec msgpack.

Each payload is a frozen msgspec Struct that refuses unknown fields. On the wire it
is a msgpack map whose first two entries are `"type"` (the class name, a msgspec
tag) and `"schema"` (`SCHEMA_VERSION`); floats are float64, so every value comes
back bit-exact. Maps rather than arrays: a payload can be read by any msgpack tool,
and a wrong or missing field is reported by name.

Frames and units: world ENU, metres, m/s, m/s^2; quaternions `q_wxyz`, body FLU to
world ENU; all times `t_s` are simulated seconds; vectors are tuples of 3 floats.

Validation happens in `__post_init__`, which msgspec runs both when a payload is
built and when it is decoded, so an invalid message cannot exist on either side:
NaN or inf anywhere, a quaternion that is not unit (within 1e-3), a vehicle id
outside 1..250, a mesh index outside its vertex list. Building one raises
`PayloadError`; `decode` turns every way a byte string can be wrong into
`PayloadError` (never another exception), whose `reason` is one of `REASONS`.
Vectors given as lists or numpy arrays are stored as tuples of Python floats (ints
as floats), and lists of entries (`poses`, `agents`, ...) as tuples, so a
payload is immutable and what is encoded compares equal after decoding.

    data = encode(LeaderState(t_s=1.0, pos_enu_m=(0, 0, 2), ...))
    msg = decode(sample.payload.to_bytes(), LeaderState)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final, TypeVar

import msgspec
import numpy as np
import numpy.typing as npt

from protocol.keys import OBSTACLE_NAME_MAX
from protocol.payload_checks import (
    MODE_NAME_MAX,
    QUAT_NORM_TOLERANCE,
    REASONS,
    SCHEMA_VERSION,
    PayloadError,
    Quat,
    Vec3,
    _agents,
    _check_schema,
    _count,
    _flag,
    _obstacle_name,
    _positions,
    _real,
    _sequence,
    _set,
    _text,
    _unique,
    _vec3,
    _vector,
    _vid,
    _vids,
)
from protocol.run_modes import METHODS


class _Payload(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True, tag=True):
    """Common base: tag `type` = class name, then `schema`, then the class's fields."""

    schema: int = SCHEMA_VERSION


# ---------------------------------------------------------------- message types


class LeaderState(_Payload, frozen=True, kw_only=True):
    """The virtual leader at simulated time `t_s` (ENU). `sent_mono_s`: the
    sender's CLOCK_MONOTONIC at publication (0 = not stamped), from which a
    receiver on the same host measures the latency."""

    t_s: float
    pos_enu_m: Vec3
    vel_enu_mps: Vec3
    acc_enu_mps2: Vec3
    sent_mono_s: float = 0.0

    def __post_init__(self) -> None:
        _check_schema("LeaderState", self.schema)
        _set(self, "t_s", _real("LeaderState.t_s", self.t_s))
        _set(self, "sent_mono_s", _real("LeaderState.sent_mono_s", self.sent_mono_s))
        for f in ("pos_enu_m", "vel_enu_mps", "acc_enu_mps2"):
            _set(self, f, _vec3(f"LeaderState.{f}", getattr(self, f)))


class VehicleState(_Payload, frozen=True, kw_only=True):
    """One vehicle at lockstep tick `tick` (simulated time `t_s`).

    `agent_*` is the vehicle's formation reference agent (the state its neighbours
    consume); `pos_enu_m`, `vel_enu_mps`, `q_wxyz` are the rigid body. `mode` is the
    flight-mode name shown to users (`protocol.mavlink.mode_name`).
    """

    vid: int
    t_s: float
    tick: int
    agent_pos_enu_m: Vec3
    agent_vel_enu_mps: Vec3
    pos_enu_m: Vec3
    vel_enu_mps: Vec3
    q_wxyz: Quat
    armed: bool
    landed: bool
    mode: str
    trapped: bool = False
    """In a concave trap, flying its escape path (vehicle_sim.formation.trap):
    its neighbours' consensus takes it near its slot, so it drags no one."""

    def __post_init__(self) -> None:
        n = "VehicleState"
        _check_schema(n, self.schema)
        _set(self, "vid", _vid(f"{n}.vid", self.vid))
        _set(self, "t_s", _real(f"{n}.t_s", self.t_s))
        _set(self, "tick", _count(f"{n}.tick", self.tick))
        for f in ("agent_pos_enu_m", "agent_vel_enu_mps", "pos_enu_m", "vel_enu_mps"):
            _set(self, f, _vec3(f"{n}.{f}", getattr(self, f)))
        q = _vector(f"{n}.q_wxyz", self.q_wxyz, 4)
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
            raise PayloadError(
                "value", f"{n}.q_wxyz has norm {norm!r}; it must be 1 within {QUAT_NORM_TOLERANCE}"
            )
        _set(self, "q_wxyz", q)
        _set(self, "armed", _flag(f"{n}.armed", self.armed))
        _set(self, "landed", _flag(f"{n}.landed", self.landed))
        _set(self, "trapped", _flag(f"{n}.trapped", self.trapped))
        _text(f"{n}.mode", self.mode, MODE_NAME_MAX)


class ObstacleMesh(_Payload, frozen=True, kw_only=True):
    """One obstacle's triangle mesh in its body frame (metres).

    `vertices_m`: float64 little-endian, n_vertices x 3; `faces`: int32
    little-endian vertex indices, n_faces x 3. Build it with
    `obstacle_mesh_from_arrays` and read it with `.arrays()`.
    """

    name: str
    vertices_m: bytes
    faces: bytes
    n_vertices: int
    n_faces: int

    def __post_init__(self) -> None:
        n = "ObstacleMesh"
        _check_schema(n, self.schema)
        _obstacle_name(f"{n}.name", self.name)
        for f in ("vertices_m", "faces"):
            raw = getattr(self, f)
            if not isinstance(raw, bytes | bytearray | memoryview):
                raise PayloadError("fields", f"{n}.{f} must be bytes, got {type(raw).__name__}")
            _set(self, f, bytes(raw))
        nv = _count(f"{n}.n_vertices", self.n_vertices)
        nf = _count(f"{n}.n_faces", self.n_faces)
        if nv < 3 or nv > 2**31 - 1:
            raise PayloadError("value", f"{n}.n_vertices is {nv}; it must be 3..2**31-1")
        if nf < 1:
            raise PayloadError("value", f"{n}.n_faces is {nf}; it must be >= 1")
        if len(self.vertices_m) != 24 * nv:
            raise PayloadError(
                "value", f"{n}.vertices_m has {len(self.vertices_m)} bytes, expected 24 * {nv}"
            )
        if len(self.faces) != 12 * nf:
            raise PayloadError(
                "value", f"{n}.faces has {len(self.faces)} bytes, expected 12 * {nf}"
            )
        _set(self, "n_vertices", nv)
        _set(self, "n_faces", nf)
        vertices = np.frombuffer(self.vertices_m, dtype="<f8")
        if not np.isfinite(vertices).all():
            raise PayloadError("non_finite", f"{n}.vertices_m holds a NaN or inf coordinate")
        faces = np.frombuffer(self.faces, dtype="<i4")
        lo, hi = int(faces.min()), int(faces.max())
        if lo < 0 or hi >= nv:
            raise PayloadError(
                "value", f"{n}.faces holds index {lo if lo < 0 else hi}, outside 0..{nv - 1}"
            )

    def arrays(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
        """(vertices_m [V, 3] float64, faces [F, 3] int64): fresh, writable arrays."""
        vertices = np.frombuffer(self.vertices_m, dtype="<f8").astype(np.float64)
        faces = np.frombuffer(self.faces, dtype="<i4").astype(np.int64)
        return vertices.reshape(self.n_vertices, 3), faces.reshape(self.n_faces, 3)


def obstacle_mesh_from_arrays(
    name: str, vertices: npt.ArrayLike, faces: npt.ArrayLike
) -> ObstacleMesh:
    """An ObstacleMesh from vertices [V, 3] (metres) and integer faces [F, 3]."""
    try:
        v = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise PayloadError("fields", f"vertices are not numbers: {e}") from None
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise PayloadError("value", f"vertices have shape {v.shape}, expected (V, 3)")
    if f.ndim != 2 or f.shape[1] != 3:
        raise PayloadError("value", f"faces have shape {f.shape}, expected (F, 3)")
    if f.size and f.dtype.kind not in "iu":
        raise PayloadError("fields", f"faces must be integers, got dtype {f.dtype}")
    if f.size and (int(f.min()) < 0 or int(f.max()) >= len(v)):
        raise PayloadError("value", f"faces hold an index outside 0..{len(v) - 1}")
    return ObstacleMesh(
        name=name,
        vertices_m=v.astype("<f8").tobytes(),
        faces=f.astype("<i4").tobytes(),
        n_vertices=len(v),
        n_faces=len(f),
    )


class ObstaclePose(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Pose of one obstacle's body frame at the enclosing ObstaclePoses.t_s.

    Not a payload on its own (no tag, no schema: ObstaclePoses carries them).
    Motion law: position moves at the constant `vel_enu_mps`, yaw (about ENU z) at
    the constant `yaw_rate_radps`, so a receiver can extrapolate (`extrapolate`).
    """

    name: str
    pos_enu_m: Vec3
    vel_enu_mps: Vec3
    yaw_rad: float
    yaw_rate_radps: float

    def __post_init__(self) -> None:
        n = "ObstaclePose"
        _obstacle_name(f"{n}.name", self.name)
        _set(self, "pos_enu_m", _vec3(f"{n}.pos_enu_m", self.pos_enu_m))
        _set(self, "vel_enu_mps", _vec3(f"{n}.vel_enu_mps", self.vel_enu_mps))
        _set(self, "yaw_rad", _real(f"{n}.yaw_rad", self.yaw_rad))
        _set(self, "yaw_rate_radps", _real(f"{n}.yaw_rate_radps", self.yaw_rate_radps))

    def extrapolate(self, dt_s: float) -> ObstaclePose:
        """The pose `dt_s` later under the linear + yaw-rate law (yaw not wrapped)."""
        x, y, z = self.pos_enu_m
        vx, vy, vz = self.vel_enu_mps
        return msgspec.structs.replace(
            self,
            pos_enu_m=(x + vx * dt_s, y + vy * dt_s, z + vz * dt_s),
            yaw_rad=self.yaw_rad + self.yaw_rate_radps * dt_s,
        )


class ObstaclePoses(_Payload, frozen=True, kw_only=True):
    """Poses of all obstacles at simulated time `t_s` (names unique)."""

    t_s: float
    poses: Sequence[ObstaclePose]

    def __post_init__(self) -> None:
        n = "ObstaclePoses"
        _check_schema(n, self.schema)
        _set(self, "t_s", _real(f"{n}.t_s", self.t_s))
        poses = _sequence(f"{n}.poses", self.poses)
        for k, p in enumerate(poses):
            if not isinstance(p, ObstaclePose):
                raise PayloadError("fields", f"{n}.poses[{k}] must be an ObstaclePose")
        _unique(f"{n}.poses", [p.name for p in poses])
        _set(self, "poses", poses)

    def at(self, t_s: float) -> ObstaclePoses:
        """All poses extrapolated to simulated time `t_s`."""
        dt_s = t_s - self.t_s
        return ObstaclePoses(t_s=t_s, poses=tuple(p.extrapolate(dt_s) for p in self.poses))


class ClockTick(_Payload, frozen=True, kw_only=True):
    """Lockstep: advance to tick `tick` (simulated time `t_s`); the leader there,
    and every vehicle's formation-agent (position, velocity) at `t_s`, relayed
    by the ground station that holds the clock. A vehicle takes its
    in-neighbours' states for the consensus term and the others' positions for
    repulsion (standing in for onboard sensing). Relaying them in the tick,
    instead of waiting for each neighbour's own message, makes a lockstep run
    immune to subscription races."""

    tick: int
    t_s: float
    leader: LeaderState
    agents: tuple[tuple[int, Vec3, Vec3], ...] = ()
    trapped: tuple[int, ...] = ()
    """The vehicles in a concave trap at `t_s` (VehicleState.trapped)."""

    def __post_init__(self) -> None:
        n = "ClockTick"
        _check_schema(n, self.schema)
        _set(self, "tick", _count(f"{n}.tick", self.tick))
        _set(self, "t_s", _real(f"{n}.t_s", self.t_s))
        if not isinstance(self.leader, LeaderState):
            raise PayloadError("fields", f"{n}.leader must be a LeaderState")
        _set(self, "agents", _agents(f"{n}.agents", self.agents))
        _set(self, "trapped", _vids(f"{n}.trapped", self.trapped))


class Proximity(_Payload, frozen=True, kw_only=True):
    """Real time: the vehicles' agent positions and velocities at `t_s` (the
    safety filter's pair barriers; `velocities` empty or for every position)."""

    t_s: float
    positions: tuple[tuple[int, Vec3], ...]
    velocities: tuple[tuple[int, Vec3], ...] = ()

    def __post_init__(self) -> None:
        n = "Proximity"
        _check_schema(n, self.schema)
        _set(self, "t_s", _real(f"{n}.t_s", self.t_s))
        _set(self, "positions", _positions(f"{n}.positions", self.positions))
        _set(self, "velocities", _positions(f"{n}.velocities", self.velocities))
        if self.velocities and {v for v, _ in self.velocities} != {v for v, _ in self.positions}:
            raise PayloadError("fields", f"{n}.velocities must name the vehicles of positions")


SCENARIO_METHODS: Final = METHODS
MAX_SCENARIO_TEXT: Final = 60 * 1024


class ScenarioConfig(_Payload, frozen=True, kw_only=True):
    """The scenario file's text (formation schedule, topology, gains, disturbance),
    the avoidance method and the safety switch, so a vehicle on another machine
    needs no files; it parses the text with the same loader (world.scenario) and rejects it if
    invalid. Obstacles travel separately as ObstacleMesh and ObstaclePoses;
    `obstacle_names` says which ones a vehicle must have before flying."""

    toml_text: str
    method: str
    obstacle_names: tuple[str, ...] = ()
    safety: bool = True  # the safety filter onboard (off: the paper's law exactly)

    def __post_init__(self) -> None:
        n = "ScenarioConfig"
        _check_schema(n, self.schema)
        if not isinstance(self.toml_text, str) or not 1 <= len(self.toml_text) <= MAX_SCENARIO_TEXT:
            raise PayloadError(
                "value", f"{n}.toml_text must be 1..{MAX_SCENARIO_TEXT} characters of text"
            )
        if self.method not in SCENARIO_METHODS:
            raise PayloadError(
                "value", f"{n}.method must be one of {SCENARIO_METHODS}, got {self.method!r}"
            )
        names = tuple(
            _obstacle_name(f"{n}.obstacle_names[{k}]", x)
            for k, x in enumerate(_sequence(f"{n}.obstacle_names", self.obstacle_names))
        )
        _unique(f"{n}.obstacle_names", list(names))
        _set(self, "obstacle_names", names)
        if type(self.safety) is not bool:
            raise PayloadError("value", f"{n}.safety must be true or false")


# ---------------------------------------------------------------- encode / decode

KIB: Final = 1024
MAX_BYTES: Final[dict[type[msgspec.Struct], int]] = {
    LeaderState: 4 * KIB,
    VehicleState: 4 * KIB,
    ClockTick: 16 * KIB,
    Proximity: 16 * KIB,
    ScenarioConfig: 64 * KIB,
    # grows with the number of obstacles (about 170 bytes a pose)
    ObstaclePoses: 64 * KIB,
    ObstacleMesh: 8 * KIB * KIB,
}

P = TypeVar("P", bound=msgspec.Struct)

_ENCODER = msgspec.msgpack.Encoder()
_DECODERS: dict[type[msgspec.Struct], msgspec.msgpack.Decoder[Any]] = {
    t: msgspec.msgpack.Decoder(t) for t in MAX_BYTES
}


class _Envelope(msgspec.Struct):
    """The two leading entries of every payload; all other entries are skipped."""

    type: Any = None
    schema: Any = None


_ENVELOPE = msgspec.msgpack.Decoder(_Envelope)


def encode(msg: msgspec.Struct) -> bytes:
    """msgpack bytes of a payload; PayloadError("size") if over its MAX_BYTES."""
    limit = MAX_BYTES.get(type(msg))
    if limit is None:
        raise TypeError(f"{type(msg).__name__} is not a protocol payload type")
    data = _ENCODER.encode(msg)
    if len(data) > limit:
        raise PayloadError(
            "size",
            f"{type(msg).__name__} encodes to {len(data)} bytes, over its {limit}-byte limit",
        )
    return data


def decode(data: bytes | bytearray | memoryview, type_: type[P]) -> P:
    """The payload of type `type_` in `data`, validated; PayloadError otherwise."""
    limit = MAX_BYTES.get(type_)
    if limit is None:
        raise TypeError(f"{getattr(type_, '__name__', type_)!r} is not a protocol payload type")
    name = type_.__name__
    if not isinstance(data, bytes | bytearray | memoryview):
        raise PayloadError("msgpack", f"{name} payload must be bytes, got {type(data).__name__}")
    size = memoryview(data).nbytes
    if size > limit:
        raise PayloadError("size", f"{name} payload is {size} bytes, over its {limit}-byte limit")
    try:
        head = _ENVELOPE.decode(data)
    except msgspec.ValidationError:
        raise PayloadError("type", f"{name} payload is not a msgpack map") from None
    except (msgspec.DecodeError, RecursionError) as e:
        raise PayloadError("msgpack", f"{name} payload is not valid msgpack: {e}") from None
    if head.type != name:
        got = "no 'type' entry" if head.type is None else f"a {head.type!r} message"
        raise PayloadError("type", f"expected a {name} payload, got {got}")
    if type(head.schema) is not int:
        raise PayloadError("schema", f"{name} payload has no int 'schema' entry")
    if head.schema != SCHEMA_VERSION:
        raise PayloadError(
            "schema",
            f"{name} payload has schema version {head.schema}, this build reads {SCHEMA_VERSION}",
        )
    try:
        msg: P = _DECODERS[type_].decode(data)
    except msgspec.ValidationError as e:
        cause = e.__cause__
        if isinstance(cause, PayloadError):
            raise PayloadError(cause.reason, f"{name} payload: {e}") from None
        raise PayloadError("fields", f"{name} payload: {e}") from None
    except (msgspec.DecodeError, RecursionError) as e:
        raise PayloadError("msgpack", f"{name} payload is not valid msgpack: {e}") from None
    return msg


__all__ = [
    "MAX_BYTES",
    "OBSTACLE_NAME_MAX",
    "REASONS",
    "SCHEMA_VERSION",
    "ClockTick",
    "LeaderState",
    "ObstacleMesh",
    "ObstaclePose",
    "ObstaclePoses",
    "PayloadError",
    "Proximity",
    "ScenarioConfig",
    "VehicleState",
    "decode",
    "encode",
    "obstacle_mesh_from_arrays",
]

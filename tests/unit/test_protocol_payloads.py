"""zenoh payloads: round trips, golden bytes, and every way a payload is refused."""

from __future__ import annotations

import math
import random
import string
from typing import Any

import hypothesis.strategies as st
import msgspec
import numpy as np
import pytest
from hypothesis import given, settings

from protocol.payloads import (
    MAX_BYTES,
    REASONS,
    SCHEMA_VERSION,
    ClockTick,
    LeaderState,
    ObstacleMesh,
    ObstaclePose,
    ObstaclePoses,
    PayloadError,
    VehicleState,
    decode,
    encode,
    obstacle_mesh_from_arrays,
)

# ---------------------------------------------------------------- fixtures

LEADER = LeaderState(
    t_s=12.5,
    pos_enu_m=(7.5, -1.25, 2.0),
    vel_enu_mps=(0.6, 0.0, -0.0),
    acc_enu_mps2=(0.0, 0.01, 0.0),
)
VEHICLE = VehicleState(
    vid=3,
    t_s=12.5,
    tick=1250,
    agent_pos_enu_m=(7.5, -0.25, 2.0),
    agent_vel_enu_mps=(0.6, 0.0, 0.0),
    pos_enu_m=(7.49, -0.26, 1.98),
    vel_enu_mps=(0.59, 0.01, -0.02),
    q_wxyz=(1.0, 0.0, 0.0, 0.0),
    armed=True,
    landed=False,
    mode="Offboard",
)
TETRA_V = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
TETRA_F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
MESH = obstacle_mesh_from_arrays("rock", TETRA_V, TETRA_F)
POSES = ObstaclePoses(
    t_s=3.0,
    poses=[
        ObstaclePose(
            name="o1", pos_enu_m=(5, 0, 2), vel_enu_mps=(-1, 0, 0), yaw_rad=0.5, yaw_rate_radps=0.1
        ),
        ObstaclePose(
            name="rock", pos_enu_m=(10, 1, 0), vel_enu_mps=(0, 0, 0), yaw_rad=0, yaw_rate_radps=0
        ),
    ],
)
TICK = ClockTick(tick=1250, t_s=12.5, leader=LEADER)
SAMPLES: list[msgspec.Struct] = [LEADER, VEHICLE, MESH, POSES, TICK]


def raw(obj: Any) -> bytes:
    """Hand-made msgpack, bypassing our validation."""
    return msgspec.msgpack.encode(obj)


def as_dict(msg: msgspec.Struct) -> dict[str, Any]:
    out: dict[str, Any] = msgspec.msgpack.decode(encode(msg))
    return out


def refused(data: bytes, type_: type[msgspec.Struct], reason: str, match: str | None = None) -> str:
    with pytest.raises(PayloadError, match=match) as info:
        decode(data, type_)
    assert info.value.reason == reason, str(info.value)
    return str(info.value)


# ---------------------------------------------------------------- golden bytes

LEADER_GOLDEN = bytes.fromhex(
    "87a474797065ab4c65616465725374617465a6736368656d6102a3745f73cb40"
    "29000000000000a9706f735f656e755f6d93cb401e000000000000cbbff40000"
    "00000000cb4000000000000000ab76656c5f656e755f6d707393cb3fe3333333"
    "333333cb0000000000000000cb8000000000000000ac6163635f656e755f6d70"
    "733293cb0000000000000000cb3f847ae147ae147bcb0000000000000000ab73"
    "656e745f6d6f6e6f5f73cb0000000000000000"
)
VEHICLE_GOLDEN = bytes.fromhex(
    "8ea474797065ac56656869636c655374617465a6736368656d6102a376696403"
    "a3745f73cb4029000000000000a47469636bcd04e2af6167656e745f706f735f"
    "656e755f6d93cb401e000000000000cbbfd0000000000000cb40000000000000"
    "00b16167656e745f76656c5f656e755f6d707393cb3fe3333333333333cb0000"
    "000000000000cb0000000000000000a9706f735f656e755f6d93cb401df5c28f"
    "5c28f6cbbfd0a3d70a3d70a4cb3fffae147ae147aeab76656c5f656e755f6d70"
    "7393cb3fe2e147ae147ae1cb3f847ae147ae147bcbbf947ae147ae147ba6715f"
    "7778797a94cb3ff0000000000000cb0000000000000000cb0000000000000000"
    "cb0000000000000000a561726d6564c3a66c616e646564c2a46d6f6465a84f66"
    "66626f617264a774726170706564c2"
)


def test_golden_leader_state() -> None:
    assert encode(LEADER) == LEADER_GOLDEN
    back = decode(LEADER_GOLDEN, LeaderState)
    assert back == LEADER
    assert math.copysign(1.0, back.vel_enu_mps[2]) == -1.0  # -0.0 kept


def test_golden_vehicle_state() -> None:
    assert encode(VEHICLE) == VEHICLE_GOLDEN
    assert decode(VEHICLE_GOLDEN, VehicleState) == VEHICLE


def test_wire_shape_is_a_map_led_by_type_and_schema() -> None:
    for msg in SAMPLES:
        d = as_dict(msg)
        assert list(d)[:2] == ["type", "schema"]
        assert d["type"] == type(msg).__name__
        assert d["schema"] == SCHEMA_VERSION == 2
    assert list(as_dict(VEHICLE)) == ["type", "schema", *VehicleState.__struct_fields__[1:]]


def test_ints_and_numpy_values_are_stored_as_python_floats() -> None:
    built = LeaderState(
        t_s=np.float32(12.5),  # type: ignore[arg-type]
        pos_enu_m=np.array([7.5, -1.25, 2]),  # type: ignore[arg-type]
        vel_enu_mps=[0.6, 0, -0.0],  # type: ignore[arg-type]
        acc_enu_mps2=(0, 0.01, 0),
    )
    assert isinstance(POSES.poses, tuple)
    assert all(type(c) is float for c in built.pos_enu_m + built.acc_enu_mps2)
    assert encode(built) == LEADER_GOLDEN


# ---------------------------------------------------------------- round trips

finite = st.floats(allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite)
vids = st.integers(1, 250)
counts = st.integers(0, 2**63 - 1)


@st.composite
def unit_quats(draw: st.DrawFn) -> tuple[float, float, float, float]:
    c = draw(st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: sum(x * x for x in q) > 0.01))
    n = math.sqrt(sum(x * x for x in c))
    return (c[0] / n, c[1] / n, c[2] / n, c[3] / n)


leaders = st.builds(LeaderState, t_s=finite, pos_enu_m=vec3, vel_enu_mps=vec3, acc_enu_mps2=vec3)
printable = st.text(alphabet=string.printable.strip() + " ", min_size=1, max_size=32).filter(
    lambda s: s.isprintable()
)
vehicles = st.builds(
    VehicleState,
    vid=vids,
    t_s=finite,
    tick=counts,
    agent_pos_enu_m=vec3,
    agent_vel_enu_mps=vec3,
    pos_enu_m=vec3,
    vel_enu_mps=vec3,
    q_wxyz=unit_quats(),
    armed=st.booleans(),
    landed=st.booleans(),
    mode=printable,
)
names = st.text(alphabet=string.ascii_lowercase + string.digits + "-_", min_size=1, max_size=64)
poses = st.builds(
    ObstaclePose,
    name=names,
    pos_enu_m=vec3,
    vel_enu_mps=vec3,
    yaw_rad=finite,
    yaw_rate_radps=finite,
)
pose_sets = st.builds(
    ObstaclePoses,
    t_s=finite,
    poses=st.lists(poses, max_size=6, unique_by=lambda p: p.name),
)


@settings(max_examples=150, deadline=None)
@given(leaders)
def test_leader_state_round_trip(msg: LeaderState) -> None:
    assert decode(encode(msg), LeaderState) == msg


@settings(max_examples=150, deadline=None)
@given(vehicles)
def test_vehicle_state_round_trip(msg: VehicleState) -> None:
    data = encode(msg)
    assert decode(data, VehicleState) == msg
    assert decode(bytearray(data), VehicleState) == msg
    assert decode(memoryview(data), VehicleState) == msg


@settings(max_examples=100, deadline=None)
@given(pose_sets)
def test_obstacle_poses_round_trip(msg: ObstaclePoses) -> None:
    assert decode(encode(msg), ObstaclePoses) == msg


@settings(max_examples=100, deadline=None)
@given(counts, finite, leaders)
def test_clock_tick_round_trip(tick: int, t_s: float, leader: LeaderState) -> None:
    msg = ClockTick(tick=tick, t_s=t_s, leader=leader)
    assert decode(encode(msg), ClockTick) == msg


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 300), st.integers(1, 600), st.integers(0, 2**32 - 1))
def test_obstacle_mesh_round_trip(n_vertices: int, n_faces: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    vertices = rng.normal(scale=50.0, size=(n_vertices, 3))
    faces = rng.integers(0, n_vertices, size=(n_faces, 3))
    mesh = obstacle_mesh_from_arrays("m-1", vertices, faces)
    back = decode(encode(mesh), ObstacleMesh)
    assert back == mesh
    v, f = back.arrays()
    assert v.dtype == np.float64 and f.dtype == np.int64
    np.testing.assert_array_equal(v, vertices)  # bit-exact
    np.testing.assert_array_equal(f, faces)
    v[0, 0] = 1.0  # fresh, writable copies
    f[0, 0] = 0


def test_every_sample_round_trips() -> None:
    for msg in SAMPLES:
        assert decode(encode(msg), type(msg)) == msg
        assert len(encode(msg)) <= MAX_BYTES[type(msg)]


def test_size_limits() -> None:
    small = (LeaderState, VehicleState)
    assert all(MAX_BYTES[t] == 4096 for t in small)
    assert MAX_BYTES[ClockTick] == 16384  # carries one position per vehicle
    assert MAX_BYTES[ObstaclePoses] == 65536
    assert MAX_BYTES[ObstacleMesh] == 8 * 1024 * 1024


def test_obstacle_poses_extrapolate_the_linear_yaw_rate_law() -> None:
    later = POSES.at(5.0)
    assert later.t_s == 5.0
    o1 = later.poses[0]
    assert o1.pos_enu_m == (3.0, 0.0, 2.0)
    assert o1.yaw_rad == pytest.approx(0.7)
    assert later.poses[1] == POSES.poses[1]


# ---------------------------------------------------------------- refusals


def test_refuses_oversized_payloads() -> None:
    refused(b"\x00" * 4097, LeaderState, "size", "4097 bytes")
    refused(bytes(encode(VEHICLE)).ljust(4097, b"\x00"), VehicleState, "size")
    big = ObstaclePoses(
        t_s=0.0,
        poses=[
            ObstaclePose(
                name=f"obstacle-{k:06d}",
                pos_enu_m=(0, 0, 0),
                vel_enu_mps=(0, 0, 0),
                yaw_rad=0,
                yaw_rate_radps=0,
            )
            for k in range(600)
        ],
    )
    with pytest.raises(PayloadError, match="over its 65536-byte limit") as info:
        encode(big)
    assert info.value.reason == "size"


def test_refuses_malformed_msgpack() -> None:
    refused(b"", LeaderState, "msgpack", "truncated")
    refused(b"\xc1", LeaderState, "msgpack", "malformed")
    refused(encode(LEADER) + b"\x00", LeaderState, "msgpack", "trailing")
    refused(encode(LEADER)[:-1], LeaderState, "msgpack", "truncated")
    # nesting deep enough to exhaust msgspec's recursion guard (fits the mesh limit)
    deep = b"\x81\xa4junk" + b"\x91" * 200_000 + b"\xc0"
    refused(deep, ObstacleMesh, "msgpack")


def test_refuses_non_bytes() -> None:
    for data in ("text", None, 3, [1, 2]):
        refused(data, LeaderState, "msgpack", "must be bytes")  # type: ignore[arg-type]


def test_refuses_wrong_message_type() -> None:
    msg = refused(encode(VEHICLE), LeaderState, "type")
    assert "expected a LeaderState payload, got a 'VehicleState' message" in msg
    refused(raw([1, 2, 3]), LeaderState, "type", "not a msgpack map")
    refused(raw(5), LeaderState, "type", "not a msgpack map")
    d = as_dict(LEADER)
    del d["type"]
    refused(raw(d), LeaderState, "type", "no 'type' entry")


def test_refuses_other_schema_versions() -> None:
    d = as_dict(VEHICLE)
    msg = refused(raw({**d, "schema": 1}), VehicleState, "schema")  # before `trapped`
    assert "VehicleState" in msg and "schema version 1" in msg and "reads 2" in msg
    msg = refused(raw({**d, "schema": 3}), VehicleState, "schema")
    assert "schema version 3" in msg and "reads 2" in msg
    for bad in ("2", True, 2.0, None):
        refused(raw({**d, "schema": bad}), VehicleState, "schema")
    del d["schema"]
    refused(raw(d), VehicleState, "schema", "no int 'schema'")
    nested = as_dict(TICK)
    nested["leader"]["schema"] = 1
    refused(raw(nested), ClockTick, "schema", "LeaderState has schema version 1")


def test_refuses_wrong_or_missing_fields() -> None:
    d = as_dict(VEHICLE)
    refused(raw({**d, "colour": "red"}), VehicleState, "fields", "unknown field `colour`")
    for name in VehicleState.__struct_fields__[1:]:
        if name == "trapped":
            continue  # optional (False): checked below
        partial = dict(d)
        del partial[name]
        refused(raw(partial), VehicleState, "fields", f"missing required field `{name}`")
    refused(raw({**d, "t_s": "now"}), VehicleState, "fields", r"\$\.t_s")
    refused(raw({**d, "vid": 3.0}), VehicleState, "fields", r"\$\.vid")
    refused(raw({**d, "armed": 1}), VehicleState, "fields", r"\$\.armed")
    refused(raw({**d, "trapped": 1}), VehicleState, "fields", r"\$\.trapped")
    untrapped = dict(d)
    del untrapped["trapped"]
    assert decode(raw(untrapped), VehicleState).trapped is False
    refused(raw({**d, "tick": True}), VehicleState, "fields", r"\$\.tick")
    refused(raw({**d, "mode": 7}), VehicleState, "fields", r"\$\.mode")
    nested = as_dict(TICK)
    nested["leader"]["type"] = "VehicleState"
    refused(raw(nested), ClockTick, "fields", r"\$\.leader")


def test_refuses_vectors_of_the_wrong_length() -> None:
    d = as_dict(VEHICLE)
    for field, n in [("pos_enu_m", 3), ("agent_vel_enu_mps", 3), ("q_wxyz", 4)]:
        for k in (n - 1, n + 1):
            refused(raw({**d, field: [0.5] * k}), VehicleState, "fields", f"length {n}")
    with pytest.raises(PayloadError, match="2 components, expected 3") as info:
        LeaderState(t_s=0, pos_enu_m=(1, 2), vel_enu_mps=(0, 0, 0), acc_enu_mps2=(0, 0, 0))  # type: ignore[arg-type]
    assert info.value.reason == "fields"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_refuses_non_finite_floats_anywhere(bad: float) -> None:
    d = as_dict(VEHICLE)
    for field in VehicleState.__struct_fields__:
        value = d[field]
        if isinstance(value, float):
            refused(raw({**d, field: bad}), VehicleState, "non_finite", f"VehicleState.{field}")
        elif isinstance(value, list):
            for k in range(len(value)):
                vec = list(value)
                vec[k] = bad
                refused(raw({**d, field: vec}), VehicleState, "non_finite", rf"{field}\[{k}\]")
    t = as_dict(TICK)
    t["leader"]["acc_enu_mps2"][2] = bad
    refused(raw(t), ClockTick, "non_finite", "LeaderState.acc_enu_mps2")
    p = as_dict(POSES)
    p["poses"][1]["yaw_rate_radps"] = bad
    refused(raw(p), ObstaclePoses, "non_finite", "yaw_rate_radps")
    vertices = np.array(TETRA_V)
    vertices[2, 1] = bad
    m = {**as_dict(MESH), "vertices_m": vertices.astype("<f8").tobytes()}
    refused(raw(m), ObstacleMesh, "non_finite", "vertices_m")
    with pytest.raises(PayloadError, match="finite") as info:
        msgspec.structs.replace(LEADER, t_s=bad)
    assert info.value.reason == "non_finite"


def test_refuses_quaternions_off_unit_norm() -> None:
    d = as_dict(VEHICLE)
    refused(raw({**d, "q_wxyz": [1.0, 0.0, 0.0, 0.05]}), VehicleState, "value", "norm")
    refused(raw({**d, "q_wxyz": [0.0, 0.0, 0.0, 0.0]}), VehicleState, "value", "norm")
    ok = decode(raw({**d, "q_wxyz": [1.0009, 0.0, 0.0, 0.0]}), VehicleState)
    assert ok.q_wxyz[0] == 1.0009  # within 1e-3: accepted and not altered


def test_refuses_vehicle_ids_out_of_range() -> None:
    for bad in (0, 251, -3, 2**40):
        refused(raw({**as_dict(VEHICLE), "vid": bad}), VehicleState, "value", "1..250")
    refused(raw({**as_dict(VEHICLE), "tick": -1}), VehicleState, "value", "tick")


def test_refuses_mesh_indices_and_sizes_that_do_not_fit() -> None:
    m = as_dict(MESH)
    for index in (-1, 4, 2**31 - 1):
        faces = np.array(TETRA_F, dtype="<i4")
        faces[3, 2] = index
        refused(raw({**m, "faces": faces.tobytes()}), ObstacleMesh, "value", "outside 0..3")
    refused(raw({**m, "n_vertices": 5}), ObstacleMesh, "value", "vertices_m has 96 bytes")
    refused(raw({**m, "n_faces": 3}), ObstacleMesh, "value", "faces has 48 bytes")
    refused(raw({**m, "vertices_m": m["vertices_m"][:-1]}), ObstacleMesh, "value")
    refused(raw({**m, "name": "Big Rock"}), ObstacleMesh, "value", "obstacle name")
    with pytest.raises(PayloadError, match=r"outside 0\.\.3"):
        obstacle_mesh_from_arrays("rock", TETRA_V, [[0, 1, 4]])
    with pytest.raises(PayloadError, match="integers"):
        obstacle_mesh_from_arrays("rock", TETRA_V, [[0.0, 1.0, 2.0]])
    with pytest.raises(PayloadError, match="shape"):
        obstacle_mesh_from_arrays("rock", [[0, 0], [1, 1], [2, 2]], [[0, 1, 2]])
    with pytest.raises(PayloadError, match="n_faces"):
        obstacle_mesh_from_arrays("rock", TETRA_V, np.zeros((0, 3), dtype=int))


def test_refuses_duplicate_obstacle_names_and_bad_modes() -> None:
    p = as_dict(POSES)
    p["poses"][1]["name"] = "o1"
    refused(raw(p), ObstaclePoses, "value", "names 'o1' twice")
    for mode in ("", "x" * 33, "Hold\n", "Höhe"):
        refused(raw({**as_dict(VEHICLE), "mode": mode}), VehicleState, "value", "mode")


def test_building_an_invalid_payload_fails_the_same_way() -> None:
    with pytest.raises(PayloadError, match=r"1\.\.250"):
        msgspec.structs.replace(VEHICLE, vid=0)
    with pytest.raises(PayloadError, match="schema version 3"):
        msgspec.structs.replace(LEADER, schema=3)
    with pytest.raises(PayloadError, match="bool"):
        msgspec.structs.replace(VEHICLE, armed=1)
    with pytest.raises(PayloadError, match="norm"):
        msgspec.structs.replace(VEHICLE, q_wxyz=(2.0, 0.0, 0.0, 0.0))
    with pytest.raises(TypeError):
        encode(
            ObstaclePose(
                name="a", pos_enu_m=(0, 0, 0), vel_enu_mps=(0, 0, 0), yaw_rad=0, yaw_rate_radps=0
            )
        )
    with pytest.raises(TypeError):
        decode(b"", dict)  # type: ignore[type-var]


# ---------------------------------------------------------------- fuzzing


def only_payload_errors(data: bytes, type_: type[msgspec.Struct]) -> None:
    """Decoding returns a valid message or raises PayloadError, never anything else."""
    try:
        msg = decode(data, type_)
    except PayloadError as e:
        assert e.reason in REASONS
    else:
        assert isinstance(msg, type_)


def test_random_bytes_raise_only_payload_errors() -> None:
    rng = random.Random(20240617)
    types = [type(m) for m in SAMPLES]
    for k in range(1000):
        data = rng.randbytes(rng.randrange(0, 120))
        type_ = types[k % len(types)]
        with pytest.raises(PayloadError):
            decode(data, type_)
    # random tails behind a valid header reach the typed decoder and the validators
    for k in range(1000):
        msg = SAMPLES[k % len(SAMPLES)]
        good = encode(msg)
        cut = rng.randrange(1, len(good))
        only_payload_errors(good[:cut] + rng.randbytes(rng.randrange(0, 40)), type(msg))


def test_corrupted_payloads_raise_only_payload_errors() -> None:
    rng = random.Random(7)
    for msg in SAMPLES:
        good = bytearray(encode(msg))
        for _ in range(300):
            bad = bytearray(good)
            for _ in range(rng.randrange(1, 4)):
                bad[rng.randrange(len(bad))] = rng.randrange(256)
            only_payload_errors(bytes(bad), type(msg))


def test_every_truncation_is_refused() -> None:
    for msg in SAMPLES:
        good = encode(msg)
        for cut in range(len(good)):
            with pytest.raises(PayloadError):
                decode(good[:cut], type(msg))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.sampled_from([type(m) for m in SAMPLES]))
def test_arbitrary_bytes_raise_only_payload_errors(
    data: bytes, type_: type[msgspec.Struct]
) -> None:
    only_payload_errors(data, type_)


def test_clock_tick_and_proximity_carry_agents_and_reject_bad_ones() -> None:
    from protocol.payloads import Proximity

    leader = LeaderState(
        t_s=1.0,
        pos_enu_m=(0.6, 0.1, 2.0),
        vel_enu_mps=(0.6, 0.0, 0.0),
        acc_enu_mps2=(0.0, 0.0, 0.0),
    )
    tick = ClockTick(
        tick=100,
        t_s=1.0,
        leader=leader,
        agents=((1, (0.0, 1.0, 2.0), (0.1, 0.0, 0.0)), (2, (1.0, 1.0, 2.0), (0.0, 0.0, 0.0))),
    )
    back = decode(encode(tick), ClockTick)
    assert back == tick and back.agents[1] == (2, (1.0, 1.0, 2.0), (0.0, 0.0, 0.0))
    with pytest.raises(PayloadError):
        ClockTick(tick=1, t_s=0.0, leader=leader, agents=((1, (0.0, 0.0, 0.0)),))  # no velocity
    held = ClockTick(tick=100, t_s=1.0, leader=leader, trapped=(2, 5))
    assert decode(encode(held), ClockTick).trapped == (2, 5) and tick.trapped == ()
    for bad_ids in ((0,), (251,), (1.5,), ("2",), 3):
        with pytest.raises(PayloadError, match="trapped"):
            ClockTick(tick=1, t_s=0.0, leader=leader, trapped=bad_ids)  # type: ignore[arg-type]
    px = Proximity(t_s=2.0, positions=((3, (1.0, 2.0, 3.0)),))
    assert decode(encode(px), Proximity) == px
    for bad in (
        ((1, (0.0, 0.0, float("nan"))),),
        ((1, (0.0, 0.0, 0.0)), (1, (1.0, 0.0, 0.0))),
        ((0, (0.0, 0.0, 0.0)),),
    ):
        with pytest.raises(PayloadError):
            Proximity(t_s=0.0, positions=bad)


def test_scenario_config_round_trips_and_validates() -> None:
    from protocol.payloads import ScenarioConfig

    cfg = ScenarioConfig(
        toml_text='name = "x"\n', method="apf", obstacle_names=("rock", "o1-column")
    )
    assert decode(encode(cfg), ScenarioConfig) == cfg
    with pytest.raises(PayloadError):
        ScenarioConfig(toml_text="x", method="teleport")
    with pytest.raises(PayloadError):
        ScenarioConfig(toml_text="", method="apf")
    with pytest.raises(PayloadError):
        ScenarioConfig(toml_text="x", method="apf", obstacle_names=("a", "a"))
    with pytest.raises(PayloadError):
        decode(encode(cfg), LeaderState)  # wrong type tag


PROXIMITY_GOLDEN = bytes.fromhex(
    "85a474797065a950726f78696d697479a6736368656d6102a3745f73cb400400"
    "0000000000a9706f736974696f6e7392920193cb3ff0000000000000cb400000"
    "0000000000cb4000000000000000920393cb3fe0000000000000cbbff0000000"
    "000000cb4000000000000000aa76656c6f63697469657392920193cb3fe33333"
    "33333333cb0000000000000000cb0000000000000000920393cb000000000000"
    "0000cbbfd0000000000000cb0000000000000000"
)


def test_golden_proximity_with_velocities() -> None:
    """The real-time proximity feed carries agent velocities for the safety
    filter: a map led by type and schema, then t_s, positions, velocities."""
    from protocol.payloads import Proximity

    px = Proximity(
        t_s=2.5,
        positions=((1, (1.0, 2.0, 2.0)), (3, (0.5, -1.0, 2.0))),
        velocities=((1, (0.6, 0.0, 0.0)), (3, (0.0, -0.25, 0.0))),
    )
    assert encode(px) == PROXIMITY_GOLDEN
    assert decode(PROXIMITY_GOLDEN, Proximity) == px
    raw = msgspec.msgpack.decode(PROXIMITY_GOLDEN)
    assert list(raw) == ["type", "schema", "t_s", "positions", "velocities"]
    assert raw["velocities"][1] == [3, [0.0, -0.25, 0.0]]
    # without velocities (an older station): still a valid feed
    assert decode(encode(Proximity(t_s=0.0, positions=px.positions)), Proximity).velocities == ()


def test_proximity_velocities_must_name_the_vehicles_of_the_positions() -> None:
    from protocol.payloads import Proximity

    pos = ((1, (0.0, 0.0, 2.0)), (2, (1.0, 0.0, 2.0)))
    for bad in (
        ((1, (0.0, 0.0, 0.0)),),  # one missing
        ((1, (0.0, 0.0, 0.0)), (3, (0.0, 0.0, 0.0))),  # another vehicle
        ((1, (0.0, 0.0, float("inf"))), (2, (0.0, 0.0, 0.0))),  # not finite
    ):
        with pytest.raises(PayloadError):
            Proximity(t_s=0.0, positions=pos, velocities=bad)


def test_scenario_config_carries_the_safety_switch() -> None:
    from protocol.payloads import ScenarioConfig

    on = ScenarioConfig(toml_text="x", method="proposed")
    assert on.safety is True  # default: the filter flies
    off = ScenarioConfig(toml_text="x", method="proposed", safety=False)
    assert decode(encode(off), ScenarioConfig).safety is False
    with pytest.raises(PayloadError):
        ScenarioConfig(toml_text="x", method="proposed", safety=1)  # type: ignore[arg-type]
    tampered = encode(off).replace(b"\xa6safety\xc2", b"\xa6safety\x01")
    with pytest.raises(PayloadError):
        decode(tampered, ScenarioConfig)

"""Scenario fixtures shared by both test tiers: broken variants of the shipped
paper-static.toml, each differing from a known-good file in exactly one place
(tests/unit/test_scenarios.py loads them, tests/process/test_cli_scenarios.py
runs the CLI on them)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import trimesh

from world.scenario import SCENARIO_DIR, Scenario

BASE_TOML = (SCENARIO_DIR / "paper-static.toml").read_text(encoding="utf-8")


def mutate(old: str, new: str) -> str:
    """paper-static.toml with the one occurrence of `old` replaced by `new`."""
    assert BASE_TOML.count(old) == 1, f"fixture text not unique in paper-static.toml: {old!r}"
    return BASE_TOML.replace(old, new)


def _obstacle_mesh(obstacle_index: int, mesh_name: str) -> str:
    builtin = ["rock.stl", "arch.obj", "ridge.ply", "tower.glb"][obstacle_index]
    return mutate(f'mesh = "{builtin}"', f'mesh = "{mesh_name}"')


def _watertight(scn: Scenario) -> list[bool]:
    return [
        trimesh.Trimesh(o.vertices_m, o.faces, process=False).is_watertight for o in scn.obstacles
    ]



# --------------------------------------------------------------------------- broken files


MeshWriter = Callable[[Path], None]


def _write_garbage(path: Path) -> None:
    path.write_bytes(bytes((i * 37 + 11) % 256 for i in range(2000)))


def _write_truncated_binary_stl(path: Path) -> None:
    # An 80-byte header and a triangle count of 1000, then only 60 bytes of data.
    path.write_bytes(b"\x00" * 80 + (1000).to_bytes(4, "little") + b"\x7f" * 60)


def _write_empty(path: Path) -> None:
    path.write_text("", encoding="utf-8")


def _write_open_box(path: Path) -> None:
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    holed = trimesh.Trimesh(box.vertices, box.faces[:-1], process=False)
    assert not holed.is_watertight
    holed.export(path)


def _write_text(text: str) -> MeshWriter:
    return lambda path: path.write_text(text, encoding="utf-8")


@dataclass(frozen=True)
class Broken:
    id: str
    toml: str
    field: str
    """Exact `ScenarioError.field`; "" for errors without one (then `needles` locate it)."""
    needles: tuple[str, ...] = ()
    """Further substrings the message must contain."""
    mesh: tuple[str, MeshWriter] | None = None
    """A file written next to the scenario; it is the file the message names."""
    names_mesh_file: str | None = None
    """The message names this file (beside the scenario) instead of the scenario file."""


V1 = "initial_enu_m = [1.0, 1.0, 0.0]"  # vehicles[1]
F1 = "offsets_enu_m = [[0.0, 1.5, 0.0], [0.0, 0.5, 0.0], [0.0, -0.5, 0.0], [0.0, -1.5, 0.0]]"  # formation[1]
ADJ_ROW3 = "  [0.0, 0.0, 1.0, 0.0],\n]"  # topology.adjacency[3], the last row
ADJ_ROW0 = "adjacency = [\n  [0.0, 1.0, 0.0, 0.0],"

BROKEN = [
    Broken("toml-syntax", mutate("duration_s = 100.0", "duration_s = = 100.0"), "", ("line 8",)),
    Broken(
        "string-for-number-in-vector",
        mutate(V1, 'initial_enu_m = [1.0, "one", 0.0]'),
        "vehicles[1].initial_enu_m[1]",
        ("str",),
    ),
    Broken(
        "string-for-duration",
        mutate("duration_s = 100.0", 'duration_s = "long"'),
        "duration_s",
        ("str",),
    ),
    Broken(
        "two-element-position",
        mutate(V1, "initial_enu_m = [1.0, 1.0]"),
        "vehicles[1].initial_enu_m",
        ("3",),
    ),
    Broken(
        "nan-position",
        mutate(V1, "initial_enu_m = [1.0, nan, 0.0]"),
        "vehicles[1].initial_enu_m",
        ("finite",),
    ),
    Broken(
        "inf-zone",
        mutate("obstacle_zone_m = [0.25, 1.4]", "obstacle_zone_m = [0.25, inf]"),
        "gains.obstacle_zone_m",
        ("finite",),
    ),
    Broken(
        "minus-inf-leader-velocity",
        mutate("velocity_enu_mps = [0.6, 0.0, 0.0]", "velocity_enu_mps = [-inf, 0.0, 0.0]"),
        "leader",
        ("finite",),
    ),
    Broken(
        "nan-leader-start",
        mutate("start_enu_m = [0.0, 0.0, 2.0]", "start_enu_m = [0.0, nan, 2.0]"),
        "leader",
        ("finite",),
    ),
    Broken(
        "nan-offset",
        mutate(F1, F1.replace("[0.0, -0.5, 0.0]", "[0.0, nan, 0.0]")),
        "formation[1].offsets_enu_m[2]",
        ("finite",),
    ),
    Broken(
        "nan-leader-weight",
        mutate("leader_weights = [0.0, 1.0, 1.0, 0.0]", "leader_weights = [0.0, nan, 1.0, 0.0]"),
        "topology",
        ("finite",),
    ),
    Broken(
        "nan-tracking-start",
        mutate("duration_s = 100.0", "duration_s = 100.0\ntracking_start_s = nan"),
        "tracking_start_s",
        ("finite",),
    ),
    Broken(
        "nan-mesh-offset",
        mutate(
            "scale = [2.2, 1.5, 5.0]", "scale = [2.2, 1.5, 5.0]\nmesh_offset_m = [nan, 0.0, 0.0]"
        ),
        "obstacles[2]",
        ("finite",),
    ),
    Broken("nan-duration", mutate("duration_s = 100.0", "duration_s = nan"), "duration_s"),
    Broken("negative-duration", mutate("duration_s = 100.0", "duration_s = -5.0"), "duration_s"),
    Broken("zero-duration", mutate("duration_s = 100.0", "duration_s = 0.0"), "duration_s"),
    Broken(
        "vehicle-below-ground",
        mutate(V1, "initial_enu_m = [1.0, 1.0, -0.5]"),
        "vehicles[1].initial_enu_m",
    ),
    Broken(
        "three-offsets-for-four-vehicles",
        mutate(F1, F1.replace(", [0.0, -1.5, 0.0]]", "]")),
        "formation[1].offsets_enu_m",
        ("4", "3"),
    ),
    Broken(
        "phases-not-increasing",
        mutate("start_s = 50.0", "start_s = 0.0"),
        "formation",
        ("increasing",),
    ),
    Broken(
        "unknown-top-level-key",
        mutate("duration_s = 100.0", "duration_s = 100.0\nspeed_factor = 3.0"),
        "",
        ("`speed_factor`", "unknown"),
    ),
    Broken(
        "unknown-key-in-table",
        mutate("omega_radps = 0.1", "omega_radps = 0.1\nfrequency_hz = 2.0"),
        "disturbance",
        ("`frequency_hz`", "unknown"),
    ),
    Broken(
        "unknown-key-in-gains",
        mutate("beta = 3.0", "beta = 3.0\ngamma = 1.0"),
        "gains",
        ("`gamma`",),
    ),
    Broken(
        "unknown-key-in-obstacle",
        mutate('mesh = "arch.obj"', 'mesh = "arch.obj"\ncolour = "red"'),
        "obstacles[1]",
        ("`colour`",),
    ),
    Broken(
        "zone-r-equals-R",
        mutate("obstacle_zone_m = [0.25, 1.4]", "obstacle_zone_m = [1.4, 1.4]"),
        "gains.obstacle_zone_m",
    ),
    Broken(
        "zone-r-above-R",
        mutate("vehicle_zone_m = [0.55, 0.95]", "vehicle_zone_m = [0.95, 0.55]"),
        "gains.vehicle_zone_m",
    ),
    Broken(
        "unknown-profile",
        mutate('profile = "paper_bump"', 'profile = "gaussian"'),
        "gains.profile",
        ("paper_bump",),
    ),
    Broken(
        "negative-gain",
        mutate("beta = 3.0", "beta = -3.0"),
        "gains.beta",
    ),
    Broken(
        "leader-does-not-reach-vehicle-4",
        mutate(ADJ_ROW3, "  [0.0, 0.0, 0.0, 0.0],\n]"),
        "topology",
        ("leader",),
    ),
    Broken(
        "non-square-adjacency",
        mutate(ADJ_ROW3, "  [0.0, 0.0, 1.0],\n]"),
        "topology",
        ("4x4",),
    ),
    Broken(
        "self-loop",
        mutate(ADJ_ROW0, "adjacency = [\n  [1.0, 1.0, 0.0, 0.0],"),
        "topology",
        ("adjacency[0][0]",),
    ),
    Broken(
        "wrong-leader-weight-count",
        mutate("leader_weights = [0.0, 1.0, 1.0, 0.0]", "leader_weights = [0.0, 1.0, 1.0]"),
        "topology.leader_weights",
    ),
    Broken(
        "missing-mesh",
        _obstacle_mesh(0, "nope.stl"),
        "obstacles[0].mesh",
        ("not found",),
        names_mesh_file="nope.stl",
    ),
    Broken(
        "garbage-stl",
        _obstacle_mesh(0, "garbage.stl"),
        "obstacles[0].mesh",
        mesh=("garbage.stl", _write_garbage),
        names_mesh_file="garbage.stl",
    ),
    Broken(
        "truncated-binary-stl",
        _obstacle_mesh(1, "cut.stl"),
        "obstacles[1].mesh",
        mesh=("cut.stl", _write_truncated_binary_stl),
        names_mesh_file="cut.stl",
    ),
    Broken(
        "empty-obj",
        _obstacle_mesh(1, "empty.obj"),
        "obstacles[1].mesh",
        ("no triangles",),
        mesh=("empty.obj", _write_empty),
        names_mesh_file="empty.obj",
    ),
    Broken(
        "obj-with-nan-vertex",
        _obstacle_mesh(1, "nan.obj"),
        "obstacles[1].mesh",
        mesh=(
            "nan.obj",
            _write_text(
                "v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
            ),
        ),
        names_mesh_file="nan.obj",
    ),
    Broken(
        "non-watertight-mesh",
        _obstacle_mesh(3, "open_box.stl"),
        "obstacles[3].mesh",
        ("watertight",),
        mesh=("open_box.stl", _write_open_box),
        names_mesh_file="open_box.stl",
    ),
    Broken(
        "unsupported-mesh-suffix",
        _obstacle_mesh(0, "rock.xyz"),
        "obstacles[0].mesh",
        ("unsupported", ".stl"),
        mesh=("rock.xyz", _write_text("0 0 0\n1 0 0\n0 1 0\n")),
        names_mesh_file="rock.xyz",
    ),
    Broken(
        "zero-scale",
        mutate("scale = [2.2, 1.5, 5.0]", "scale = [2.2, 0.0, 5.0]"),
        "obstacles[2].scale",
        ("> 0",),
    ),
    Broken(
        "duplicate-obstacle-name",
        mutate('name = "arch"', 'name = "rock"'),
        "obstacles",
        ("unique",),
    ),
    Broken(
        "unknown-position-gain",
        mutate("[disturbance]", "[position_gains]\nk9_per_s = 1.0\n\n[disturbance]"),
        "position_gains.k9_per_s",
        ("unknown", "k1_per_s"),
    ),
    Broken(
        "position-gain-not-a-number",
        mutate("[disturbance]", '[position_gains]\nk1_per_s = "fast"\n\n[disturbance]'),
        "position_gains.k1_per_s",
    ),
    Broken(
        "position-gain-bool-not-bool",
        mutate("[disturbance]", "[position_gains]\nadaptive = 1\n\n[disturbance]"),
        "position_gains.adaptive",
        ("true or false",),
    ),
    Broken(
        "integrator-not-a-string",
        mutate("[disturbance]", "[rates]\nintegrator = 5\n\n[disturbance]"),
        "rates.integrator",
    ),
    Broken(
        "physics-rate-not-multiple-of-control-rate",
        mutate("[disturbance]", "[rates]\nphysics_hz = 450.0\ncontrol_hz = 100.0\n\n[disturbance]"),
        "rates",
        ("multiple",),
    ),
    Broken(
        "unknown-integrator",
        mutate("[disturbance]", '[rates]\nintegrator = "euler"\n\n[disturbance]'),
        "rates.integrator",
    ),
]


def _write_broken(case: Broken, folder: Path) -> Path:
    path = folder / f"{case.id}.toml"
    path.write_text(case.toml, encoding="utf-8")
    if case.mesh is not None:
        name, writer = case.mesh
        writer(folder / name)
    return path



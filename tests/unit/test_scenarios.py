"""Scenario files: built-ins by name or path, one clear error per broken file.

Requirement: a scenario is a built-in name or a path; a broken scenario file or
mesh gets one message naming the file and the field (exit code 2 from the CLI),
never a traceback and never a NaN reaching the controller.

Broken variants are made by string replacement on the shipped paper-static.toml,
so each case differs from a known-good file in exactly one place.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scenario_cases import (
    ADJ_ROW0,
    ADJ_ROW3,
    BASE_TOML,
    BROKEN,
    Broken,
    _obstacle_mesh,
    _watertight,
    _write_broken,
    mutate,
)

from world.scenario import (
    MESH_DIR,
    SCENARIO_DIR,
    ScenarioError,
    builtin_scenarios,
    load_scenario,
)

ROOT = Path(__file__).resolve().parents[2]
# --------------------------------------------------------------------------- built-ins


@pytest.mark.parametrize(
    ("name", "n_obstacles"), [("paper-static", 4), ("paper-dynamic", 3)], ids=str
)
def test_builtin_loads_by_name_and_by_path(
    name: str, n_obstacles: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert name in builtin_scenarios()
    by_name = load_scenario(name)
    by_abs_path = load_scenario(str(SCENARIO_DIR / f"{name}.toml"))
    monkeypatch.chdir(ROOT)
    by_rel_path = load_scenario(f"world/scenarios/{name}.toml")

    for scn in (by_name, by_abs_path, by_rel_path):
        assert scn.name == name
        assert scn.source.resolve() == (SCENARIO_DIR / f"{name}.toml").resolve()
        assert scn.n_vehicles == 4
        assert scn.topology.size == 4
        assert len(scn.obstacles) == n_obstacles
        assert scn.schedule.switch_times_s() == [50.0]
        assert scn.schedule.offsets_at(49.99) != scn.schedule.offsets_at(50.0)
        assert all(len(offs) == 4 for offs in (scn.schedule.offsets_at(0.0),))
        assert scn.duration_s == pytest.approx(100.0)
        assert all(_watertight(scn)), [o.name for o in scn.obstacles]
        for o in scn.obstacles:
            assert np.isfinite(o.vertices_m).all()
            assert o.bounding_radius_m > 0.0
    # The three ways of naming the file give the same obstacles.
    assert [o.name for o in by_name.obstacles] == [o.name for o in by_abs_path.obstacles]
    assert [o.name for o in by_name.obstacles] == [o.name for o in by_rel_path.obstacles]
    np.testing.assert_array_equal(
        by_name.obstacles[0].vertices_m, by_rel_path.obstacles[0].vertices_m
    )


def test_nonexistent_builtin_name_is_a_scenario_error() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-nope")
    msg = str(info.value)
    assert msg.startswith("paper-nope: ")
    assert "paper-static" in msg and "paper-dynamic" in msg  # the message lists the built-ins
    assert "\n" not in msg


def test_missing_scenario_file_is_a_scenario_error(tmp_path: Path) -> None:
    path = tmp_path / "absent.toml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    assert str(info.value).startswith(f"{path}: ")
    assert "not found" in str(info.value)


@pytest.mark.parametrize("case", BROKEN, ids=[c.id for c in BROKEN])
def test_broken_scenario_names_file_and_field(case: Broken, tmp_path: Path) -> None:
    path = _write_broken(case, tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    err = info.value
    msg = str(err)
    named = tmp_path / case.names_mesh_file if case.names_mesh_file else path
    assert msg.startswith(f"{named}: "), msg
    assert err.path == str(named)
    assert err.field == case.field, msg
    if case.field:
        assert f"field '{case.field}': " in msg
    for needle in case.needles:
        assert needle in msg, (needle, msg)
    assert "\n" not in msg, "one line per error"
    assert "Traceback" not in msg
    # A message is more than the location: something after "file: field 'x': ".
    assert len(msg.rpartition("': ")[2] if case.field else msg.partition(": ")[2]) > 5


def test_unreached_follower_is_named_vehicle_4(tmp_path: Path) -> None:
    # Vehicle 4 (index 3) hears nobody; vehicles 1-3 stay reached through 2 and 3.
    path = tmp_path / "island.toml"
    path.write_text(mutate(ADJ_ROW3, "  [0.0, 0.0, 0.0, 0.0],\n]"), encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    msg = str(info.value)
    reached = re.search(r"does not reach vehicle\(s\) ([\d, ]+)", msg)
    assert reached is not None, msg
    assert reached.group(1).strip() == "4"


def test_vehicle_1_unreached_is_named_vehicle_1(tmp_path: Path) -> None:
    # Vehicle 1 (index 0) hears nobody; ids in messages are 1-based.
    path = tmp_path / "island1.toml"
    path.write_text(mutate(ADJ_ROW0, "adjacency = [\n  [0.0, 0.0, 0.0, 0.0],"), encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    reached = re.search(r"does not reach vehicle\(s\) ([\d, ]+)", str(info.value))
    assert reached is not None and reached.group(1).strip() == "1"


def test_unchanged_base_text_loads(tmp_path: Path) -> None:
    """Control: the copied text itself is fine, so each broken case fails for its edit."""
    path = tmp_path / "copy.toml"
    path.write_text(BASE_TOML, encoding="utf-8")
    scn = load_scenario(str(path))
    assert scn.n_vehicles == 4 and len(scn.obstacles) == 4


def test_override_sections_accept_their_own_types(tmp_path: Path) -> None:
    """A bool gain (`adaptive`), an int for a float and a string integrator all load."""
    overrides = (
        "[position_gains]\nadaptive = false\nk1_per_s = 3\n\n"
        "[attitude_gains]\nadaptive = false\n\n"
        '[rates]\nintegrator = "rk4"\nphysics_hz = 1000\n\n'
        "[disturbance]"
    )
    path = tmp_path / "overrides.toml"
    path.write_text(mutate("[disturbance]", overrides), encoding="utf-8")
    v = load_scenario(str(path)).vehicle
    assert v.position.adaptive is False and v.attitude.adaptive is False
    assert v.position.k1_per_s == 3.0 and isinstance(v.position.k1_per_s, float)
    assert v.rates.integrator == "rk4"
    assert v.rates.substeps == 10


# --------------------------------------------------------------------------- user folder


def test_user_scenario_resolves_mesh_relative_to_its_own_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "user"
    (folder / "meshes").mkdir(parents=True)
    shutil.copyfile(MESH_DIR / "rock.stl", folder / "meshes" / "my.stl")
    assert not (MESH_DIR / "meshes" / "my.stl").exists()
    (folder / "mine.toml").write_text(_obstacle_mesh(0, "meshes/my.stl"), encoding="utf-8")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the working directory must not matter

    scn = load_scenario(str(folder / "mine.toml"))
    scn_rel = load_scenario("../user/mine.toml")
    builtin = load_scenario("paper-static")
    for s in (scn, scn_rel):
        assert [o.name for o in s.obstacles] == ["rock", "arch", "fence", "tower"]
        # Same file content and scale as the shipped rock: the same obstacle.
        np.testing.assert_allclose(s.obstacles[0].vertices_m, builtin.obstacles[0].vertices_m)

    # Without the user's file the error names where it was looked for, beside the scenario.
    (folder / "meshes" / "my.stl").unlink()
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(folder / "mine.toml"))
    assert str(info.value).startswith(f"{folder / 'meshes' / 'my.stl'}: field 'obstacles[0].mesh'")


def test_mesh_beside_scenario_shadows_builtin_mesh(tmp_path: Path) -> None:
    """`rock.stl` next to the scenario wins over the shipped world/meshes/rock.stl."""
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(tmp_path / "rock.stl")
    path = tmp_path / "shadow.toml"
    path.write_text(BASE_TOML, encoding="utf-8")
    rock = load_scenario(str(path)).obstacles[0]
    assert len(rock.vertices_m) == 8  # the unit box, not the shipped 642-vertex rock
    scale = np.array([2.0, 0.57, 2.6])
    np.testing.assert_allclose(np.abs(rock.vertices_m), np.broadcast_to(scale / 2, (8, 3)))



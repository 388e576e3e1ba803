"""The tree's architecture, checked statically (no process, no import of the code):

- every folder is one layer and imports point only down (protocol at the
  bottom, the command line at the top), function-level imports included;
- the pure folders import no socket, zenoh, threading, select, subprocess,
  asyncio or viser, and read no clock (no `time` or `datetime` import);
- everything the mypyc build (setup.py) compiles is pure;
- no source file is over 500 lines.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAYERS = (
    "protocol",
    "vehicle_sim.core",
    "vehicle_sim.formation",
    "world",
    "vehicle_sim.autopilot",
    "vehicle_sim.tick_info",
    "vehicle_sim.onboard",
    "vehicle_sim.node",
    "results",
    "gcs",
    "swarm_sitl",
)
"""Bottom to top: a module may import its own layer and the layers below."""
PURE = (
    "vehicle_sim/core",
    "vehicle_sim/formation",
    "vehicle_sim/autopilot",
    "vehicle_sim/onboard.py",
    "vehicle_sim/tick_info.py",
    "world",
    "results",
    "protocol/keys.py",
    "protocol/payloads.py",
    "protocol/payload_checks.py",
    "protocol/mavlink.py",
    "protocol/mavlink_ext.py",
    "protocol/mavlink_dialect.py",
    "protocol/mavlink_params.py",
    "protocol/px4_modes.py",
    "protocol/named_values.py",
    "protocol/faults.py",
    "protocol/fuzz.py",
    "protocol/frames.py",
    "protocol/impair.py",
)
IMPURE = {"socket", "zenoh", "threading", "select", "subprocess", "asyncio", "viser", "time", "datetime"}
MAX_LINES = 500
MAX_FUNCTION_LINES = 80
LONG_FUNCTIONS_ALLOWED = {
    "vehicle_sim/core/control.py:attitude_control",
    "world/paths.py:_search",
}
"""Functions over MAX_FUNCTION_LINES: attitude_control is one straight run of the
paper's backstepping equations in the compiled core (split, it reads worse and
mypyc inlines nothing across calls); _search is the path planner's one loop.
The set may only shrink."""
OURS = {"protocol", "vehicle_sim", "world", "results", "gcs", "swarm_sitl"}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for top in sorted(OURS):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            out.append((".".join(parts), path))
    return out


def _layer(module: str) -> int | None:
    best = None
    for i, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            best = i
    if best is None and module == "vehicle_sim":
        return LAYERS.index("vehicle_sim.core")  # the package's __init__: flight_core_build
    return best


def _imports(path: Path, module: str) -> list[tuple[str, int]]:
    """(imported module, line) for every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            out.append((base, node.lineno))
            # `from vehicle_sim import node` imports the submodule vehicle_sim.node
            out += [(f"{base}.{a.name}", node.lineno) for a in node.names if a.name != "*"]
    return out


def _imported_layer(name: str) -> int | None:
    if name.split(".")[0] not in OURS:
        return None
    return _layer(name)


def test_every_module_is_in_a_layer() -> None:
    missing = [m for m, _ in _modules() if _layer(m) is None]
    assert not missing, f"modules outside every layer of LAYERS: {missing}"


def test_imports_point_only_down() -> None:
    upward = []
    for module, path in _modules():
        mine = _layer(module)
        assert mine is not None
        for name, line in _imports(path, module):
            theirs = _imported_layer(name)
            if theirs is not None and theirs > mine:
                upward.append(f"{path.relative_to(ROOT)}:{line} ({LAYERS[mine]}) imports {name}")
    assert not upward, "imports that point up:\n" + "\n".join(upward)


def _pure_files() -> list[Path]:
    files = []
    for entry in PURE:
        p = ROOT / entry
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    return files


@pytest.mark.parametrize("path", _pure_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_pure_folders_do_no_io_and_read_no_clock(path: Path) -> None:
    module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    bad = sorted(
        {f"{name} (line {line})" for name, line in _imports(path, module) if name.split(".")[0] in IMPURE}
    )
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def _compiled_entries() -> list[str]:
    """setup.py's CORE_DIR and TICK_MODULES, read from its text."""
    text = (ROOT / "setup.py").read_text()
    core = re.findall(r'^CORE_DIR = "([^"]+)"', text, flags=re.M)
    block = re.search(r"^TICK_MODULES = \(([^)]*)\)", text, flags=re.M)
    assert core == ["vehicle_sim/core"] and block is not None, "setup.py's compiled set moved"
    return [*core, *re.findall(r'"([^"]+)"', block.group(1))]


def test_everything_the_build_compiles_is_pure() -> None:
    entries = _compiled_entries()
    assert len(entries) > 1
    for entry in entries:
        assert (ROOT / entry).exists(), entry
        assert any(entry == p or entry.startswith(p + "/") for p in PURE), (
            f"{entry} is compiled (setup.py) but not in PURE"
        )


def test_no_source_file_is_over_500_lines() -> None:
    long = [
        f"{p.relative_to(ROOT)}: {n}"
        for _, p in _modules()
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    ]
    assert not long, f"files over {MAX_LINES} lines: {long}"


def test_no_function_is_over_80_lines() -> None:
    long = []
    for _, path in _modules():
        rel = str(path.relative_to(ROOT))
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > MAX_FUNCTION_LINES and f"{rel}:{node.name}" not in LONG_FUNCTIONS_ALLOWED:
                    long.append(f"{rel}:{node.name} ({n} lines)")
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"

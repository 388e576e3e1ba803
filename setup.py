"""Build hook: the per-tick arithmetic of a vehicle compiled with mypyc.

The flight core (`vehicle_sim/core`: the attitude loop, rotor mixer and
rigid-body step that run five times per control tick, the safety filter's
barriers) and the rest of one vehicle's control tick (`vehicle_sim/onboard.py`,
the formation law and trap monitor in `vehicle_sim/formation`, the obstacle
sensing in `world/contacts.py`, `world/nearest.py` and `world/triangles.py`)
are plain typed Python; a regular install
(`pip install .`) also compiles them to C extension modules with mypyc, which
runs the flight core about 2.5 times faster and gives the same floats bit for
bit (tests/process/test_compiled_core.py). Everything else stays interpreted.

The compiled modules are an optimisation, never a requirement:

- an editable install (`pip install -e .`) leaves them pure Python, so that
  an edited source file is what runs;
- `SWARM_SITL_PURE=1` in the environment skips them;
- with no C compiler, or if mypyc fails, the install goes on in pure Python
  and says so.

`swarm-sitl bench` prints which of the two it measured
(`vehicle_sim.flight_core_build`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from setuptools import setup
from setuptools.command.build_ext import build_ext

CORE_DIR = "vehicle_sim/core"
"""The flight core: every module of it is compiled."""
TICK_MODULES = (
    "vehicle_sim/formation/law.py",
    "vehicle_sim/formation/trap.py",
    "vehicle_sim/onboard.py",
    "vehicle_sim/tick_info.py",
    "world/contacts.py",
    "world/nearest.py",
    "world/triangles.py",
)
"""The rest of a control tick's own code (tests/unit/test_layering.py checks that
everything compiled is pure)."""
COMPILED = sorted(
    [str(p.as_posix()) for p in Path(CORE_DIR).glob("*.py") if p.name != "__init__.py"]
    + list(TICK_MODULES)
)
MYPY_FLAGS = ["--follow-imports=silent", "--ignore-missing-imports"]
"""The build environment has no numpy, trimesh or msgspec: the modules that the
compiled ones import are read for their types only, and their errors are not ours
to fix here (`mypy .` checks the tree)."""


def _say(text: str) -> None:
    print(f"swarm-sitl build: {text}", file=sys.stderr, flush=True)


def _extensions() -> list[Any]:
    if os.environ.get("SWARM_SITL_PURE"):
        _say("SWARM_SITL_PURE is set: the flight core stays pure Python")
        return []
    try:
        from mypyc.build import mypycify

        return list(mypycify([*MYPY_FLAGS, *COMPILED], opt_level="3"))
    except (Exception, SystemExit) as exc:  # mypy missing or a type error (mypyc exits)
        _say(f"mypyc unavailable ({exc}); the flight core stays pure Python")
        return []


class OptionalBuildExt(build_ext):
    """Compile if possible; otherwise install nothing compiled, and say why."""

    def run(self) -> None:
        if getattr(self, "editable_mode", False) or self.inplace:
            _say("editable install: the flight core stays pure Python (what you edit runs)")
            self.extensions = []
            return
        try:
            super().run()
        except Exception as exc:  # no compiler, or it failed
            _say(f"compiling failed ({exc}); the flight core stays pure Python")
            for path in self.get_outputs():
                if os.path.exists(path):
                    os.remove(path)  # never a partial set of compiled modules
            self.extensions = []


setup(ext_modules=_extensions(), cmdclass={"build_ext": OptionalBuildExt})

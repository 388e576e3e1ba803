"""Build hook: the flight core's 500 Hz arithmetic compiled with mypyc.

`vehicle_sim.core.rotation`, `vehicle_sim.core.dynamics` and `vehicle_sim.core.control` (the
attitude loop, rotor mixer and rigid-body step that run five times per control
tick) are plain typed Python; a regular install (`pip install .`) also compiles
them to C extension modules with mypyc, which runs them about 2.5 times faster
and gives the same floats bit for bit (tests/test_compiled_core.py). Everything
else in the project stays interpreted.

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
"""The one folder compiled: the flight core (tests/unit/test_layering.py checks it
stays pure)."""
COMPILED = sorted(
    str(p.as_posix()) for p in Path(CORE_DIR).glob("*.py") if p.name != "__init__.py"
)


def _say(text: str) -> None:
    print(f"swarm-sitl build: {text}", file=sys.stderr, flush=True)


def _extensions() -> list[Any]:
    if os.environ.get("SWARM_SITL_PURE"):
        _say("SWARM_SITL_PURE is set: the flight core stays pure Python")
        return []
    try:
        from mypyc.build import mypycify

        return list(mypycify(COMPILED, opt_level="3"))
    except Exception as exc:  # mypy missing or a type error: pure Python still works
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

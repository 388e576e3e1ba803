"""The simulated quadrotor: flight core (dynamics, control, formation law) and
the vehicle process around it."""

from __future__ import annotations

import importlib.machinery


def flight_core_build() -> str:
    """ "compiled" if the flight core's math (rotation, dynamics, control) runs as
    mypyc-compiled extension modules (a regular install, setup.py), else "pure
    Python"."""
    from vehicle_sim.core import control, dynamics, rotation

    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    built = [str(mod.__file__).endswith(suffixes) for mod in (rotation, dynamics, control)]
    return "compiled" if all(built) else "pure Python"

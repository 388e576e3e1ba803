"""The names of a run's two choices, in one place: the formation law and the clock.

Every command line (`swarm-sitl run/gcs/launch/vehicle/sweep`), the scenario
configuration a ground station sends (protocol/payloads.py) and the onboard
stack (vehicle_sim/onboard.py) take these spellings and no others. Both are
`StrEnum`s: a member is its string, so files, payloads and logs keep the
plain words.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Final


class Method(StrEnum):
    """The obstacle-avoidance law."""

    PROPOSED = "proposed"
    """The paper's: consensus toward the leader, bounded repulsion from the
    nearest surface point of each obstacle and from neighbours."""
    APF = "apf"
    """The artificial-potential-field baseline the paper compares it with."""


class Clock(StrEnum):
    """How simulated time advances."""

    REALTIME = "realtime"
    """The wall clock (times a speed factor)."""
    LOCKSTEP = "lockstep"
    """The ground station ticks every vehicle: deterministic, as fast as the
    processes go."""


METHODS: Final = tuple(m.value for m in Method)
CLOCKS: Final = tuple(c.value for c in Clock)
DEFAULT_METHOD: Final = Method.PROPOSED
DEFAULT_CLOCK: Final = Clock.REALTIME

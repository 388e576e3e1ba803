"""The names of a run's two choices, in one place: the formation law and the clock.

Every command line (`swarm-sitl run/gcs/launch/vehicle/sweep`), the scenario
configuration a ground station sends (protocol/payloads.py) and the onboard
stack (vehicle_sim/onboard.py) take these spellings and no others.
"""

from __future__ import annotations

from typing import Final

METHODS: Final = ("proposed", "apf")
"""proposed: the paper's consensus + bounded repulsion law; apf: the artificial
potential field baseline it is compared with."""

DEFAULT_METHOD: Final = "proposed"

CLOCKS: Final = ("realtime", "lockstep")
"""realtime: the wall clock (times a speed factor); lockstep: the ground station
ticks every vehicle, deterministic, as fast as the processes go."""

DEFAULT_CLOCK: Final = "realtime"

"""Our own MAVLink named values: the names and bit layouts of the
NAMED_VALUE_INT / NAMED_VALUE_FLOAT / DEBUG_VECT messages a vehicle sends
beside its standard telemetry, defined once for the vehicle that packs them
and the ground station that reads them. Pure, and free of pymavlink (the pure
core imports it)."""

from __future__ import annotations

import enum
from typing import Final


class FormAvd(enum.IntFlag):
    """The formation flags a vehicle sends beside each recorded sample, as the
    NAMED_VALUE_INT `FORM_AVD_NAME` (merged over the ticks since the previous
    sample; sent only when one is set, so a sample without it has none)."""

    AVOIDING = 1
    """The obstacle repulsion acted."""
    NEAR_VEHICLE = 2
    """Within the prohibited radius r_u of another vehicle."""
    NEAR_OBSTACLE = 4
    """Within the prohibited radius r_o of an obstacle surface."""
    SAFETY_FILTER = 8
    """The safety filter changed the formation law's command."""
    TRAPPED = 16
    """In a concave trap: held away from its slot, flying the way out."""
    INFEASIBLE = 32
    """No command met every safety constraint: braked."""


FORM_AVD_NAME: Final = "FORM_AVD"
DHAT_NAME: Final = "DHAT"
"""DEBUG_VECT: the translational disturbance estimate, m/s^2, ENU."""
REPORT_NAMES: Final = ("LDR_P50", "LDR_P99", "LAG_MAX", "CPU_PCT")
"""NAMED_VALUE_FLOAT, once a second in real time: leader-to-vehicle zenoh
latency p50 and p99 [ms], worst clock lag [ms], the process's CPU share [%]."""

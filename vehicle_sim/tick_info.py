"""What one vehicle tick reports besides its new state: the flags of the formation
law, the safety filter and the trap monitor, as the logs, the metrics and the
FORM_AVD message carry them (pure; compiled with the tick)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from protocol.named_values import FormAvd
from vehicle_sim.core.rotation import Vec3


class TickInfo(NamedTuple):
    """Diagnostics of one tick, for logs and metrics."""

    accel_cmd_enu_mps2: Vec3
    avoiding: bool
    prohibited_vehicle: bool
    prohibited_obstacle: bool
    safety_active: bool = False
    """The safety filter changed the law's command."""
    infeasible: bool = False
    """No command met every safety constraint: braked."""
    trapped: bool = False
    """In a concave trap (flying the escape path)."""
    trap_reason: str = ""


def form_avd(info: TickInfo) -> int:
    """The FORM_AVD bits (protocol.named_values) of one tick's flags."""
    return (
        (FormAvd.AVOIDING if info.avoiding else 0)
        | (FormAvd.NEAR_VEHICLE if info.prohibited_vehicle else 0)
        | (FormAvd.NEAR_OBSTACLE if info.prohibited_obstacle else 0)
        | (FormAvd.SAFETY_FILTER if info.safety_active else 0)
        | (FormAvd.TRAPPED if info.trapped else 0)
        | (FormAvd.INFEASIBLE if info.infeasible else 0)
    )


def merged_infos(ticks: Sequence[Sequence[TickInfo]]) -> list[TickInfo]:
    """Per vehicle, the infos of several ticks (oldest first) as one: the last
    command, each flag set if it was set in any tick, the last trap reason given."""
    last = ticks[-1]
    out: list[TickInfo] = []
    for i in range(len(last)):
        avoiding = near_vehicle = near_obstacle = active = infeasible = trapped = False
        reason = ""
        for tick in ticks:
            info = tick[i]
            avoiding = avoiding or info.avoiding
            near_vehicle = near_vehicle or info.prohibited_vehicle
            near_obstacle = near_obstacle or info.prohibited_obstacle
            active = active or info.safety_active
            infeasible = infeasible or info.infeasible
            trapped = trapped or info.trapped
            if info.trap_reason:
                reason = info.trap_reason
        out.append(
            TickInfo(
                last[i].accel_cmd_enu_mps2,
                avoiding,
                near_vehicle,
                near_obstacle,
                active,
                infeasible,
                trapped,
                reason,
            )
        )
    return out

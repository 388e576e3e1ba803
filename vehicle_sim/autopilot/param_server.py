"""The MAVLink parameter protocol of one vehicle (mavlink.io devguide), over
the parameter table of vehicle_sim.autopilot.parameters.

PARAM_REQUEST_LIST: every parameter, with count and index. PARAM_REQUEST_READ:
by index, or by name when the index is -1; unknown ones get no answer (the
sender times out, as the devguide says). PARAM_SET: the value is checked
against the parameter's range (and the cross-checks of `parameters.set_value`);
the PARAM_VALUE echo carries the value now in force, i.e. the current one on a
refusal. Values are REAL32 with their exact bytes on the wire.

The values in force are the scenario's (or the defaults) with this vehicle's
sets on top; `version` changes whenever they may have changed, so the process
rebuilds what depends on them only then. Pure: messages in, messages out.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from protocol.mavlink import (
    mavlink2,
    param_decode,
    param_id_str,
    param_value_bytes,
    param_value_message,
)
from vehicle_sim.autopilot import parameters
from vehicle_sim.autopilot.modes import AutopilotParams
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.formation.law import FormationGains

if TYPE_CHECKING:
    from world.scenario import Scenario

m = mavlink2
NAMES: tuple[str, ...] = tuple(s.name for s in parameters.SPECS)


class ParamServer:
    def __init__(self, vehicle: VehicleParams, autopilot: AutopilotParams) -> None:
        self.vehicle, self.autopilot = vehicle, autopilot
        self.sets: dict[str, float] = {}
        """Parameters this vehicle was told to change, by name."""
        self.version = 0
        self._scenario: Scenario | None = None
        self._cached: parameters.Tunables | None = None
        self._cached_version = -1

    def tunables(self, scenario: Scenario | None) -> parameters.Tunables:
        """Scenario (or default) values with this vehicle's sets on top."""
        if scenario is not self._scenario:
            self._scenario = scenario
            self.version += 1
        if self._cached is None or self._cached_version != self.version:
            base = parameters.Tunables(
                scenario.vehicle if scenario is not None else self.vehicle,
                self.autopilot,
                scenario.formation if scenario is not None else FormationGains(),
            )
            for name, value in self.sets.items():
                base = parameters.set_value(base, name, value)
            self._cached, self._cached_version = base, self.version
        return self._cached

    def value_message(self, index: int, scenario: Scenario | None) -> Any:
        spec = parameters.SPECS[index]
        value = parameters.get(self.tunables(scenario), spec.name)
        return param_value_message(spec.name, value, m.MAV_PARAM_TYPE_REAL32, len(NAMES), index)

    def handle(
        self, msg: Any, kind: str, scenario: Scenario | None, send: Callable[[Any], None]
    ) -> str | None:
        """Answer one PARAM_REQUEST_LIST, PARAM_REQUEST_READ or PARAM_SET.

        Returns why the request was refused (a parameter id that is not 1..16
        printable ASCII characters: refused like an unknown one, no answer), or
        None."""
        if kind == "PARAM_REQUEST_LIST":
            for i in range(len(NAMES)):
                send(self.value_message(i, scenario))
            return None
        by_name = kind == "PARAM_SET" or msg.param_index < 0
        name = _param_name(msg.param_id) if by_name else None
        if by_name and name is None:
            return "param_id not 1..16 printable ASCII characters"
        if kind == "PARAM_REQUEST_READ":
            index = (
                msg.param_index if name is None else (NAMES.index(name) if name in NAMES else -1)
            )
            if 0 <= index < len(NAMES):
                send(self.value_message(index, scenario))
            return None
        if name not in NAMES:
            return None  # unknown: no PARAM_VALUE, the sender times out (devguide)
        try:
            value = float(param_decode(param_value_bytes(msg), m.MAV_PARAM_TYPE_REAL32))
            parameters.set_value(self.tunables(scenario), name, value)
            accepted = True
        except (ValueError, parameters.ParamError):
            accepted = False
        if accepted:
            self.sets[name] = value
            self.version += 1
        # echo the value now in force: the new one, or the current one on a refusal
        send(self.value_message(NAMES.index(name), scenario))
        return None


def _param_name(raw: Any) -> str | None:
    """A received parameter id, or None when it is not a valid one (pymavlink
    hands over char arrays decoded with replacement characters)."""
    try:
        return param_id_str(raw)
    except ValueError:
        return None

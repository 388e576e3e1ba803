"""The commands of the browser view's buttons, executed on the ground station's
own thread (viser calls its callbacks on other threads: they only enqueue a
`WebCommand`; the station's mission loop takes them with `take` and runs
`execute`). Each is plain MAVLink from the ground station's port, sent with the
command protocol's retries (gcs/commands.py), without waiting for the ACKs:
the panel shows them as they come in.

- Arm all: COMPONENT_ARM_DISARM(1) to every vehicle.
- Take off: NAV_TAKEOFF with NaN altitude, i.e. MIS_TAKEOFF_ALT (2.5 m) above home.
- Start formation: DO_SET_MODE to Formation (protocol.mavlink.FORMATION_MODE, PX4 AUTO
  with the external sub mode EXTERNAL1).
- Switch formation: the next phase of the scenario's formation schedule starts
  now. The ground station republishes the scenario with that phase's start time
  moved to the current mission time (in real time 0.25 s ahead, so every vehicle
  has it before) and every later phase moved by the same amount; the vehicles
  switch at the same mission time, and the station uses the new schedule for the
  slots, metrics and plots. Not offered when no phase follows the current one.
- Land all / Land one: NAV_LAND to every vehicle / to one.
"""

from __future__ import annotations

import math
import queue
import tomllib
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from gcs.commands import PendingCommand
from protocol.mavlink import FORMATION_MODE, mavlink2
from world.scenario import ScenarioError, load_scenario_text

if TYPE_CHECKING:
    from gcs.station import GroundStation

m = mavlink2
REALTIME_SWITCH_LEAD_S = 0.25
NAN = math.nan


@dataclass(frozen=True)
class WebCommand:
    kind: str
    """arm_all, takeoff, start_formation, switch_formation, land_all, land_one."""
    vid: int = 0
    """Target of land_one."""


LABELS = {
    "arm_all": "Arm all",
    "takeoff": "Take off",
    "start_formation": "Start formation",
    "switch_formation": "Switch formation",
    "land_all": "Land all",
    "land_one": "Land one",
}


class CommandQueue:
    """Thread-safe hand-over from the viser threads to the station thread."""

    def __init__(self) -> None:
        self._q: queue.SimpleQueue[WebCommand] = queue.SimpleQueue()

    def put(self, cmd: WebCommand) -> None:
        self._q.put(cmd)

    def take(self) -> list[WebCommand]:
        out = []
        while True:
            try:
                out.append(self._q.get_nowait())
            except queue.Empty:
                return out


def _mavlink(kind: str) -> tuple[int, tuple[float, ...]]:
    if kind == "arm_all":
        return m.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)
    if kind == "takeoff":
        return m.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, NAN, NAN, NAN, NAN)
    if kind == "start_formation":
        main, sub = FORMATION_MODE
        return m.MAV_CMD_DO_SET_MODE, (float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub))
    if kind in ("land_all", "land_one"):
        return m.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, NAN)
    raise ValueError(f"not a MAVLink command: {kind}")


def execute(
    station: GroundStation, cmd: WebCommand, mission_t_s: float, lockstep: bool
) -> tuple[str, list[PendingCommand]]:
    """Run one command on the station thread; (what was done, the MAVLink commands sent)."""
    n = station.scenario.n_vehicles
    label = LABELS.get(cmd.kind, cmd.kind)
    if cmd.kind == "switch_formation":
        start_s = mission_t_s if lockstep else mission_t_s + REALTIME_SWITCH_LEAD_S
        return switch_formation(station, start_s), []
    if cmd.kind == "land_one":
        if not 1 <= cmd.vid <= n:
            return f"{label}: no vehicle {cmd.vid}", []
        targets = [cmd.vid]
        label = f"Land vehicle {cmd.vid}"
    else:
        targets = list(range(1, n + 1))
    command, params = _mavlink(cmd.kind)
    return label, [station.hub.command(v, command, *params) for v in targets]


def next_phase(station: GroundStation, t_s: float) -> int | None:
    sch = station.scenario.schedule
    k = sch.phase_index(t_s)
    return k + 1 if k + 1 < len(sch.phases) else None


def switch_formation(station: GroundStation, start_s: float) -> str:
    scn = station.scenario
    k = next_phase(station, start_s)
    if k is None:
        return "Switch formation: no further phase in this scenario's schedule"
    shift = scn.schedule.phases[k].start_s - start_s
    data = tomllib.loads(station.config_text or scn.source.read_text(encoding="utf-8"))
    phases = data.get("formation", [])
    for j in range(k, len(phases)):
        phases[j]["start_s"] = float(phases[j]["start_s"]) - shift
    text = toml_dumps(data)
    try:
        new = load_scenario_text(text, scn.source, with_obstacles=False)
    except ScenarioError as exc:  # cannot happen for a schedule that loaded before
        return f"Switch formation failed: {exc}"
    station.scenario = replace(scn, schedule=new.schedule)
    station.config_text = text
    station.publish_config()
    return f"Switch formation: phase {k + 1} of {len(phases)} from t = {start_s:.2f} s"


# --- a small TOML writer (the standard library reads TOML but does not write it)
def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        out = v.replace("\\", "\\\\").replace('"', '\\"')
        out = "".join(c if c >= " " or c == "\t" else f"\\u{ord(c):04x}" for c in out)
        return f'"{out}"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _key(k: str) -> str:
    bare = k and all(c.isalnum() or c in "-_" for c in k)
    return k if bare else _value(k)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def toml_dumps(data: dict[str, Any], prefix: str = "") -> str:
    """TOML text for what tomllib.loads returns (dates aside): scalars first, then
    tables, then arrays of tables; `tomllib.loads(toml_dumps(d)) == d`."""
    lines = [
        f"{_key(k)} = {_value(v)}"
        for k, v in data.items()
        if not isinstance(v, dict) and not _is_table_array(v)
    ]
    for k, v in data.items():
        name = f"{prefix}{_key(k)}"
        if isinstance(v, dict):
            lines += ["", f"[{name}]", toml_dumps(v, name + ".")]
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{name}]]", toml_dumps(item, name + ".")]
    return "\n".join(x for x in lines if x is not None).strip("\n") + "\n"

"""zenoh key expressions of a swarm, all under one fleet prefix `swarm/<fleet>/`.

Two swarms on one network stay apart by their fleet names. The layout groups keys by
who publishes them, so a process can be granted (or can subscribe to) exactly its own
subtree:

    swarm/<fleet>/leader/state              ground station: LeaderState
    swarm/<fleet>/scenario/config           ground station: ScenarioConfig
    swarm/<fleet>/proximity                 ground station: Proximity (real time)
    swarm/<fleet>/obstacle/mesh/<name>      ground station: ObstacleMesh (one per obstacle)
    swarm/<fleet>/obstacle/poses            ground station: ObstaclePoses (all obstacles)
    swarm/<fleet>/clock/tick                ground station: ClockTick (lockstep)
    swarm/<fleet>/vehicle/<vid>/state       vehicle <vid>: VehicleState

In lockstep a vehicle's VehicleState of tick k+1 also tells the ground station that
the vehicle has finished tick k; there is no separate "tick done" message.

Everything a vehicle publishes lives under `swarm/<fleet>/vehicle/<vid>/`, so
`swarm/<fleet>/vehicle/3/**` is all of vehicle 3. Vehicle ids are written in decimal
without leading zeros (`vehicle/7/state`, never `vehicle/07/state`), so one vehicle
has one key. The functions return plain strings (pass them to `zenoh.KeyExpr` or
straight to `declare_publisher`); this module does not import zenoh.

Names: a fleet is 1..32 characters from `a-z`, `0-9`, `-`, `_`; an obstacle name
the same characters, 1..64 long. Vehicle ids are 1..250 (`VID_MIN`..`VID_MAX`); a
vehicle that also speaks MAVLink uses its id as its system id and must further pass
`protocol.mavlink.check_vehicle_sysid`. Anything else raises ValueError.
"""

from __future__ import annotations

import re

PREFIX = "swarm"
VID_MIN = 1
VID_MAX = 250
FLEET_NAME_MAX = 32
OBSTACLE_NAME_MAX = 64

_NAME_CHARS = re.compile(r"[a-z0-9_-]+")
_VEHICLE_KEY = re.compile(r"swarm/[a-z0-9_-]{1,32}/vehicle/([1-9][0-9]{0,2})/state")


def _check_name(what: str, name: object, max_len: int) -> str:
    if not isinstance(name, str):
        raise ValueError(f"{what} name must be a str, got {type(name).__name__}")
    if not 1 <= len(name) <= max_len or _NAME_CHARS.fullmatch(name) is None:
        raise ValueError(
            f"{what} name {name!r} is not 1..{max_len} characters from a-z, 0-9, '-', '_'"
        )
    return name


def check_fleet(fleet: object) -> str:
    """Return `fleet` if it is a valid fleet name, else raise ValueError."""
    return _check_name("fleet", fleet, FLEET_NAME_MAX)


def check_obstacle_name(name: object) -> str:
    """Return `name` if it is a valid obstacle name, else raise ValueError."""
    return _check_name("obstacle", name, OBSTACLE_NAME_MAX)


def check_vid(vid: object) -> int:
    """Return `vid` if it is an int vehicle id in 1..250 (bool refused), else ValueError."""
    if isinstance(vid, bool) or not isinstance(vid, int):
        raise ValueError(f"vehicle id must be an int, got {type(vid).__name__}")
    if not VID_MIN <= vid <= VID_MAX:
        raise ValueError(f"vehicle id {vid} is outside {VID_MIN}..{VID_MAX}")
    return int(vid)


def _fleet_prefix(fleet: str) -> str:
    return f"{PREFIX}/{check_fleet(fleet)}"


def leader_state(fleet: str) -> str:
    """Key of the virtual leader's state (LeaderState)."""
    return f"{_fleet_prefix(fleet)}/leader/state"


def vehicle_state(fleet: str, vid: int) -> str:
    """Key of one vehicle's state (VehicleState)."""
    return f"{_fleet_prefix(fleet)}/vehicle/{check_vid(vid)}/state"


def vehicle_state_any(fleet: str) -> str:
    """Wildcard matching every vehicle's state key of the fleet."""
    return f"{_fleet_prefix(fleet)}/vehicle/*/state"


def scenario_config(fleet: str) -> str:
    """Key of the scenario configuration (ScenarioConfig)."""
    return f"{_fleet_prefix(fleet)}/scenario/config"


def proximity(fleet: str) -> str:
    """Key of the real-time proximity feed (Proximity)."""
    return f"{_fleet_prefix(fleet)}/proximity"


def obstacle_mesh(fleet: str, name: str) -> str:
    """Key of one obstacle's mesh (ObstacleMesh)."""
    return f"{_fleet_prefix(fleet)}/obstacle/mesh/{check_obstacle_name(name)}"


def obstacle_mesh_any(fleet: str) -> str:
    """Wildcard matching every obstacle mesh key of the fleet."""
    return f"{_fleet_prefix(fleet)}/obstacle/mesh/*"


def obstacle_poses(fleet: str) -> str:
    """Key of the poses of all obstacles (ObstaclePoses)."""
    return f"{_fleet_prefix(fleet)}/obstacle/poses"


def clock_tick(fleet: str) -> str:
    """Key of the lockstep clock tick (ClockTick)."""
    return f"{_fleet_prefix(fleet)}/clock/tick"


def parse_vehicle_id(key: object) -> int | None:
    """The vehicle id in a concrete vehicle_state key (`.../vehicle/<vid>/state`), else None.

    Accepts a str or anything whose `str()` is the key (a `zenoh.KeyExpr`). Returns
    None for wildcards, other keys, invalid fleet names, leading zeros and ids
    outside 1..250. Works for any fleet; compare the fleet yourself if it matters.
    """
    m = _VEHICLE_KEY.fullmatch(str(key))
    if m is None:
        return None
    vid = int(m.group(1))
    return vid if VID_MIN <= vid <= VID_MAX else None

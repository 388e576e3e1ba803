"""One vehicle flown through the one per-tick path (vehicle_sim.onboard.vehicle_tick:
mode logic, geofence and manual-control failsafes, tracker, physics), time injected,
for the geofence and manual-control tests."""

from __future__ import annotations

import math
from collections.abc import Callable

from protocol import frames
from vehicle_sim.autopilot.geofence import Fence, fence_from_items
from vehicle_sim.autopilot.mission_items import FENCE, Item
from vehicle_sim.autopilot.modes import (
    AutopilotParams,
    AutopilotState,
    Result,
    arm,
    initial_autopilot,
    takeoff,
)
from vehicle_sim.core.dynamics import landed_state
from vehicle_sim.core.params import VehicleParams
from vehicle_sim.core.rotation import Vec3
from vehicle_sim.core.vehicle import initial_vehicle_state
from vehicle_sim.formation.law import AgentState, FormationGains
from vehicle_sim.onboard import FormationInputs, OnboardConfig, OnboardState, vehicle_tick

P = VehicleParams()
CFG = OnboardConfig(P, FormationGains())
DT = P.rates.control_dt_s
HOME = frames.Home()


class Flight:
    """A vehicle and its autopilot; `run` steps vehicle_tick."""

    def __init__(self, ap_params: AutopilotParams | None = None, start: Vec3 = (0.0, 0.0, 0.0)):
        body = landed_state(start)
        self.st = OnboardState(initial_vehicle_state(body, P), AgentState(start, (0.0, 0.0, 0.0)))
        self.ap: AutopilotState = initial_autopilot(body)
        self.p = ap_params or AutopilotParams()
        self.t = 0.0

    @property
    def body(self):
        return self.st.vehicle.body

    @property
    def pos(self) -> Vec3:
        return self.body.pos_enu_m

    def run(
        self,
        seconds: float,
        on_tick: Callable[[Flight], object] | None = None,
        inputs: Callable[[Flight], FormationInputs | None] | None = None,
    ) -> None:
        for _ in range(round(seconds / DT)):
            if on_tick is not None and on_tick(self) is False:
                return
            fi = inputs(self) if inputs is not None else None
            self.st, self.ap, _ = vehicle_tick(self.st, self.ap, self.t, fi, (), CFG, self.p)
            self.t += DT

    def copy(self, ap_params: AutopilotParams | None = None) -> Flight:
        """Another flight from this one's state (the states are values)."""
        out = Flight(ap_params or self.p)
        out.st, out.ap, out.t = self.st, self.ap, self.t
        return out

    def hover(self, height_m: float = 3.0) -> None:
        """Armed, taken off to `height_m` above home, in Hold."""
        self.ap, r = arm(self.ap, self.body, True, False)
        assert r is Result.ACCEPTED
        self.ap, r = takeoff(self.ap, self.body, self.p, height_m)
        assert r is Result.ACCEPTED
        self.run(height_m / self.p.climb_speed_mps + 4.0)
        assert abs(self.pos[2] - height_m) < 0.1, self.pos


def fence_item(seq: int, cmd: int, east: float, north: float, p1: float) -> Item:
    lat, lon, _ = frames.enu_to_geodetic(HOME, (east, north, 0.0))
    return Item(
        seq, 6, cmd, 0, 1, p1, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, FENCE
    )


def polygon_items(cmd: int, vertices: list[tuple[float, float]], first_seq: int = 0) -> list[Item]:
    n = len(vertices)
    return [fence_item(first_seq + i, cmd, e, nn, n) for i, (e, nn) in enumerate(vertices)]


def fence_of(items: list[Item]) -> Fence:
    return fence_from_items(items, HOME)


def regular_polygon(centre: tuple[float, float], radius_m: float, n: int, turn_rad: float = 0.0):
    return [
        (
            centre[0] + radius_m * math.cos(turn_rad + 2 * math.pi * k / n),
            centre[1] + radius_m * math.sin(turn_rad + 2 * math.pi * k / n),
        )
        for k in range(n)
    ]

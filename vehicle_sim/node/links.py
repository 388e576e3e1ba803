"""What a vehicle keeps per MAVLink link, in one object: the link itself, its
streams' periods (SET_MESSAGE_INTERVAL acts per link, as PX4 sets rates per
MAVLink instance), the messages asked for once, whether a client was heard,
the command retry cache, and the table of the streams due at each tick.

Pure but for the link it holds; `due` and `set_interval` take the tick and
the vehicle's phase function as arguments.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from vehicle_sim.autopilot import commands as mav_commands
from vehicle_sim.autopilot import telemetry

API, GCS = 0, 1
"""The index of the API link (MAVSDK, MAVProxy, QGC) and of the ground-station link."""


def period_ticks(interval_s: float, control_dt_s: float) -> int:
    """A stream's period in control ticks; 0 (not streamed) for an interval of 0
    or less."""
    if interval_s <= 0.0:
        return 0
    return max(1, round(interval_s / control_dt_s))


@dataclass
class LinkState:
    link: Any
    """The link (vehicle_sim.node.mav_link.UdpMavLink)."""
    index: int
    defaults_s: Mapping[str, float]
    """Each stream's default interval on this link [s]."""
    control_dt_s: float
    client_heard: bool
    """Streams beyond the heartbeat go out. The API link starts streaming when a
    client is first heard on it (every GCS, MAVSDK and MAVProxy sends a
    heartbeat as soon as it sees ours); until then it sends the 1 Hz HEARTBEAT
    only, so a fleet nobody watches through its API ports spends nothing there.
    The ground-station link always streams."""
    every: dict[str, int] = field(default_factory=dict)
    """Message name -> period in ticks (0 = off)."""
    pending_once: set[str] = field(default_factory=set)
    retries: mav_commands.RetryCache = field(default_factory=mav_commands.RetryCache)
    """The last command of each sender, for retries (confirmation > 0)."""
    due_table: list[list[str]] | None = None
    """The streams due at each tick of one common period of the link's streams;
    None: rebuilt at the next tick; []: no table (periods whose common span is
    too long)."""

    def __post_init__(self) -> None:
        if not self.every:
            self.every = {n: period_ticks(s, self.control_dt_s) for n, s in self.defaults_s.items()}

    def set_interval(self, name: str, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL: 0 the default, < 0 off, else the period."""
        self.due_table = None
        if interval_us == 0:
            self.every[name] = period_ticks(self.defaults_s[name], self.control_dt_s)
        elif interval_us < 0:
            self.every[name] = 0
        else:
            self.every[name] = period_ticks(interval_us * 1e-6, self.control_dt_s)

    def due(self, tick: int, phase: Callable[[int], int]) -> list[str]:
        """The streams due at `tick`, in stream order, from the link's table
        (telemetry.due_table), rebuilt when a rate changes, instead of testing
        every stream at every tick."""
        table = self.due_table
        if table is None:  # [] keeps a declined table from being retried each tick
            table = self.due_table = telemetry.due_table(self.every, phase) or []
        if not table:  # an unusual set of periods: stream by stream
            return telemetry.due_streams(self.every, phase, tick)
        return list(table[tick % len(table)])

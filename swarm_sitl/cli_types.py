"""The command line's value types: every typed option of `swarm-sitl` with its range.

Each type is an argparse `type=` callable that turns the text into a value or
raises `argparse.ArgumentTypeError` with one line saying what is allowed, so
argparse prints `swarm-sitl SUB: error: argument --OPT: ...` and exits 2. Each
also says where its boundary lies (`cases()`: values just inside and just
outside its range), which is what tests/unit/test_cli_boundaries.py feeds to
every option of every subcommand: an option whose type cannot say that fails
the test, so a new option gets a range when it is added.

Ranges, and why:
- a vehicle id is its MAVLink system id, 1..244 (protocol.mavlink);
- a port offset keeps every port of any plan (244 vehicles, web view shifted
  or not) inside 1024..65535 (protocol.ports.offset_range);
- a TCP port (the web view's) is 1..65535;
- speeds and durations are positive and finite; the duration of a run at most
  MAX_DURATION_S (a week: the in-process runner keeps its whole recording);
- a start position is finite, each coordinate within 100 km of the origin
  (LOCAL_POSITION_NED is float32: 8 mm resolution there); home is a
  latitude -90..90, a longitude -180..180 and an altitude -10,000..100,000 m
  (GLOBAL_POSITION_INT carries altitude in int32 mm);
- link loss 0 <= P < 1, link delay 0..60,000 ms, a seed 0..2**32 - 1;
- a fleet name is what protocol.keys accepts (1..32 of a-z, 0-9, '-', '_').
"""

from __future__ import annotations

import argparse
import ipaddress
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar

from protocol import keys
from protocol.mavlink import VEHICLE_SYSID_MAX, VEHICLE_SYSID_MIN
from protocol.ports import offset_range
from protocol.run_modes import CLOCKS, METHODS, Clock, Method

MAX_DURATION_S = 7 * 86400.0
START_LIMIT_M = 100_000.0
ALT_MIN_M, ALT_MAX_M = -10_000.0, 100_000.0
MAX_DELAY_MS = 60_000.0
SEED_MAX = 2**32 - 1
NOT_FINITE = ("nan", "inf", "-inf", "", "garbage", "0x10", "1,5")
"""Text every numeric option refuses (the last two: not numbers Python's float or
int reads as the user meant)."""


class InputError(Exception):
    """Bad input found by a subcommand after parsing: one line, exit status 2."""


@dataclass(frozen=True)
class Number:
    """An int or float in a range; `lo_open`/`hi_open`: the bound itself is outside."""

    what: str
    lo: float
    hi: float
    integer: bool = False
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    @property
    def __name__(self) -> str:  # argparse names a type by it in some messages
        return self.what

    def _range_text(self) -> str:
        left = "above" if self.lo_open else "at least"
        if math.isinf(self.hi):
            return f"{left} {self._fmt(self.lo)}{self.unit}"
        if not self.lo_open and not self.hi_open:
            return f"{self._fmt(self.lo)}..{self._fmt(self.hi)}{self.unit}"
        right = "below" if self.hi_open else "at most"
        return f"{left} {self._fmt(self.lo)} and {right} {self._fmt(self.hi)}{self.unit}"

    def _fmt(self, v: float) -> str:
        return str(int(v)) if self.integer or v == int(v) else repr(v)

    def __call__(self, text: str) -> Any:
        kind = "a whole number" if self.integer else "a number"
        try:
            value: float = int(text, 10) if self.integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{self.what} must be {kind} ({self._range_text()}), not {text!r}"
            ) from None
        ok = math.isfinite(value) and (
            (value > self.lo if self.lo_open else value >= self.lo)
            and (value < self.hi if self.hi_open else value <= self.hi)
        )
        if not ok:
            raise argparse.ArgumentTypeError(
                f"{self.what} must be {self._range_text()}, not {text}"
            )
        return value

    def cases(self) -> tuple[list[str], list[str]]:
        """(inside, outside): the bounds and their nearest neighbours, and text that is no number."""
        inside: list[str] = []
        outside: list[str] = list(NOT_FINITE)
        step: Callable[[float, float], float] = (
            (lambda v, d: v + d) if self.integer else (lambda v, d: math.nextafter(v, v + d))
        )
        fmt: Callable[[float], str] = (lambda v: str(int(v))) if self.integer else repr
        for bound, is_open, towards_inside in (
            (self.lo, self.lo_open, 1.0),
            (self.hi, self.hi_open, -1.0),
        ):
            if math.isinf(bound):
                continue
            first_in = step(bound, towards_inside) if is_open else bound
            first_out = bound if is_open else step(bound, -towards_inside)
            inside.append(fmt(first_in))
            outside.append(fmt(first_out))
        if self.integer:
            outside.append(f"{self.lo + 0.5}" if math.isfinite(self.lo) else "1.5")
        return inside, outside


@dataclass(frozen=True)
class Choice:
    """Text checked by a function that raises ValueError (its message is shown)."""

    what: str
    check: Callable[[str], Any]
    inside: tuple[str, ...]
    outside: tuple[str, ...]

    @property
    def __name__(self) -> str:
        return self.what

    def __call__(self, text: str) -> Any:
        try:
            return self.check(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    def cases(self) -> tuple[list[str], list[str]]:
        return list(self.inside), list(self.outside)


def _ipv4(text: str) -> str:
    try:
        return str(ipaddress.IPv4Address(text))
    except ValueError:
        raise ValueError(f"not a dotted IPv4 address: {text!r}") from None


def _triple(text: str, what: str, limits: tuple[tuple[float, float], ...]) -> tuple[float, ...]:
    parts = text.split(",")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"expected three numbers {what}, got {text!r}") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"expected three finite numbers {what}, got {text!r}")
    for v, (lo, hi), name in zip(vals, limits, what.split(","), strict=True):
        if not lo <= v <= hi:
            raise ValueError(f"{name} must be within {lo:g}..{hi:g}, got {v:g}")
    return vals


def _start(text: str) -> tuple[float, float, float]:
    lim = (-START_LIMIT_M, START_LIMIT_M)
    return _triple(text, "x,y,z", (lim, lim, lim))  # type: ignore[return-value]


def _home(text: str) -> tuple[float, float, float]:
    return _triple(  # type: ignore[return-value]
        text, "lat,lon,alt", ((-90.0, 90.0), (-180.0, 180.0), (ALT_MIN_M, ALT_MAX_M))
    )


def _path(text: str) -> Path:
    if not text.strip():
        raise ValueError("an empty path")
    if "\0" in text:
        raise ValueError("a path with a NUL character")
    return Path(text)


_LO, _HI = offset_range()

vehicle_id = Number("vehicle id (MAVLink system id)", VEHICLE_SYSID_MIN, VEHICLE_SYSID_MAX, True)
system_id = Number("MAVLink system id", 1, 255, True)
"""Any autopilot's (swarm-sitl conform): MAVLink allows 1..255."""
port_offset = Number("port offset", _LO, _HI, True)
tcp_port = Number("TCP port", 1, 65535, True)
speed = Number("real-time factor", 0.0, math.inf, lo_open=True)
playback_speed = Number("playback speed", 0.0, math.inf, lo_open=True)
duration = Number("duration", 0.0, MAX_DURATION_S, lo_open=True, unit=" s")
probability = Number("link loss", 0.0, 1.0, hi_open=True)
milliseconds = Number("link delay", 0.0, MAX_DELAY_MS, unit=" ms")
seed = Number("seed", 0, SEED_MAX, True)
ipv4 = Choice(
    "IPv4 address", _ipv4, ("127.0.0.1", "0.0.0.0"), ("localhost", "1.2.3", "256.0.0.1", "")
)
start_enu = Choice(
    "start position",
    _start,
    ("0,0,0", "-100000,100000,0", "1.5,-2,0"),
    ("1,2", "1,2,3,4", "nan,0,0", "0,inf,0", "100000.1,0,0", "a,b,c", ""),
)
home = Choice(
    "home",
    _home,
    ("47.4,8.5,488", "-90,-180,-10000", "90,180,100000"),
    ("90.1,0,0", "0,-180.5,0", "0,0,100001", "0,0,nan", "47,8", ""),
)
fleet = Choice(
    "fleet name", keys.check_fleet, ("fleet1", "a", "a" * 32), ("", "a/b", "A", "*", "a" * 33)
)
new_file = Choice("file", _path, ("k.key", "dir/k.key"), ("", " "))
report_file = Choice("report file", _path, ("report.md", "out/report.md"), ("", " "))


def _on_off(text: str) -> bool:
    if text not in ("on", "off"):
        raise ValueError(f"the safety filter is on or off, not {text!r}")
    return text == "on"


safety_switch = Choice("safety filter", _on_off, ("on", "off"), ("", "yes", "1", "maybe"))
world_count = Number("world count", 1, 100_000, True)
worker_count = Number("worker count", 1, 1024, True)


E = TypeVar("E", bound=StrEnum)


def _member(kind: type[E]) -> Callable[[str], E]:
    """The member of the StrEnum `kind` spelled `text`; ValueError names the choices."""

    def parse(text: str) -> E:
        try:
            return kind(text)
        except ValueError:
            raise ValueError(f"{text!r}: choose from {', '.join(kind)}") from None

    return parse


method = Choice("method", _member(Method), METHODS, ("", "no-such-choice", "nan", "APF"))
clock = Choice("clock", _member(Clock), CLOCKS, ("", "no-such-choice", "nan", "lock"))

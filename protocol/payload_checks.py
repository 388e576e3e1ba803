"""The checks every zenoh payload's fields go through (protocol.payloads):
numbers finite, vectors of the right length, ids in range, texts bounded, and
one typed `PayloadError` (with its `reason`) for whatever is wrong. Pure; the
fast paths are written for what a decoder hands over (tuples of floats)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any, Final, cast

import msgspec
import numpy as np

from protocol.keys import VID_MAX, VID_MIN, check_obstacle_name

SCHEMA_VERSION: Final = 2
QUAT_NORM_TOLERANCE: Final = 1e-3
MODE_NAME_MAX: Final = 32
INT_MAX: Final = 2**63 - 1  # counters fit a signed 64-bit int in every language

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

REASONS: Final = ("size", "msgpack", "type", "schema", "fields", "non_finite", "value")


class PayloadError(ValueError):
    """A payload that must not be used. `reason` is one of `REASONS`:

    size: over `MAX_BYTES` for its type; msgpack: not one well-formed msgpack value;
    type: not a map tagged with the expected message name; schema: missing or other
    schema version; fields: missing, unknown or wrongly typed fields; non_finite: a
    NaN or inf float; value: a value outside its domain (norm, id, index, count).
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason




def _set(obj: msgspec.Struct, name: str, value: object) -> None:
    msgspec.structs.force_setattr(obj, name, value)


def _real(where: str, x: object) -> float:
    if type(x) is float and x - x == 0.0:  # fast path: a finite float (inf - inf is nan)
        return x
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise PayloadError("fields", f"{where} must be a number, got {type(x).__name__}")
    f = float(x)
    if not math.isfinite(f):
        raise PayloadError("non_finite", f"{where} is {f!r}; every float must be finite")
    return f


def _vector(where: str, v: object, n: int) -> tuple[float, ...]:
    # fast path, what a decoder hands over: a tuple of n finite floats
    if type(v) is tuple and len(v) == n and all(type(c) is float and c - c == 0.0 for c in v):
        return v
    if isinstance(v, str | bytes):
        raise PayloadError("fields", f"{where} must be a sequence of {n} numbers")
    try:
        items = tuple(cast("Iterable[Any]", v))
    except TypeError:
        raise PayloadError(
            "fields", f"{where} must be a sequence of {n} numbers, got {type(v).__name__}"
        ) from None
    if len(items) != n:
        raise PayloadError("fields", f"{where} has {len(items)} components, expected {n}")
    return tuple(_real(f"{where}[{k}]", c) for k, c in enumerate(items))


def _is_finite_vec3(v: object) -> bool:
    """The decoder's shape of a valid Vec3, checked without building messages
    (unrolled: it runs for every entry of a fleet-wide list, 50 times a second;
    x - x is 0.0 for a finite x and NaN for inf or NaN, and NaN spreads)."""
    if type(v) is not tuple or len(v) != 3:
        return False
    x, y, z = v
    return (
        type(x) is float
        and type(y) is float
        and type(z) is float
        and (x - x) + (y - y) + (z - z) == 0.0
    )


def _is_vid(x: object) -> bool:
    return type(x) is int and VID_MIN <= x <= VID_MAX


def _vec3(where: str, v: object) -> Vec3:
    x, y, z = _vector(where, v, 3)
    return (x, y, z)


def _count(where: str, x: object) -> int:
    if isinstance(x, bool) or not isinstance(x, numbers.Integral):
        raise PayloadError("fields", f"{where} must be an int, got {type(x).__name__}")
    i = int(x)
    if not 0 <= i <= INT_MAX:
        raise PayloadError("value", f"{where} is {i}; it must be in 0..2**63-1")
    return i


def _vid(where: str, x: object) -> int:
    if isinstance(x, bool) or not isinstance(x, numbers.Integral):
        raise PayloadError("fields", f"{where} must be an int, got {type(x).__name__}")
    i = int(x)
    if not VID_MIN <= i <= VID_MAX:
        raise PayloadError("value", f"{where} is {i}; vehicle ids are {VID_MIN}..{VID_MAX}")
    return i


def _vids(where: str, v: object) -> tuple[int, ...]:
    return tuple(_vid(f"{where}[{k}]", x) for k, x in enumerate(_sequence(where, v)))


def _flag(where: str, x: object) -> bool:
    if not isinstance(x, bool | np.bool_):
        raise PayloadError("fields", f"{where} must be a bool, got {type(x).__name__}")
    return bool(x)


def _text(where: str, x: object, max_len: int) -> str:
    if not isinstance(x, str):
        raise PayloadError("fields", f"{where} must be a str, got {type(x).__name__}")
    if not 1 <= len(x) <= max_len or not x.isascii() or not x.isprintable():
        raise PayloadError("value", f"{where} {x!r} is not 1..{max_len} printable ASCII characters")
    return x


def _obstacle_name(where: str, x: object) -> str:
    try:
        return check_obstacle_name(x)
    except ValueError as e:
        raise PayloadError("value", f"{where}: {e}") from None


def _sequence(where: str, v: object) -> tuple[Any, ...]:
    if isinstance(v, str | bytes | dict):
        raise PayloadError("fields", f"{where} must be a sequence, got {type(v).__name__}")
    try:
        return tuple(cast("Iterable[Any]", v))
    except TypeError:
        raise PayloadError(
            "fields", f"{where} must be a sequence, got {type(v).__name__}"
        ) from None


def _check_schema(name: str, schema: object) -> None:
    if schema != SCHEMA_VERSION or isinstance(schema, bool):
        raise PayloadError(
            "schema", f"{name} has schema version {schema!r}, expected {SCHEMA_VERSION}"
        )


def _unique(where: str, keys: list[Any]) -> set[Any]:
    seen: set[Any] = set()
    for key in keys:
        if key in seen:
            raise PayloadError("value", f"{where} names {key!r} twice")
        seen.add(key)
    return seen


def _agents(where: str, v: object) -> tuple[tuple[int, Vec3, Vec3], ...]:
    items = _sequence(where, v)
    out = []
    for k, item in enumerate(items):
        if (
            type(item) is tuple
            and len(item) == 3
            and _is_vid(item[0])
            and _is_finite_vec3(item[1])
            and _is_finite_vec3(item[2])
        ):
            out.append(item)
            continue
        row = _sequence(f"{where}[{k}]", item)
        if len(row) != 3:
            raise PayloadError("fields", f"{where}[{k}] must be (vid, position, velocity)")
        out.append(
            (
                _vid(f"{where}[{k}].vid", row[0]),
                _vec3(f"{where}[{k}].pos", row[1]),
                _vec3(f"{where}[{k}].vel", row[2]),
            )
        )
    _unique(where, [vid for vid, _, _ in out])
    return tuple(out)


def _positions(where: str, v: object) -> tuple[tuple[int, Vec3], ...]:
    items = _sequence(where, v)
    out = []
    for k, item in enumerate(items):
        if type(item) is tuple and len(item) == 2 and _is_vid(item[0]) and _is_finite_vec3(item[1]):
            out.append(item)
            continue
        pair = _sequence(f"{where}[{k}]", item)
        if len(pair) != 2:
            raise PayloadError("fields", f"{where}[{k}] must be (vid, position)")
        out.append((_vid(f"{where}[{k}].vid", pair[0]), _vec3(f"{where}[{k}].pos", pair[1])))
    _unique(where, [vid for vid, _ in out])
    return tuple(out)

"""Rules: the parameter protocol (list, read, set), as QGroundControl and MAVSDK
use it."""

from __future__ import annotations

import time
from typing import Any

from protocol.mavlink import PARAM_TYPES, param_id_str, param_value_bytes
from swarm_sitl.conform.client import CheckError, Client, m
from swarm_sitl.conform.registry import Context, Result, fail, na, ok, rule

LIST_TRIES = 4  # QGC ParameterManager retries the whole list up to this often
QUIET_S = 1.0  # the list is done when nothing new came for this long


class ParamList:
    """The result of a list download: PARAM_VALUE by index, and how it went."""

    def __init__(self) -> None:
        self.by_index: dict[int, Any] = {}
        self.counts: set[int] = set()
        self.duplicates = 0
        self.reread = 0
        self.list_requests = 0

    @property
    def count(self) -> int:
        return max(self.counts) if self.counts else 0

    def complete(self) -> bool:
        return bool(self.counts) and len(self.by_index) == self.count


def _take(pl: ParamList, pv: Any) -> None:
    if pv.param_index in pl.by_index and pl.list_requests == 1 and not pl.reread:
        pl.duplicates += 1
    pl.by_index[pv.param_index] = pv
    pl.counts.add(pv.param_count)


def download(c: Client, target_component: int = 0, reread: bool = True) -> ParamList:
    """PARAM_REQUEST_LIST (to component 0, as QGC sends it), then the missing
    indices one by one (QGC re-reads in batches), the list re-sent up to
    LIST_TRIES times if nothing comes."""
    pl = ParamList()
    c.drain()
    while pl.list_requests < LIST_TRIES and not pl.by_index:
        pl.list_requests += 1
        c.send(m.MAVLink_param_request_list_message(c.target[0], target_component))
        last_new = time.monotonic()
        while time.monotonic() - last_new < QUIET_S and not pl.complete():
            pv = c.recv({"PARAM_VALUE"}, 0.2)
            if pv is not None and pv.param_index >= 0:
                _take(pl, pv)
                last_new = time.monotonic()
    if not reread:
        return pl
    for _ in range(3):
        missing = [i for i in range(pl.count) if i not in pl.by_index]
        if not missing:
            break
        for start in range(0, len(missing), 10):
            batch = missing[start : start + 10]
            for i in batch:
                c.send(m.MAVLink_param_request_read_message(c.target[0], 1, b"", i))
                pl.reread += 1
            for pv in c.collect("PARAM_VALUE", 1.0):
                _take(pl, pv)
    return pl


def param_list(ctx: Context) -> ParamList:
    if "params" not in ctx.facts:
        ctx.facts["params"] = download(ctx.client)
    pl: ParamList = ctx.facts["params"]
    return pl


@rule(
    "params.list",
    "PARAM_REQUEST_LIST: one param_count, indices 0..count-1 each once, "
    "ids unique, <= 16 printable characters, 4-byte types",
    "parameter protocol; QGC ParameterManager (list retried, missing indices re-read)",
    timeout_s=90.0,
)
def params_list(ctx: Context) -> Result:
    pl = download(ctx.client)
    ctx.facts["params"] = pl
    if not pl.by_index:
        return fail(f"no PARAM_VALUE after {pl.list_requests} PARAM_REQUEST_LIST")
    bad = []
    if len(pl.counts) != 1:
        bad.append(f"param_count varies: {sorted(pl.counts)}")
    if not pl.complete():
        missing = [i for i in range(pl.count) if i not in pl.by_index]
        bad.append(f"{len(missing)} of {pl.count} indices never came (first {missing[:5]})")
    names: dict[str, int] = {}
    for i, pv in sorted(pl.by_index.items()):
        try:
            name = param_id_str(
                pv.param_id.encode() if isinstance(pv.param_id, str) else pv.param_id
            )
        except ValueError as exc:
            bad.append(f"index {i}: {exc}")
            continue
        if name in names:
            bad.append(f"{name} at indices {names[name]} and {i}")
        names[name] = i
        if pv.param_type not in PARAM_TYPES:
            bad.append(f"{name}: type {pv.param_type} is not a 4-byte type")
    if pl.duplicates:
        bad.append(f"{pl.duplicates} indices sent twice in one list")
    seen = (
        f"{len(pl.by_index)} of {pl.count} parameters, {pl.list_requests} list "
        f"request(s), {pl.reread} re-read by index"
    )
    return fail("; ".join(bad[:5]) + f" ({seen})") if bad else ok(seen)


def _read(c: Client, name: bytes, index: int, comp: int = 1) -> Any:
    c.drain()
    c.send(m.MAVLink_param_request_read_message(c.target[0], comp, name, index))
    want = name.decode() if index < 0 else None
    return c.recv(
        {"PARAM_VALUE"}, 3.0, lambda p: p.param_id == want if want else p.param_index == index
    )


@rule(
    "params.read",
    "PARAM_REQUEST_READ by name and by index (first, middle, last; "
    "component 0 once) agree with the list",
    "parameter protocol; MAVSDK get_param by name",
)
def params_read(ctx: Context) -> Result:
    pl = param_list(ctx)
    if not pl.by_index:
        return fail("no parameter list to read from")
    c = ctx.client
    picks = sorted({0, pl.count // 2, pl.count - 1} & set(pl.by_index))
    bad = []
    for n, i in enumerate(picks):
        ref = pl.by_index[i]
        by_name = _read(c, ref.param_id.encode(), -1, comp=0 if n == 0 else 1)
        by_index = _read(c, b"", i)
        for how, pv in (("by name", by_name), ("by index", by_index)):
            if pv is None:
                bad.append(f"{ref.param_id} {how}: no PARAM_VALUE")
            elif (pv.param_id, pv.param_index, pv.param_type) != (
                ref.param_id,
                ref.param_index,
                ref.param_type,
            ) or param_value_bytes(pv) != param_value_bytes(ref):
                bad.append(
                    f"{ref.param_id} {how}: {pv.param_id} index {pv.param_index} "
                    f"type {pv.param_type} value {pv.param_value} differs"
                )
    names = ", ".join(pl.by_index[i].param_id for i in picks)
    return fail("; ".join(bad)) if bad else ok(f"{names}: by name and by index the same")


@rule(
    "params.set-echo",
    "PARAM_SET of a REAL32 parameter to the value it holds -> "
    "PARAM_VALUE with the same id, type and value",
    "parameter protocol: every PARAM_SET is answered; MAVSDK's set succeeds only on that echo",
)
def params_set_echo(ctx: Context) -> Result:
    pl = param_list(ctx)
    if not pl.by_index:
        return fail("no parameter list (PARAM_REQUEST_LIST not answered)")
    real = [pv for _, pv in sorted(pl.by_index.items()) if pv.param_type == m.MAV_PARAM_TYPE_REAL32]
    if not real:
        return na("no REAL32 parameter in the list")
    c = ctx.client
    ref = _read(c, real[0].param_id.encode(), -1) or real[0]
    c.drain()
    raw = param_value_bytes(ref)
    msg = m.MAVLink_param_set_message(
        c.target[0], 1, ref.param_id.encode(), ref.param_value, m.MAV_PARAM_TYPE_REAL32
    )
    c.send(msg)
    echo = c.recv({"PARAM_VALUE"}, 3.0, lambda p: p.param_id == ref.param_id)
    if echo is None:
        return fail(f"no PARAM_VALUE after PARAM_SET {ref.param_id}")
    if echo.param_type != ref.param_type or param_value_bytes(echo) != raw:
        return fail(
            f"{ref.param_id}: set {ref.param_value}, echo {echo.param_value} type {echo.param_type}"
        )
    return ok(f"{ref.param_id} = {echo.param_value} echoed")


@rule(
    "params.set-unknown",
    "PARAM_SET of an id not in the list -> no PARAM_VALUE of it",
    "parameter protocol: the set of parameters does not change after sync",
)
def params_set_unknown(ctx: Context) -> Result:
    pl = param_list(ctx)
    if not pl.by_index:
        return fail("no parameter list (PARAM_REQUEST_LIST not answered)")
    name = "NO_SUCH_PARAM_X"
    if any(pv.param_id == name for pv in pl.by_index.values()):
        raise CheckError(f"the list has {name}")
    c = ctx.client
    c.drain()
    c.send(m.MAVLink_param_set_message(c.target[0], 1, name.encode(), 1.0, m.MAV_PARAM_TYPE_REAL32))
    got = c.collect("PARAM_VALUE", 1.5, cond=lambda p: p.param_id == name)
    return fail(f"{len(got)} PARAM_VALUE of {name}") if got else ok("no PARAM_VALUE in 1.5 s")

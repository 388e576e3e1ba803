"""`swarm-sitl conform ENDPOINT`: every rule against one autopilot, one line each.

Exit status: 0 no rule failed, 1 some rule failed, 2 a bad or unreachable
endpoint (EndpointError, one line)."""

from __future__ import annotations

import datetime
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from swarm_sitl.conform.client import Client
from swarm_sitl.conform.link import EndpointError, Link, parse_endpoint
from swarm_sitl.conform.messages import new_parser
from swarm_sitl.conform.registry import Context, Limits, Outcome, Rule, Status, all_rules, run_rule


def open_client(endpoint: str, sysid: int | None, wait_s: float) -> tuple[Client, str]:
    """A client on the first autopilot heard at `endpoint` (EndpointError if none)."""
    link = Link(parse_endpoint(endpoint), new_parser(0, 0))
    client = Client(link, sysid)
    hb = client.find_target(wait_s)
    if hb is None:
        link.close()
        who = f"system {sysid}" if sysid is not None else "an autopilot"
        raise EndpointError(
            f"no HEARTBEAT from {who} (component 1) at {endpoint} within {wait_s:g} s"
        )
    ident = (
        f"system {hb.get_srcSystem()}, type {hb.type}, autopilot {hb.autopilot}, "
        f"MAVLink {'2' if hb.get_msgbuf()[0] == 0xFD else '1'}"
    )
    return client, ident


def line(o: Outcome) -> str:
    return f"{o.result.status.value:4s}  {o.rule.id:28s} {o.result.detail}"


def run_all(
    client: Client,
    rules: Sequence[Rule] | None = None,
    allow_flight: bool = False,
    limits: Limits | None = None,
    show: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    ctx = Context(client, limits or Limits(), allow_flight)
    out = []
    for r in rules if rules is not None else all_rules():
        o = run_rule(r, ctx)
        out.append(o)
        if show is not None:
            show(o)
    return out


def markdown(endpoint: str, ident: str, outcomes: Sequence[Outcome]) -> str:
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    rows = [
        f"# MAVLink conformance of {endpoint}",
        "",
        f"{ident}; {when}; {summary(outcomes)}.",
        "",
        "| result | rule | what it checks | why | what it saw |",
        "| --- | --- | --- | --- | --- |",
    ]
    for o in outcomes:
        cells = (o.result.status.value, f"`{o.rule.id}`", o.rule.what, o.rule.why, o.result.detail)
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"


def summary(outcomes: Sequence[Outcome]) -> str:
    n = {s: sum(o.result.status is s for o in outcomes) for s in Status}
    return f"{n[Status.PASS]} passed, {n[Status.FAIL]} failed, {n[Status.NA]} not applicable"


def conform(
    endpoint: str,
    sysid: int | None = None,
    report: Path | None = None,
    allow_flight: bool = False,
    wait_s: float = 10.0,
    only: Sequence[str] = (),
) -> int:
    rules = all_rules()
    if only:
        unknown = sorted(set(only) - {r.id for r in rules})
        if unknown:
            raise EndpointError(f"unknown rule(s) {', '.join(unknown)}")
        rules = [r for r in rules if r.id in only]
    client, ident = open_client(endpoint, sysid, wait_s)
    print(f"conform: {endpoint}: {ident}", flush=True)
    try:
        outcomes = run_all(client, rules, allow_flight, show=lambda o: print(line(o), flush=True))
    finally:
        client.link.close()
    print(f"conform: {summary(outcomes)}", flush=True)
    if report is not None:
        try:
            report.write_text(markdown(endpoint, ident, outcomes), encoding="utf-8")
        except OSError as exc:
            print(f"conform: cannot write {report}: {exc.strerror}", file=sys.stderr)
            return 2
        print(f"conform: report in {report}", flush=True)
    return 1 if any(o.result.status is Status.FAIL for o in outcomes) else 0

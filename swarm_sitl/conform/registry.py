"""The conformance rules: one definition each, used by `swarm-sitl conform` and
by the test suite.

A rule is a function of a `Context` (the client on the target, the limits, what
earlier rules learnt) that returns a `Result` or raises `CheckError` (a FAIL
naming what it saw). `run_rule` gives it its time (`Rule.timeout_s`, enforced by
the client's deadline: every receive is bounded by it) and turns a timeout or a
lost link into a FAIL of that rule, so one silent rule never hangs a run.
Rules that move the vehicle (`moves=True`) are N/A without `allow_flight`.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from swarm_sitl.conform.client import CheckError, Client, RuleTimeoutError
from swarm_sitl.conform.link import EndpointError


class Status(enum.Enum):
    PASS = "PASS"
    FAIL = "FAIL"
    NA = "N/A"


@dataclass(frozen=True)
class Result:
    status: Status
    detail: str


def ok(detail: str) -> Result:
    return Result(Status.PASS, detail)


def na(detail: str) -> Result:
    return Result(Status.NA, detail)


def fail(detail: str) -> Result:
    return Result(Status.FAIL, detail)


@dataclass(frozen=True)
class Limits:
    """Tolerances of the checks that compare numbers. The defaults suit any
    autopilot (an estimator's messages sampled at different instants); the test
    suite tightens them for our simulator."""

    heartbeat_min_hz: float = 0.6
    heartbeat_max_hz: float = float("inf")
    heartbeat_max_gap_s: float = 3.0
    sequence_gap_fraction: float = 0.01
    horizontal_m: float = 1.0
    vertical_m: float = 0.5
    velocity_cmps: float = 30.0
    attitude_rad: float = 0.05
    heading_cdeg: float = 200.0
    interval_ms: float = 30.0
    arrive_m: float = 0.5


@dataclass
class Context:
    client: Client
    limits: Limits = field(default_factory=Limits)
    allow_flight: bool = False
    facts: dict[str, Any] = field(default_factory=dict)
    """What rules learnt that others use (AUTOPILOT_VERSION, the parameter list)."""


Check = Callable[[Context], Result]


@dataclass(frozen=True)
class Rule:
    id: str
    what: str
    why: str
    check: Check
    timeout_s: float = 20.0
    moves: bool = False


@dataclass(frozen=True)
class Outcome:
    rule: Rule
    result: Result
    seconds: float


def run_rule(rule: Rule, ctx: Context) -> Outcome:
    """Run one rule under its deadline; every way it can end is a Result."""
    t0 = time.monotonic()
    if rule.moves and not ctx.allow_flight:
        return Outcome(rule, na("moves the vehicle: run with --allow-flight"), 0.0)
    ctx.client.deadline = t0 + rule.timeout_s
    try:
        result = rule.check(ctx)
    except CheckError as exc:
        result = fail(str(exc))
    except RuleTimeoutError:
        result = fail(f"timed out after {rule.timeout_s:g} s")
    except EndpointError as exc:
        result = fail(f"link lost: {exc}")
    except Exception as exc:  # a message the rule did not expect must not end the run
        result = fail(f"the rule stopped on {type(exc).__name__}: {exc}")
    finally:
        ctx.client.deadline = None
    return Outcome(rule, result, time.monotonic() - t0)


RULES: list[Rule] = []
MODULE_ORDER = (
    "rules_identity",
    "rules_telemetry",
    "rules_params",
    "rules_plans",
    "rules_services",
    "rules_flight",
)
"""The run order of the rule modules (within one, the order of definition)."""


def rule(
    rule_id: str, what: str, why: str, timeout_s: float = 20.0, moves: bool = False
) -> Callable[[Check], Check]:
    """Register a rule (decorator); the registration order is the run order."""

    def register(check: Check) -> Check:
        if any(r.id == rule_id for r in RULES):
            raise ValueError(f"rule {rule_id} defined twice")
        RULES.append(Rule(rule_id, what, why, check, timeout_s, moves))
        return check

    return register


def rule_by_id(rule_id: str) -> Rule:
    for r in all_rules():
        if r.id == rule_id:
            return r
    raise KeyError(rule_id)


def all_rules() -> list[Rule]:
    """Every rule, in run order (flight rules last)."""
    from swarm_sitl.conform import (  # noqa: F401  (registration by import)
        rules_flight,
        rules_identity,
        rules_params,
        rules_plans,
        rules_services,
        rules_telemetry,
    )

    order = [f"swarm_sitl.conform.{name}" for name in MODULE_ORDER]
    ranked = sorted(RULES, key=lambda r: (r.moves, order.index(r.check.__module__)))
    return ranked


def check_rule(rule_id: str, ctx: Context) -> Result:
    """One rule's result (for tests: assert it passed, with what it saw)."""
    return run_rule(rule_by_id(rule_id), ctx).result

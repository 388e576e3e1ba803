"""Every option of every subcommand, fed its boundary values (swarm_sitl/cli_types.py).

The parser is introspected, not listed by hand: every action of every
subparser that has a `type` or `choices` is fed, in the `--opt=value` form,
the values just inside its range (they must parse to the value) and just
outside it, plus NaN, infinities, garbage and the empty string (each must end
in SystemExit 2 with exactly one `error:` line on stderr, naming the option).
An option whose type cannot say where its range ends (no `cases()`) fails the
test: a new option gets a range when it is added.
"""

from __future__ import annotations

import argparse
import math

import pytest

from swarm_sitl import cli_types as ct
from swarm_sitl.cli import build_parser


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _base_argv(p: argparse.ArgumentParser, skip: argparse.Action) -> list[str]:
    """A valid command line of `p` without `skip`: its required arguments, each
    given the first value inside its range (or its first choice, or a name)."""
    argv: list[str] = []
    for a in p._actions:
        if a.dest == skip.dest or not (a.required or not a.option_strings):
            continue
        if isinstance(a, argparse._HelpAction):
            continue
        if a.choices is not None:
            value = str(next(iter(a.choices)))
        elif hasattr(a.type, "cases"):
            value = a.type.cases()[0][0]
        else:
            value = "paper-static"  # a scenario, a run folder: text
        argv += [f"{a.option_strings[0]}={value}"] if a.option_strings else [value]
    return argv


def _typed_actions() -> list[tuple[str, argparse.Action]]:
    out = []
    for name, p in _subparsers().items():
        for a in p._actions:
            if a.type is not None or a.choices is not None:
                out.append((name, a))
    return out


def _id(case: tuple[str, argparse.Action]) -> str:
    name, a = case
    return f"{name} {a.option_strings[0] if a.option_strings else a.dest}"


CASES = _typed_actions()


def test_every_subcommand_has_typed_options_to_check() -> None:
    names = {name for name, _ in CASES}
    assert {"run", "vehicle", "gcs", "launch", "replay", "keygen", "bench"} <= names
    vehicle = {a.dest for name, a in CASES if name == "vehicle"}
    assert {"id", "port_offset", "speed", "start", "home", "link_loss", "link_seed"} <= vehicle


def _parse(sub: str, p: argparse.ArgumentParser, a: argparse.Action, value: str) -> object:
    base = _base_argv(p, a)
    if a.option_strings:
        argv = [sub, *base, f"{a.option_strings[0]}={value}"]
    else:  # a positional: where it stands among the others does not matter here
        argv = [sub, value, *base]
    return getattr(build_parser().parse_args(argv), a.dest)


def _values(a: argparse.Action) -> tuple[list[str], list[str]]:
    if a.choices is not None and a.type is None:
        return [str(c) for c in a.choices], ["", "no-such-choice", "nan"]
    assert hasattr(a.type, "cases"), (
        f"{a.option_strings or a.dest}: its type {a.type!r} does not say its range; "
        "use a swarm_sitl.cli_types type"
    )
    return a.type.cases()


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_values_just_inside_the_range_parse(case: tuple[str, argparse.Action]) -> None:
    sub, a = case
    p = _subparsers()[sub]
    inside, _ = _values(a)
    assert inside
    for text in inside:
        got = _parse(sub, p, a, text)
        if isinstance(a.type, ct.Number):
            assert got == (int(text) if a.type.integer else float(text)), text
        elif a.type is None:
            assert got == text
        else:
            assert got is not None, text


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_values_outside_the_range_end_in_one_error_line_naming_the_option(
    case: tuple[str, argparse.Action], capsys: pytest.CaptureFixture[str]
) -> None:
    sub, a = case
    p = _subparsers()[sub]
    _, outside = _values(a)
    assert outside
    name = a.option_strings[0] if a.option_strings else a.dest
    for text in outside:
        with pytest.raises(SystemExit) as stop:
            _parse(sub, p, a, text)
        assert stop.value.code == 2, text
        err = capsys.readouterr().err
        errors = [line for line in err.splitlines() if "error:" in line]
        assert len(errors) == 1, (text, err)
        assert f"argument {name}" in errors[0] or (
            not a.option_strings and "invalid choice" in errors[0]
        ), (text, err)
        assert "Traceback" not in err


def test_number_cases_sit_on_the_bounds() -> None:
    """The cases themselves: a closed bound is inside and its neighbour outside,
    an open bound the other way round (what the tests above rely on)."""
    inside, outside = ct.vehicle_id.cases()
    assert {"1", "244"} <= set(inside) and {"0", "245"} <= set(outside)
    inside, outside = ct.speed.cases()
    assert float(inside[0]) == math.nextafter(0.0, 1.0) and "0.0" in outside
    inside, outside = ct.probability.cases()
    assert "0.0" in inside and repr(math.nextafter(1.0, 0.0)) in inside and "1.0" in outside
    lo, hi = ct.port_offset.lo, ct.port_offset.hi
    assert {str(int(lo)), str(int(hi))} <= set(ct.port_offset.cases()[0])
    assert {str(int(lo) - 1), str(int(hi) + 1)} <= set(ct.port_offset.cases()[1])


def test_the_port_offset_range_keeps_every_port_of_a_full_plan_in_range() -> None:
    from protocol.ports import MAX_VEHICLES, PORT_MAX, PORT_MIN, PortPlan

    for offset in (int(ct.port_offset.lo), int(ct.port_offset.hi)):
        ports = [u.port for u in PortPlan(offset, shift_web=True).port_uses(MAX_VEHICLES)]
        assert min(ports) >= PORT_MIN and max(ports) <= PORT_MAX
    for offset in (int(ct.port_offset.lo) - 1, int(ct.port_offset.hi) + 1):
        ports = [u.port for u in PortPlan(offset, shift_web=True).port_uses(MAX_VEHICLES)]
        assert not (min(ports) >= PORT_MIN and max(ports) <= PORT_MAX)

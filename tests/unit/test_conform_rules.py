"""The conformance machinery without sockets (issue 17 item 7): endpoint forms,
the rule registry, a rule's timeout, the report; the rules run on a fake link
that plays back frames packed by pymavlink."""

from __future__ import annotations

import time
from typing import Any

import pytest

from swarm_sitl.conform.client import Client
from swarm_sitl.conform.link import EndpointError, parse_endpoint
from swarm_sitl.conform.messages import mavall, new_parser, protocol_version
from swarm_sitl.conform.registry import (
    Context,
    Rule,
    Status,
    all_rules,
    check_rule,
    ok,
    run_rule,
)
from swarm_sitl.conform.run import line, markdown, summary

m = mavall


@pytest.mark.parametrize(
    ("text", "kind", "host", "port"),
    [
        ("udpin:0.0.0.0:14540", "udpin", "0.0.0.0", 14540),
        ("udp:127.0.0.1:14550", "udpin", "127.0.0.1", 14550),
        ("udpout:127.0.0.1:14580", "udpout", "127.0.0.1", 14580),
        ("tcp:localhost:5760", "tcp", "localhost", 5760),
        ("UDPIN:[::1]:1", "udpin", "::1", 1),
    ],
)
def test_endpoint_forms(text: str, kind: str, host: str, port: int) -> None:
    ep = parse_endpoint(text)
    assert (ep.kind, ep.host, ep.port) == (kind, host, port)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("14540", "expected"),
        ("serial:/dev/ttyACM0:57600", "expected"),
        ("udpin:14540", "expected udpin:HOST:PORT"),
        ("udpin::14540", "expected udpin:HOST:PORT"),
        ("udpout:127.0.0.1:0", "outside 1..65535"),
        ("tcp:127.0.0.1:port", "not a number"),
    ],
)
def test_malformed_endpoint_is_one_line(text: str, needle: str) -> None:
    with pytest.raises(EndpointError) as info:
        parse_endpoint(text)
    assert needle in str(info.value) and "\n" not in str(info.value) and text in str(info.value)


def test_registry_every_rule_defined_once_and_flight_rules_last() -> None:
    rules = all_rules()
    ids = [r.id for r in rules]
    assert len(ids) == len(set(ids)) >= 40
    assert all(r.what and r.why and r.timeout_s > 0 for r in rules)
    moving = [r.id for r in rules if r.moves]
    assert moving == [i for i in ids if i.startswith("flight.")] == ids[-len(moving) :]
    assert "qgc.connect" in ids and {"mission.upload", "fence.upload", "rally.upload"} <= set(ids)


class FakeLink:
    """Plays back `frames` (packed bytes) once each, 10 ms apart; keeps what is sent."""

    def __init__(self, frames: list[bytes]) -> None:
        self.frames = list(frames)
        self.parser: Any = None
        self.sent: list[bytes] = []

    def receive(self, timeout_s: float) -> list[Any]:
        time.sleep(min(timeout_s, 0.01))
        if not self.frames:
            return []
        return [self.parser.decode(bytearray(self.frames.pop(0)))]

    def send(self, data: bytes) -> bool:
        self.sent.append(data)
        return True


def _heartbeats(n: int, sysid: int = 3) -> list[bytes]:
    p = new_parser(sysid, 1)
    hb = m.MAVLink_heartbeat_message(
        m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 1, 4 << 16 | 3 << 24, m.MAV_STATE_STANDBY, 3
    )
    return [hb.pack(p) for _ in range(n)]


def test_client_finds_the_autopilot_and_answers_with_a_gcs_heartbeat() -> None:
    gcs = new_parser(9, 190)
    gcs_hb = m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, 8, 0, 0, 0, 3).pack(gcs)
    link = FakeLink([gcs_hb, *_heartbeats(3)])
    c = Client(link, None)  # type: ignore[arg-type]
    hb = c.find_target(1.0)
    assert hb is not None and c.target == (3, 1)
    ours = new_parser(0, 0).decode(bytearray(link.sent[0]))
    assert ours.get_type() == "HEARTBEAT" and ours.type == m.MAV_TYPE_GCS
    assert (ours.get_srcSystem(), ours.get_srcComponent()) == (246, 190)
    res = check_rule("heartbeat.content", Context(c))
    assert res.status is Status.PASS, res


def test_a_silent_rule_times_out_and_the_run_goes_on() -> None:
    c = Client(FakeLink([]), 3)  # type: ignore[arg-type]

    def forever(ctx: Context) -> Any:
        ctx.client.recv({"NEVER"}, 3600.0)
        return ok("unreachable")

    t0 = time.monotonic()
    out = run_rule(Rule("test.silent", "waits", "for ever", forever, timeout_s=0.3), Context(c))
    assert out.result.status is Status.FAIL and "timed out after 0.3 s" in out.result.detail
    assert time.monotonic() - t0 < 2.0 and c.deadline is None
    # the next rule has its own time
    out2 = run_rule(Rule("test.quick", "x", "y", lambda ctx: ok("done"), 1.0), Context(c))
    assert out2.result == ok("done")


def test_flight_rules_do_not_run_without_allow_flight() -> None:
    c = Client(FakeLink([]), 3)  # type: ignore[arg-type]
    for r in (r for r in all_rules() if r.moves):
        out = run_rule(r, Context(c))
        assert out.result.status is Status.NA and "--allow-flight" in out.result.detail
    assert c.link.sent == []  # type: ignore[attr-defined]


def test_protocol_version_read_from_an_undecoded_frame() -> None:
    # PROTOCOL_VERSION 200/100/200, packed by hand: its payload (trailing zeros
    # stripped, as MAVLink 2 does), CRC extra 217
    from pymavlink.generator.mavcrc import x25crc

    payload = bytes([200, 0, 100, 0, 200])
    header = bytes([0xFD, len(payload), 0, 0, 7, 3, 1, 44, 1, 0])
    crc = x25crc(bytearray(header[1:] + payload))
    crc.accumulate([217])
    frame = header + payload + crc.crc.to_bytes(2, "little")
    msg = new_parser(0, 0).decode(bytearray(frame))
    assert msg.get_type() == "UNKNOWN_300"
    pv = protocol_version(msg)
    assert pv is not None and (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)
    bad = bytearray(frame)
    bad[-1] ^= 0xFF
    assert protocol_version(new_parser(0, 0).decode(bad)) is None


def test_report_lines_and_markdown() -> None:
    c = Client(FakeLink([]), 3)  # type: ignore[arg-type]
    r = Rule("x.y", "checks a | b", "because", lambda ctx: ok("saw 1"))
    out = [run_rule(r, Context(c))]
    assert line(out[0]).split() == ["PASS", "x.y", "saw", "1"]
    md = markdown("udpin:0.0.0.0:1", "system 3", out)
    assert "| PASS | `x.y` | checks a \\| b | because | saw 1 |" in md
    assert summary(out) == "1 passed, 0 failed, 0 not applicable"

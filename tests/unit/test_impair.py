"""Link impairment (protocol.impair): seeded drops and delays, pure."""

from __future__ import annotations

import math

import pytest

from protocol.impair import DelayLine, Impairment


def test_a_clean_link_delivers_everything_at_once_in_order() -> None:
    line: DelayLine[int] = DelayLine(Impairment())
    for k in range(100):
        line.push(1.0, k)
    assert line.due(1.0) == list(range(100))
    assert not Impairment().active


def test_loss_drops_about_that_fraction_and_the_seed_repeats_it() -> None:
    runs = []
    for _ in range(2):
        imp = Impairment(loss=0.2, seed=42)
        kept = [k for k in range(20_000) if imp.deliver_at(0.0) is not None]
        runs.append(kept)
        assert imp.dropped + imp.passed == 20_000
        assert 0.18 < imp.dropped / 20_000 < 0.22
    assert runs[0] == runs[1]
    other = Impairment(loss=0.2, seed=43)
    assert [k for k in range(20_000) if other.deliver_at(0.0) is not None] != runs[0]


def test_delay_and_jitter_hold_messages_until_due() -> None:
    line: DelayLine[str] = DelayLine(Impairment(delay_s=0.05, jitter_s=0.01, seed=1))
    line.push(10.0, "a")
    line.push(10.001, "b")
    assert line.due(10.049) == []
    assert len(line) == 2
    got = line.due(10.062)
    assert sorted(got) == ["a", "b"] and len(line) == 0


@pytest.mark.parametrize(
    "kwargs", [{"loss": 1.0}, {"loss": -0.1}, {"delay_s": math.nan}, {"jitter_s": -1.0}]
)
def test_nonsense_settings_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="impairment"):
        Impairment(**kwargs)

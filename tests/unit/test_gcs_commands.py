"""The command protocol, sender side (gcs.commands.CommandTracker), on a fake
clock: retries with confirmation + 1 every timeout, IN_PROGRESS extending the
wait, failure after the retries, late and foreign ACKs ignored."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.commands import CommandTracker
from protocol.mavlink import MAV_RESULT_IN_PROGRESS
from protocol.mavlink import mavlink2 as m

ARM = m.MAV_CMD_COMPONENT_ARM_DISARM


def test_a_command_is_resent_with_confirmation_plus_one_then_fails() -> None:
    tr = CommandTracker(timeout_s=0.5, retries=3)
    cmd = tr.submit(10.0, 2, ARM, (1.0,))
    assert cmd.params == (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) and cmd.confirmation == 0
    assert tr.due(10.4) == []
    for k in (1, 2, 3):
        (again,) = tr.due(10.0 + 0.5 * k)
        assert again is cmd and cmd.confirmation == k and cmd.last_sent_s == 10.0 + 0.5 * k
    assert tr.due(12.0) == [] and tr.failed == [cmd] and tr.idle()


def test_an_ack_settles_the_command_and_a_late_duplicate_is_ignored() -> None:
    tr = CommandTracker()
    cmd = tr.submit(0.0, 1, ARM, (1.0,))
    assert tr.ack(0.1, 1, ARM, m.MAV_RESULT_ACCEPTED) is cmd
    assert cmd.result == m.MAV_RESULT_ACCEPTED and tr.done == [cmd] and tr.idle()
    assert tr.ack(0.2, 1, ARM, m.MAV_RESULT_DENIED) is None  # the retry's late ACK
    assert cmd.result == m.MAV_RESULT_ACCEPTED
    assert tr.ack(0.3, 7, ARM, m.MAV_RESULT_ACCEPTED) is None  # nobody asked vehicle 7


def test_in_progress_extends_the_wait_to_the_in_progress_timeout() -> None:
    tr = CommandTracker(timeout_s=0.5, in_progress_timeout_s=3.0)
    cmd = tr.submit(0.0, 1, m.MAV_CMD_NAV_TAKEOFF, ())
    tr.ack(0.2, 1, m.MAV_CMD_NAV_TAKEOFF, MAV_RESULT_IN_PROGRESS)
    assert cmd.in_progress and cmd.result is None
    assert tr.due(3.1) == []  # 2.9 s after the IN_PROGRESS: still waiting
    (again,) = tr.due(3.2)
    assert again is cmd and cmd.confirmation == 1


def test_a_new_command_of_a_kind_replaces_the_unfinished_one() -> None:
    tr = CommandTracker()
    first = tr.submit(0.0, 1, ARM, (1.0,))
    second = tr.submit(0.1, 1, ARM, (0.0,))
    assert tr.pending[(1, ARM)] is second and first is not second
    assert tr.ack(0.2, 1, ARM, m.MAV_RESULT_ACCEPTED) is second


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 0.3),
            st.sampled_from(["due", "ack", "ack_other", "in_progress"]),
            st.integers(0, 9),
        ),
        max_size=40,
    )
)
def test_every_command_ends_settled_or_failed_exactly_once(
    steps: list[tuple[float, str, int]],
) -> None:
    tr = CommandTracker(timeout_s=0.5, in_progress_timeout_s=3.0, retries=3)
    now = 0.0
    sent = [tr.submit(now, 1, ARM, (1.0,))]
    for dt, what, result in steps:
        now += dt
        if what == "due":
            tr.due(now)
        elif what == "ack":
            tr.ack(now, 1, ARM, result)
        elif what == "in_progress":
            tr.ack(now, 1, ARM, MAV_RESULT_IN_PROGRESS)
        else:
            tr.ack(now, 2, ARM, result)
    tr.due(now + 100.0)
    tr.due(now + 200.0)
    tr.due(now + 300.0)
    tr.due(now + 400.0)
    cmd = sent[0]
    assert (cmd in tr.done) != (cmd in tr.failed)
    assert cmd.confirmation <= 3 and tr.idle()

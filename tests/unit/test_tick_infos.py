"""vehicle_sim.tick_info.merged_infos: a recorded sample shows what happened in any
of the control ticks since the last one (hypothesis over random tick infos)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from vehicle_sim.tick_info import TickInfo, merged_infos

_INFO = st.builds(
    TickInfo,
    st.tuples(*[st.floats(-5.0, 5.0) for _ in range(3)]),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.sampled_from(["", "", "no path", "boxed in"]),
)


_TICKS = st.integers(1, 4).flatmap(  # ticks (oldest first) of n vehicles each
    lambda n: st.lists(st.lists(_INFO, min_size=n, max_size=n), min_size=1, max_size=5)
)


@given(_TICKS)
def test_a_sample_ors_the_flags_of_its_ticks(ticks: list[list[TickInfo]]) -> None:
    merged = merged_infos(ticks)
    assert len(merged) == len(ticks[-1])
    for i, info in enumerate(merged):
        column = [tick[i] for tick in ticks]
        assert info.accel_cmd_enu_mps2 == column[-1].accel_cmd_enu_mps2
        for flag in range(1, 7):  # avoiding .. trapped
            assert info[flag] == any(c[flag] for c in column)
        reasons = [c.trap_reason for c in column if c.trap_reason]
        assert info.trap_reason == (reasons[-1] if reasons else "")

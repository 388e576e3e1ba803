"""What the launcher knows of its ground station (gcs/status.py), how it words
a child's end (swarm_sitl/launch.py), and how a dead station's tlog is picked
up where it stopped (gcs/tlog.py). Fake clocks, files in tmp_path."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")
from gcs.status import STATUS_FILE, StationStatus, StatusFile, read_status, write_status
from gcs.tlog import TlogWriter, whole_records_bytes
from protocol.mavlink import mavlink2, new_parser
from protocol.signing import SignedParser
from swarm_sitl.launch import exit_words, shell_status, when

m = mavlink2


class Clock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_the_status_file_follows_the_phases_and_tells_the_mission_time(tmp_path: Path) -> None:
    mono, wall = Clock(1000.0), Clock(1.7e9)
    path = tmp_path / STATUS_FILE
    sf = StatusFile(path, "realtime", 2.0, 25.0, wall=wall, mono=mono)
    first = read_status(path)
    assert first is not None and first.phase == "starting" and first.pid == os.getpid()
    assert first.mission_time_at(mono.t) is None
    mono.t = 1010.0
    sf.progress(6.0)  # mission time 6 s at x2: the mission began 3 s ago
    got = read_status(path)
    assert got is not None and got.phase == "mission"
    assert got.mission_t0_mono_s == pytest.approx(1007.0)
    assert got.mission_time_at(1012.5) == pytest.approx(11.0)
    mono.t = 1010.01
    sf.progress(6.02)  # within WRITE_PERIOD_S: not written
    assert read_status(path) == got
    mono.t = 1010.6
    sf.progress(8.2)
    assert read_status(path).mission_t_s == pytest.approx(8.2)  # type: ignore[union-attr]
    sf.phase("results")
    sf.phase("done", results_written=True)
    done = read_status(path)
    assert done is not None and done.phase == "done" and done.results_written
    sf.phase("keep-open")
    assert read_status(path).results_written  # type: ignore[union-attr]
    assert sorted(p.name for p in tmp_path.iterdir()) == [STATUS_FILE]  # no temporary left


def test_lockstep_status_has_no_wall_clock_anchor(tmp_path: Path) -> None:
    path = tmp_path / STATUS_FILE
    sf = StatusFile(path, "lockstep", 1.0, 10.0, mono=Clock(5.0))
    sf.progress(3.0)
    got = read_status(path)
    assert got is not None and got.mission_t0_mono_s is None
    assert got.mission_time_at(1e9) == 3.0  # the last one reported


@pytest.mark.parametrize(
    "text",
    [
        "",
        "{",
        "[]",
        '{"pid": 1}',
        json.dumps(
            {
                **json.loads('{"pid": 1, "phase": "flying", "clock": "realtime"}'),
                "speed": 1,
                "duration_s": 1,
            }
        ),
        '{"pid": 1, "phase": "mission", "clock": "realtime", "speed": NaN, "duration_s": 1}',
        '{"pid": 1, "phase": "done", "clock": "realtime", "speed": 1, "duration_s": 1, "results_written": "yes"}',
        '{"pid": 1, "phase": "done", "clock": "realtime", "speed": 1, "duration_s": 1, "extra": 0}',
    ],
)
def test_a_status_that_is_not_one_reads_as_none(tmp_path: Path, text: str) -> None:
    path = tmp_path / STATUS_FILE
    path.write_text(text)
    assert read_status(path) is None
    assert read_status(tmp_path / "absent.json") is None


def _status(**kw: object) -> StationStatus:
    base = {"pid": 1, "phase": "mission", "clock": "realtime", "speed": 1.0, "duration_s": 25.0}
    return StationStatus(**{**base, **kw})  # type: ignore[arg-type]


def test_when_words_the_moment_in_mission_terms() -> None:
    assert when(None, 25.0, 0.0) == "before the mission started"
    assert when(_status(phase="starting"), 25.0, 0.0) == "before the mission started"
    live = _status(mission_t_s=12.0, mission_t0_mono_s=100.0)
    assert when(live, 25.0, 112.34) == "at mission t = 12.3 s"
    assert "while landing (mission t = 27.0 s)" in when(live, 25.0, 127.0)
    lock = _status(clock="lockstep", mission_t_s=12.0)
    assert when(lock, 25.0, 1e9) == "at mission t = 12.0 s (its last report)"
    assert when(_status(phase="results"), 25.0, 0.0) == "while the results were written"
    assert when(_status(phase="done"), 25.0, 0.0) == "after the results were written"


def test_exit_words_and_shell_status() -> None:
    assert exit_words(-signal.SIGKILL) == "killed by SIGKILL"
    assert exit_words(-signal.SIGSEGV) == "killed by SIGSEGV"
    assert exit_words(1) == "exited with status 1"
    assert exit_words(-99) == "killed by signal 99"
    assert shell_status(-signal.SIGKILL) == 137 and shell_status(3) == 3


def _frames(n: int, signed: bool) -> list[bytes]:
    tx = SignedParser(bytes(range(32)), 3, 1, lambda: 1.7e9) if signed else new_parser(3, 1)
    out = []
    for i in range(n):
        msg = (
            m.MAVLink_heartbeat_message(2, 12, 1, i, 4, 3)
            if i % 2
            else m.MAVLink_statustext_message(4, b"Leader lost: holding" + bytes([65 + i % 26]))
        )
        out.append(bytes(msg.pack(tx)))
    return out


def _tlog(frames: list[bytes]) -> bytes:
    return b"".join(
        (1_700_000_000_000_000 + i).to_bytes(8, "big") + f for i, f in enumerate(frames)
    )


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 12), signed=st.booleans(), data=st.data())
def test_whole_records_are_found_and_a_cut_last_one_is_not(
    n: int, signed: bool, data: st.DataObject
) -> None:
    raw = _tlog(_frames(n, signed))
    assert whole_records_bytes(raw) == len(raw)
    last = len(_tlog(_frames(n - 1, signed))) if n > 1 else 0
    cut = data.draw(st.integers(last, len(raw) - 1))
    assert whole_records_bytes(raw[:cut]) == last


def test_a_writer_on_a_dead_stations_log_drops_its_cut_record_and_appends(tmp_path: Path) -> None:
    from pymavlink import mavutil

    frames = _frames(6, signed=True)
    whole = _tlog(frames[:5])
    path = tmp_path / "vehicle-3.tlog"
    path.write_bytes(whole + _tlog(frames[5:])[:-7])  # killed mid-record
    w = TlogWriter(path)
    w.write(1_800_000_000_000_000, frames[0], 0.0)
    w.close()
    assert path.read_bytes() == whole + (1_800_000_000_000_000).to_bytes(8, "big") + frames[0]
    log = mavutil.mavlink_connection(str(path))
    kinds = []
    while (msg := log.recv_match()) is not None:
        kinds.append(msg.get_type())
    assert kinds == ["STATUSTEXT", "HEARTBEAT"] * 2 + ["STATUSTEXT", "STATUSTEXT"]


def test_a_file_that_is_no_tlog_is_not_cut(tmp_path: Path) -> None:
    path = tmp_path / "notes.tlog"
    text = b"these are notes, not a log " * 40
    path.write_bytes(text)
    TlogWriter(path).close()
    assert path.read_bytes() == text


def test_write_status_is_one_rename(tmp_path: Path) -> None:
    path = tmp_path / STATUS_FILE
    write_status(path, _status())
    write_status(path, _status(phase="done", results_written=True))
    assert read_status(path) == _status(phase="done", results_written=True)
    assert [p.name for p in tmp_path.iterdir()] == [STATUS_FILE]

"""Telemetry logs in the .tlog format of MAVProxy and QGroundControl: each record is
a big-endian uint64 of microseconds since the Unix epoch followed by the raw
MAVLink frame. pymavlink's `mavutil.mavlink_connection(path)` and
`mavlogdump.py` read it. Flushed at least once a second, so a killed ground
station loses at most the last second."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

FLUSH_EVERY_S = 0.5


class TlogWriter:
    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._f: BinaryIO = path.open("ab")
        self._last_flush_s = -1e9
        self.records = 0

    def write(self, stamp_us: int, frame: bytes, now_s: float) -> None:
        self._f.write(struct.pack(">Q", stamp_us) + frame)
        self.records += 1
        if now_s - self._last_flush_s >= FLUSH_EVERY_S:
            self.flush(now_s)

    def flush(self, now_s: float) -> None:
        self._f.flush()
        self._last_flush_s = now_s

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()

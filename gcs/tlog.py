"""Telemetry logs in the .tlog format of MAVProxy and QGroundControl: each record is
a big-endian uint64 of microseconds since the Unix epoch followed by the raw
MAVLink frame. pymavlink's `mavutil.mavlink_connection(path)` and
`mavlogdump.py` read it. Flushed at least once a second, so a killed ground
station loses at most the last second. A writer opened on an existing log
appends to it, after cutting off an unfinished last record (a station killed
mid-write; a longer run of bytes that are no records is left alone): the launcher goes on with a dead station's logs that way."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

FLUSH_EVERY_S = 0.5
STAMP_BYTES = 8
MAVLINK1_MAGIC, MAVLINK2_MAGIC = 0xFE, 0xFD
SIGNATURE_BYTES = 13
MAX_RECORD_BYTES = STAMP_BYTES + 12 + 255 + SIGNATURE_BYTES


def whole_records_bytes(data: bytes) -> int:
    """How many leading bytes of a tlog are whole records (stamp + one frame)."""
    i = 0
    while i + STAMP_BYTES + 2 <= len(data):
        magic, payload = data[i + STAMP_BYTES], data[i + STAMP_BYTES + 1]
        if magic == MAVLINK2_MAGIC:
            if i + STAMP_BYTES + 3 > len(data):
                break
            signed = data[i + STAMP_BYTES + 2] & 0x01
            size = 12 + payload + (SIGNATURE_BYTES if signed else 0)
        elif magic == MAVLINK1_MAGIC:
            size = 8 + payload
        else:
            break  # not a record: nothing after this point is trusted
        if i + STAMP_BYTES + size > len(data):
            break
        i += STAMP_BYTES + size
    return i


class TlogWriter:
    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        if path.exists():
            with path.open("r+b") as f:
                data = f.read()
                whole = whole_records_bytes(data)
                if len(data) - whole < MAX_RECORD_BYTES:  # an unfinished last record
                    f.truncate(whole)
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

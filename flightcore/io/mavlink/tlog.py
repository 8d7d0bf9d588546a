"""The .tlog: the GCS link's traffic as pymavlink's mavlogdump and MAVProxy read it, capped in size.

Each frame (or received datagram) is preceded by the wall-clock time of its passing as a big-endian uint64 of
microseconds. Buffered, flushed about once a second. A log that reaches `max_bytes` stops growing: what would have
been written is counted in `dropped` (frames) — a flood must not fill the disk (the face says so once).
"""

from __future__ import annotations

import struct
import time

MAX_BYTES = 512 * 1024 * 1024  # default cap: hours of a normal GCS link, minutes of a flood
_STAMP = struct.Struct(">Q")


class Tlog:
    def __init__(self, path, max_bytes: int = MAX_BYTES):
        self.path = path
        self.max_bytes = int(max_bytes)
        self._f = open(path, "ab", buffering=1 << 16)
        self.written = self._f.tell()  # bytes in the file (an appended log counts what it held)
        self.dropped = 0  # frames not written because the log was full
        self._last_flush = time.monotonic()

    @property
    def full(self) -> bool:
        return self.dropped > 0

    def write(self, frame: bytes) -> None:
        size = _STAMP.size + len(frame)
        if self.written + size > self.max_bytes:
            self.dropped += 1
            return
        self._f.write(_STAMP.pack(int(time.time() * 1e6)) + frame)
        self.written += size
        now = time.monotonic()
        if now - self._last_flush > 1.0:
            self._f.flush()
            self._last_flush = now

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

"""Log download over MAVLink, as PX4's src/modules/mavlink/mavlink_log_handler.cpp serves it: LOG_REQUEST_LIST →
LOG_ENTRY each, LOG_REQUEST_DATA → LOG_DATA in 90-byte pieces, LOG_REQUEST_END, LOG_ERASE. QGroundControl's log
download and MAVSDK's log_files use exactly this.

What PX4 does, and so this does (docs/mavlink.md, "Logs"):
- The list is taken when a LOG_REQUEST_LIST with start 0 comes (a later one with start > 0 re-sends entries of the
  same list: a client filling gaps). Ids count from 0 (PX4; ArduPilot and the spec's examples from 1: MAVSDK and
  QGroundControl take both). An empty directory answers one LOG_ENTRY with num_logs 0.
- The logs are the `.ulg` files in the dated directories of the log directory (PX4's log/YYYY-MM-DD/HH_MM_SS.ulg),
  oldest first (PX4 lists in readdir's order); time_utc is the file's modification time, size its size at listing.
- LOG_REQUEST_DATA sends min(count, size − ofs) bytes from ofs; the last piece (or the only one, for an offset at or
  past the end) has count < 90 — 0 at the end of the file. An id that is not in the list, or a request before any
  list, gets no LOG_DATA (PX4 answers nothing); this vehicle also says why in a STATUSTEXT.
- LOG_ERASE deletes every log (PX4 does it armed or not), except the one the vehicle is writing now.
- Only names from the list taken by scanning the log directory are ever opened — never a path from the wire — and
  symbolic links are not followed, so no id reaches a file outside the log directory.

The sending is paced: `service(deadline_ns)` sends at most PIECES_PER_SERVICE pieces, and none past the deadline
of the loop's link budget (flightcore.io.loop.LinkBudget), from a block read ahead (one read per BLOCK bytes), so a
download costs the vehicle no overruns beyond its idle rate (bench/bench_log_download.py measures it).
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import common as M

from flightproto.statustext import Severity

PIECE = 90  # LOG_DATA's data field
BLOCK = 64 * 1024  # read ahead from the file at a time
SUFFIX = ".ulg"
MAX_ENTRIES = 0xFFFF  # LOG_ENTRY's id is a uint16
UNTIMED_PIECES = 16  # a service without a deadline (in-process tests) sends at most this many LOG_DATA
# At most this many LOG_DATA a service (the face serves every tick while a download goes on), not as many as the
# link budget holds: filling the budget left the wall-clock loop too little headroom, its overruns going from 16 to
# 108 a minute (6 a service: 16 → 106); at 3 they stay at the idle rate (bench/bench_log_download.py, a quiet host:
# 52 idle, 43.5 downloading), and 3 × 90 B a tick is 268 kB/s at --speed 1.
PIECES_PER_SERVICE = 3


_LOG_DATA_HEAD = struct.Struct("<IHB")  # LOG_DATA's ofs, id, count; its 90 data bytes follow


class _LogData(M.MAVLink_log_data_message):
    """LOG_DATA packed from its bytes as they are (pymavlink's pack takes the 90 bytes as 90 arguments): the same
    frame, a third cheaper; numbering, signing and sending stay the link's."""

    def __init__(self, log_id: int, ofs: int, count: int, data: bytes):
        super().__init__(log_id, ofs, count, data)
        self._raw = data

    def pack(self, mav, force_mavlink1=False):
        return self._pack(mav, self.crc_extra, _LOG_DATA_HEAD.pack(self.ofs, self.id, self.count) + self._raw,
                          force_mavlink1=force_mavlink1)


def list_logs(log_dir: Path) -> list[tuple[Path, int, int]]:
    """(path, size, mtime) of every .ulg in a dated directory of log_dir, oldest first; links not followed."""
    out = []
    try:
        days = sorted(os.scandir(log_dir), key=lambda e: e.name)
    except OSError:
        return out
    for day in days:
        if not day.is_dir(follow_symlinks=False) or day.name.startswith("."):
            continue
        try:
            files = sorted(os.scandir(day.path), key=lambda e: e.name)
        except OSError:
            continue
        for f in files:
            if f.name.endswith(SUFFIX) and f.is_file(follow_symlinks=False):
                st = f.stat(follow_symlinks=False)
                out.append((Path(f.path), st.st_size, int(st.st_mtime)))
    return out[:MAX_ENTRIES]


class LogDownload:
    def __init__(self, log_dir: Path | None, say: Callable[[str, Severity], None],
                 writing: Callable[[], Path | None] = lambda: None):
        """`log_dir`: where the .ulg files are (None: no logs); `say`: STATUSTEXT; `writing`: the .ulg being
        written now (LOG_ERASE keeps it)."""
        self.log_dir, self.say, self.writing = log_dir, say, writing
        self.entries: list[tuple[Path, int, int]] | None = None  # the list taken; None: inactive
        self._link = None  # where the entries / data go (the requester's link)
        self._next = self._last = 0  # listing: the next and the last entry to send
        self._listing = False
        self._sending = False
        self._id = -1  # the log being sent
        self._fd: int | None = None
        self._ofs = 0
        self._remaining = 0
        self._block = b""
        self._block_ofs = 0
        self.sent_bytes = 0  # LOG_DATA bytes sent, since start

    @property
    def busy(self) -> bool:
        return self._listing or self._sending

    def handle(self, link, msg) -> None:
        """The router's handler for LOG_REQUEST_LIST, LOG_REQUEST_DATA, LOG_REQUEST_END and LOG_ERASE."""
        kind = msg.get_type()
        if kind == "LOG_REQUEST_LIST":
            self._request_list(link, msg)
        elif kind == "LOG_REQUEST_DATA":
            self._request_data(link, msg)
        elif kind == "LOG_REQUEST_END":
            self._end()
        elif kind == "LOG_ERASE":
            self._erase()

    # --- requests ----------------------------------------------------------------------------------------

    def _request_list(self, link, msg) -> None:
        if self.entries is None or msg.start == 0:  # a new request: scan again (PX4: start 0)
            self._end()
            self.entries = list_logs(self.log_dir) if self.log_dir is not None else []
        n = len(self.entries)
        self._next = min(msg.start, n - 1) if n else 0
        self._last = min(msg.end, n - 1) if n else 0
        self._sending, self._listing, self._link = False, True, link

    def _request_data(self, link, msg) -> None:
        if self.entries is None:
            self.say("log download: no log list requested yet (LOG_REQUEST_LIST first)", Severity.WARNING)
            return
        if msg.id >= len(self.entries):
            self.say(f"log download: no log {msg.id} (there are {len(self.entries)}, from id 0)", Severity.WARNING)
            return
        self._listing = False
        if msg.id != self._id or self._fd is None:
            self._close_file()
            try:
                self._fd = os.open(self.entries[msg.id][0], os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW)
            except OSError as e:
                self.say(f"log download: log {msg.id} cannot be read ({e.strerror})", Severity.WARNING)
                return
            self._id = msg.id
        size = self.entries[msg.id][1]
        self._ofs = msg.ofs
        self._remaining = min(max(size - msg.ofs, 0), msg.count)
        self._sending, self._link = True, link

    def _end(self) -> None:
        self._listing = self._sending = False
        self._close_file()
        self.entries, self._id = None, -1

    def _erase(self) -> None:
        self._end()
        if self.log_dir is None:
            return
        keep = self.writing()
        erased = kept = 0
        for path, _, _ in list_logs(self.log_dir):
            if keep is not None and path == Path(keep):
                kept += 1
                continue
            try:
                path.unlink()
                erased += 1
            except OSError:
                continue
            try:
                path.parent.rmdir()  # the day's directory, once empty
            except OSError:
                pass
        self.say(f"logs erased: {erased}" + (" (the log being written kept)" if kept else ""), Severity.INFO)

    def _close_file(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
        self._fd, self._block, self._block_ofs = None, b"", 0

    def close(self) -> None:
        self._end()

    # --- sending, between ticks ------------------------------------------------------------------------------

    def service(self, deadline_ns: int | None = None) -> None:
        """Send what is due until `deadline_ns` (time.perf_counter_ns); at least one message."""
        perf = time.perf_counter_ns
        link = self._link
        while self._listing:
            self._send_entry(link)
            if deadline_ns is not None and perf() >= deadline_ns:
                return
        n = 0
        while self._sending:
            piece = self._piece(min(self._remaining, PIECE))
            count = len(piece)
            link.send(_LogData(self._id, self._ofs, count, piece.ljust(PIECE, b"\0")))
            self.sent_bytes += count
            self._ofs += count
            self._remaining -= count
            if count < PIECE or self._remaining == 0:
                self._sending = False  # PX4: done with this request
            n += 1
            if deadline_ns is None:
                if n >= UNTIMED_PIECES:
                    return
            elif n >= PIECES_PER_SERVICE or perf() >= deadline_ns:
                return

    def _send_entry(self, link) -> None:
        entries = self.entries or []
        if entries:
            _, size, mtime = entries[self._next]
        else:
            size = mtime = 0
        link.send(link.mav.log_entry_encode(self._next, len(entries), self._last, mtime, size))
        if self._next >= self._last:
            self._listing = False
        else:
            self._next += 1

    def _piece(self, n: int) -> bytes:
        """n bytes from the log at self._ofs (fewer at its end), from the block read ahead."""
        if n <= 0:
            return b""
        start = self._ofs - self._block_ofs
        if start < 0 or start + n > len(self._block):
            try:
                self._block = os.pread(self._fd, max(BLOCK, n), self._ofs)
            except OSError:
                self._block = b""
            self._block_ofs, start = self._ofs, 0
        return self._block[start:start + n]

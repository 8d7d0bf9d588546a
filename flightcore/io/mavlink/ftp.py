"""MAVLink FTP (FILE_TRANSFER_PROTOCOL), read-only, as PX4 serves it (src/modules/mavlink/mavlink_ftp.cpp/.h,
mavlink_ftp_param.cpp): sessions, OpenFileRO, ReadFile, BurstReadFile, ListDirectory(WithTime), CalcFileCRC32,
TerminateSession, ResetSessions; every other opcode a NAK with PX4's error code.

The served tree (docs/mavlink.md, "MAVLink FTP and component metadata"):

    /                  the vehicle's data directory (flightproto.paths.data_dir), without its signing key
    /etc/extras/       the component metadata files (flightcore.io.mavlink.metadata), built in memory
    @MAV_LOG/          the log directory (PX4's virtual prefix for it)
    @PARAM/param.pck   every parameter and its value (flightcore.io.mavlink.parampck)

A path is taken from the tree's root whether or not it starts with "/" (PX4 prefixes its root directory). A ".."
component is refused with FileProtected, as PX4's _validatePath refuses it; so is whatever resolves (through a
symlink) outside its base directory, and the signing key. Nothing is written: every write, create, remove, rename
or truncate is FileProtected (PX4 allows them inside its storage directory; here the data directory holds the
signing key and the parameters, which have their own protocols) — those refusals and the path refusals are said
once more as a STATUSTEXT.

Sessions as PX4's (3, each its client's: sysid and compid), except that an Open takes the session id the client
put in it when no open session has it (ArduPilot's way, and MAVProxy's expectation: it reads with its own id);
a client that takes the id from the ACK, as PX4 wants, gets the same. Sessions idle for 30 s are closed.

Bursts go out between ticks within the link budget: at most BURST_FRAMES_PER_SERVICE frames per service of the
face, fewer once the service's deadline has passed (at least one); a burst ends at the end of the file (NAK EOF,
burst_complete) or, as PX4's, after 35000 bytes at the end of a service (burst_complete: the client asks again).
A CRC of a large file is computed a slice per service, so no service stalls on a 10 MB log.
"""

from __future__ import annotations

import os
import stat
import struct
import time
from collections.abc import Callable
from pathlib import Path

from flightcore.io.mavlink import parampck
from flightcore.io.mavlink.metadata import mavlink_crc32
from flightproto.statustext import Severity

# Opcodes (MAVLink's FTP spec; PX4's Opcode enum).
NONE, TERMINATE, RESET, LIST, OPEN_RO, READ, CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME, \
    CRC32, BURST, LIST_WITH_TIME = range(17)
ACK, NAK = 128, 129
WRITES = frozenset({CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME})
# NAK error codes (PayloadHeader.data[0]).
ERR_FAIL, ERR_FAIL_ERRNO, ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS, ERR_EOF, \
    ERR_UNKNOWN_COMMAND, ERR_FILE_EXISTS, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = range(1, 11)

HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
PAYLOAD_LEN = 251
MAX_DATA = PAYLOAD_LEN - HEADER.size  # 239
MAX_SESSIONS = 3  # PX4's kMaxSessions
SESSION_IDLE_S = 30.0  # PX4 closes every session after 30 s without a request
# ≈ 40 µs each (read, encode, pack, send): 4 a service keep a burst at ≈ 160 µs of the 600 µs a service may take, so
# a tick with a burst stays under 1 ms on a busy host (8 made overruns there); ≈ 240 kB/s at --speed 1.
BURST_FRAMES_PER_SERVICE = 4
BURST_CHUNK_BYTES = 35000  # PX4's burst chunk ("determined empirical")
CRC_SLICE_BYTES = 1 << 18  # a CRC's work per service (≈ 0.1 ms)
MAV_LOG = "@MAV_LOG"


class _Refused(Exception):
    def __init__(self, code: int, errno_: int = 0, text: str = ""):
        super().__init__(code)
        self.code, self.errno, self.text = code, errno_, text


class _Session:
    __slots__ = ("id", "owner", "link", "size", "read", "close", "streaming", "stream_offset", "stream_seq",
                 "stream_size", "chunk")

    def __init__(self, sid, owner, link, size, read, close):
        self.id, self.owner, self.link, self.size, self.read, self.close = sid, owner, link, size, read, close
        self.streaming, self.stream_offset, self.stream_seq, self.stream_size, self.chunk = False, 0, 0, 0, 0


def _file_reader(path: Path):
    f = open(path, "rb")  # noqa: SIM115  (the session owns it until it closes)

    def read(offset: int, n: int) -> bytes:
        f.seek(offset)
        return f.read(n)

    return read, f.close


def _bytes_reader(data: bytes):
    return (lambda offset, n: data[offset:offset + n]), (lambda: None)


class FtpServer:
    def __init__(self, root: Path, log_dir: Path, files: dict[tuple, Callable[[], bytes]], hidden=(),
                 param_pck: Callable[[str], bytes | None] = lambda path: None,
                 say: Callable[[str, int], None] = lambda text, severity: None,
                 clock: Callable[[], float] = time.monotonic):
        """`root`, `log_dir`: the directories served as / and @MAV_LOG; `files`: virtual files by path parts;
        `hidden`: paths never served (the signing key); `param_pck(path)`: the bytes of @PARAM/param.pck?... or
        None where it cannot be opened; `say(text, severity)`: a STATUSTEXT; `clock`: the idle timeout's (s)."""
        self.root, self.log_dir = Path(root), Path(log_dir)
        self.files = files
        self.dirs = {parts[:i] for parts in files for i in range(1, len(parts))}
        self.hidden = [Path(h) for h in hidden]
        self.param_pck, self.say, self.clock = param_pck, say, clock
        self.sessions: list[_Session] = []
        self._next_id = 0
        self._last_reply = None  # (request seq, sender, link, message): resent when the request comes again
        self._last_request_s = 0.0
        self._crc = None  # the CRC of a file being computed: [link, sender, header, read, close, size, done, crc]
        self._burst_cursor = 0
        self.refused = 0  # requests answered with a NAK

    @property
    def busy(self) -> bool:
        """A session open or a CRC going on: `service` has work (the face calls it only then)."""
        return bool(self.sessions) or self._crc is not None

    # --- the router's handler ------------------------------------------------------------------------------

    def handle(self, link, msg) -> None:
        """FILE_TRANSFER_PROTOCOL: one ACK or NAK (a burst's frames follow from `service`)."""
        raw = bytes(msg.payload).ljust(PAYLOAD_LEN, b"\0")
        seq, session, opcode, size, _req, _burst, _pad, offset = HEADER.unpack_from(raw)
        if opcode >= ACK:  # an ACK or NAK is a reply, never a request
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        self._last_request_s = self.clock()
        last = self._last_reply
        if last is not None and (seq + 1) % 65536 == last[0] and last[1] == sender:
            link.send(last[3])  # our answer was lost and the request resent: the same answer (PX4)
            return
        header = [seq, session, opcode, size, offset]
        try:
            if size > MAX_DATA:
                raise _Refused(ERR_INVALID_DATA_SIZE)
            data = raw[HEADER.size:HEADER.size + size]
            reply = self._dispatch(link, sender, header, data)
        except _Refused as r:
            self.refused += 1
            reply = bytes([r.code, r.errno]) if r.code == ERR_FAIL_ERRNO else bytes([r.code])
            header[2] = (opcode, NAK)
            if r.text:
                self.say(r.text, Severity.WARNING)
        if reply is None:  # a burst: its frames are the answer
            return
        self._reply(link, sender, header, reply)

    def _dispatch(self, link, sender, header, data: bytes) -> bytes | None:
        opcode, sid = header[2], header[1]
        session = self._find(sid, sender)
        if opcode == NONE:
            return b""
        if opcode == TERMINATE:
            self._close(self._need(session))
            return b""
        if opcode == RESET:
            for s in list(self.sessions):
                self._close(s)
            return b""
        if opcode in (LIST, LIST_WITH_TIME):
            return self._list(_path(data), header[4], opcode == LIST_WITH_TIME)
        if opcode == OPEN_RO:
            return self._open(link, sender, header, _path(data))
        if opcode == READ:
            s = self._need(session)
            out = s.read(header[4], min(header[3] or MAX_DATA, s.size - header[4])) if header[4] < s.size else b""
            if not out:
                raise _Refused(ERR_EOF)
            return out
        if opcode == BURST:
            s = self._need(session)
            s.streaming, s.stream_offset, s.stream_seq = True, header[4], (header[0] + 1) % 65536
            s.stream_size, s.chunk = min(header[3], MAX_DATA) or MAX_DATA, 0
            return None
        if opcode == CRC32:
            return self._crc32(link, sender, header, _path(data))
        if opcode == WRITE:
            self._need(session)
        if opcode in WRITES:
            raise _Refused(ERR_FILE_PROTECTED, text="FTP: writes are refused (the vehicle's files are read-only)")
        raise _Refused(ERR_UNKNOWN_COMMAND)

    def _reply(self, link, sender, header, data: bytes) -> None:
        """The answer to a request: its header with seq + 1 and ACK (or NAK: header[2] is (opcode, NAK))."""
        seq, sid, opcode, _size, offset = header
        req_opcode, kind = opcode if isinstance(opcode, tuple) else (opcode, ACK)
        payload = HEADER.pack((seq + 1) % 65536, sid, kind, len(data), req_opcode, 0, 0, offset) + data
        msg = link.mav.file_transfer_protocol_encode(0, sender[0], sender[1], payload.ljust(PAYLOAD_LEN, b"\0"))
        if len(data) <= 4 and not (kind == NAK and data[:1] == bytes([ERR_NO_SESSIONS])):
            self._last_reply = ((seq + 1) % 65536, sender, link, msg)  # small answers only, as PX4 keeps them
        else:
            self._last_reply = None
        link.send(msg)

    # --- sessions ------------------------------------------------------------------------------------------

    def _find(self, sid: int, sender) -> _Session | None:
        return next((s for s in self.sessions if s.id == sid and s.owner == sender), None)

    @staticmethod
    def _need(session: _Session | None) -> _Session:
        if session is None:
            raise _Refused(ERR_INVALID_SESSION)
        return session

    def _close(self, s: _Session) -> None:
        s.close()
        self.sessions.remove(s)
        self._last_reply = None

    def _open(self, link, sender, header, path: str) -> bytes:
        if len(self.sessions) >= MAX_SESSIONS:
            raise _Refused(ERR_NO_SESSIONS)
        if parampck.is_param_path(path):
            data = self.param_pck(path)
            if data is None:
                raise _Refused(ERR_FAIL_ERRNO, 22)  # EINVAL, as PX4's ParamPckFile::open refusal
            read, close = _bytes_reader(data)
            size = len(data)
        else:
            kind, target = self._resolve(path)
            if kind in ("dir", "vdir", "root"):
                raise _Refused(ERR_FILE_NOT_FOUND)  # no file there (PX4 would open the directory and fail to read it)
            if kind == "virtual":
                data = target()
                read, close, size = *_bytes_reader(data), len(data)
            else:
                try:
                    size = min(target.stat().st_size, 0xFFFFFFFF)
                    read, close = _file_reader(target)
                except OSError as e:
                    raise _Refused(ERR_FAIL_ERRNO, (e.errno or 5) & 0xFF) from None
        wanted = header[1]  # the client's own id where it is free (ArduPilot, MAVProxy), else the next free one
        if any(s.id == wanted for s in self.sessions):
            wanted = self._next_id
            while any(s.id == wanted for s in self.sessions):
                wanted = (wanted + 1) % 256
            self._next_id = (wanted + 1) % 256
        self.sessions.append(_Session(wanted, sender, link, size, read, close))
        header[1] = wanted
        return struct.pack("<I", size)

    # --- paths ---------------------------------------------------------------------------------------------

    def _resolve(self, path: str):
        """→ ("virtual", getter) | ("vdir", parts) | ("file", Path) | ("dir", Path) | ("root", None); raises
        _Refused FileProtected for what lies outside the tree, FileNotFound for what is not there."""
        base, rest = self.root, path
        if path == MAV_LOG or path.startswith(MAV_LOG + "/"):
            base, rest = self.log_dir, path[len(MAV_LOG):]
        parts = tuple(p for p in rest.split("/") if p not in ("", "."))
        if ".." in parts:
            raise _Refused(ERR_FILE_PROTECTED, text=f"FTP: {_shown(path)} refused: '..' leaves the served tree")
        if base is self.root and parts in self.files:
            return "virtual", self.files[parts]
        if base is self.root and parts in self.dirs:
            return "vdir", parts
        try:
            base_real = base.resolve(strict=True)
            real = (base / Path(*parts)).resolve(strict=True) if parts else base_real
        except (OSError, RuntimeError):  # missing, a symlink loop, a name the file system refuses
            if not parts and base is self.root:
                return "root", None  # no data directory yet: the virtual files are still there
            raise _Refused(ERR_FILE_NOT_FOUND) from None
        if (real != base_real and base_real not in real.parents) or any(_same(real, h) for h in self.hidden):
            raise _Refused(ERR_FILE_PROTECTED, text=f"FTP: {_shown(path)} refused: outside the served tree")
        if real.is_dir():
            return "dir", real
        if real.is_file():
            return "file", real
        raise _Refused(ERR_FILE_NOT_FOUND)

    def _entries(self, path: str) -> list[tuple[str, str, int, int]]:
        """A directory's entries, sorted: (kind D/F, name, size, mtime); the virtual ones first where a real one
        has the same name."""
        kind, target = self._resolve(path)
        if kind in ("virtual", "file"):
            raise _Refused(ERR_FILE_NOT_FOUND)  # not a directory (PX4: opendir fails)
        in_log = path == MAV_LOG or path.startswith(MAV_LOG + "/")
        vparts = target if kind == "vdir" else () if kind == "root" or (
            not in_log and target == self._root_real()) else None
        out: dict[str, tuple] = {}
        if vparts is not None:
            for parts in (*self.files, *self.dirs):
                if len(parts) == len(vparts) + 1 and parts[:-1] == vparts:
                    size = len(self.files[parts]()) if parts in self.files else 0
                    out[parts[-1]] = ("F" if parts in self.files else "D", parts[-1], size, 0)
        if kind == "dir":
            base_real = (self.log_dir if in_log else self.root).resolve()
            for entry in os.scandir(target):
                if entry.name in out:
                    continue
                try:
                    real = Path(entry.path).resolve(strict=True)
                    st = real.stat()
                except (OSError, RuntimeError):
                    continue
                if (real != base_real and base_real not in real.parents) or any(_same(real, h) for h in self.hidden):
                    continue  # a symlink out of the tree, or the key: not listed
                if stat.S_ISDIR(st.st_mode):
                    out[entry.name] = ("D", entry.name, 0, int(st.st_mtime))
                elif stat.S_ISREG(st.st_mode):
                    out[entry.name] = ("F", entry.name, min(st.st_size, 0xFFFFFFFF), int(st.st_mtime))
        return [out[k] for k in sorted(out)]

    def _root_real(self):
        try:
            return self.root.resolve(strict=True)
        except (OSError, RuntimeError):
            return None

    def _list(self, path: str, offset: int, with_time: bool) -> bytes:
        out = bytearray()
        for kind, name, size, mtime in self._entries(path)[offset:]:
            if with_time:
                text = f"{kind}{name}\t{size}\t{mtime}"
            else:
                text = f"{kind}{name}\t{size}" if kind == "F" else f"{kind}{name}"
            entry = text.encode("utf-8", "replace") + b"\0"
            if len(out) + len(entry) > MAX_DATA:
                break
            out += entry
        if not out:
            raise _Refused(ERR_EOF)
        return bytes(out)

    # --- CRC -----------------------------------------------------------------------------------------------

    def _crc32(self, link, sender, header, path: str) -> bytes | None:
        kind, target = self._resolve(path)
        if kind == "virtual":
            return struct.pack("<I", mavlink_crc32(target()))
        if kind != "file":
            raise _Refused(ERR_FILE_NOT_FOUND)  # a directory has no CRC
        if self._crc is not None:
            raise _Refused(ERR_FAIL)  # one at a time
        try:
            read, close = _file_reader(target)
            size = target.stat().st_size
        except OSError as e:
            raise _Refused(ERR_FAIL_ERRNO, (e.errno or 5) & 0xFF) from None
        self._crc = [link, sender, list(header), read, close, size, 0, 0]
        self._crc_step(None)
        return None

    def _crc_step(self, deadline_ns: int | None) -> None:
        job = self._crc
        link, sender, header, read, close, size, done, crc = job
        chunk = b"-"
        while done < size:
            chunk = read(done, CRC_SLICE_BYTES)
            if not chunk:
                break
            crc, done = mavlink_crc32(chunk, crc), done + len(chunk)
            if deadline_ns is None or time.perf_counter_ns() >= deadline_ns:
                break
        job[6], job[7] = done, crc
        if done >= size or not chunk:
            close()
            self._crc = None
            self._reply(link, sender, header, struct.pack("<I", crc))

    # --- between ticks -------------------------------------------------------------------------------------

    def service(self, deadline_ns: int | None = None) -> None:
        """The bursts' next frames, a slice of a CRC, and the idle timeout; nothing at all while idle."""
        if not self.sessions and self._crc is None:
            return
        if self.sessions and self.clock() - self._last_request_s > SESSION_IDLE_S:
            for s in list(self.sessions):
                self._close(s)
        if self._crc is not None:
            self._crc_step(deadline_ns)
        for n in range(BURST_FRAMES_PER_SERVICE):
            streaming = [s for s in self.sessions if s.streaming]
            if not streaming:
                return
            s = streaming[self._burst_cursor % len(streaming)]
            self._burst_cursor += 1
            last = n == BURST_FRAMES_PER_SERVICE - 1 or (
                deadline_ns is not None and time.perf_counter_ns() >= deadline_ns)
            self._burst_frame(s, last)
            if last:
                return

    def _burst_frame(self, s: _Session, last: bool) -> None:
        self._last_request_s = self.clock()  # a burst is activity (PX4: no idle close under a long one)
        left = s.size - s.stream_offset  # the size told at the open, though the file (a log) grows
        data = s.read(s.stream_offset, min(s.stream_size, left)) if left > 0 else b""
        header = [(s.stream_seq - 1) % 65536, s.id, BURST, 0, s.stream_offset]
        s.stream_seq = (s.stream_seq + 1) % 65536
        if not data:  # the end of the file ends the burst (PX4: NAK EOF, burst_complete)
            s.streaming = False
            header[2] = (BURST, NAK)
            self._send_frame(s, header, bytes([ERR_EOF]), 1)
            return
        s.stream_offset += len(data)
        s.chunk += len(data)
        complete = 0
        if last and s.chunk > BURST_CHUNK_BYTES:
            s.streaming, s.chunk, complete = False, 0, 1
        self._send_frame(s, header, data, complete)

    def _send_frame(self, s: _Session, header, data: bytes, complete: int) -> None:
        seq, sid, opcode, _size, offset = header
        req_opcode, kind = opcode if isinstance(opcode, tuple) else (opcode, ACK)
        payload = HEADER.pack((seq + 1) % 65536, sid, kind, len(data), req_opcode, complete, 0, offset) + data
        s.link.send(s.link.mav.file_transfer_protocol_encode(0, s.owner[0], s.owner[1],
                                                             payload.ljust(PAYLOAD_LEN, b"\0")))


def _path(data: bytes) -> str:
    """The request's path: its data up to the first NUL (a C string, as PX4 reads it)."""
    try:
        return data.split(b"\0", 1)[0].decode("utf-8")
    except UnicodeDecodeError:
        raise _Refused(ERR_FILE_NOT_FOUND) from None


def _same(a: Path, b: Path) -> bool:
    try:
        return a == b.resolve()
    except (OSError, RuntimeError):
        return False


def _shown(path: str) -> str:
    """A path for a STATUSTEXT: printable ASCII, at most 32 characters."""
    text = path.encode("ascii", "backslashreplace").decode()
    return repr(text if len(text) <= 32 else text[:29] + "...")

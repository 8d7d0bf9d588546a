"""MAVLink FTP and component metadata on the in-process vehicle (tests/vehicle_harness.py): a pymavlink client's
FILE_TRANSFER_PROTOCOL requests, every opcode and every bad input, on a data directory of the test's own
($XDG_DATA_HOME in a temporary directory); COMPONENT_METADATA / COMPONENT_INFORMATION on REQUEST_MESSAGE and the
files they point at, read back over FTP and checked against the declarations and the fields QGroundControl reads
(MAVLink's parameter.schema.json). The reference is PX4's mavlink_ftp.cpp; docs/mavlink.md says where we differ."""

import json
import lzma
import os
import struct
import zlib

import pytest
from MAVProxy.modules.lib.param_ftp import ftp_param_decode
from pymavlink.dialects.v20 import common as M
from pymavlink.generator.mavcrc import x25crc
from vehicle_harness import InProcessVehicle

from flightcore.io.mavlink import ftp as F
from flightproto.statustext import Joiner

HDR = struct.Struct("<HBBBBBBI")
# parameter.schema.json's keys for a parameter, and its types
SCHEMA_KEYS = {"name", "type", "shortDesc", "longDesc", "units", "default", "decimalPlaces", "min", "max",
               "increment", "rebootRequired", "group", "category", "volatile", "values", "bitmask"}
SCHEMA_TYPES = {"Uint8", "Int8", "Uint16", "Int16", "Uint32", "Int32", "Float"}


def crc32_table(data: bytes) -> int:
    """PX4's generator's CRC (src/lib/component_information/generate_crc.py), written out: an independent check."""
    table = []
    for i in range(256):
        k = i
        for _ in range(8):
            k = (k >> 1) ^ 0xEDB88320 if k & 1 else k >> 1
        table.append(k)
    crc = 0
    for b in data:
        crc = (crc >> 8) ^ table[(crc & 0xFF) ^ b]
    return crc


class FtpClient:
    """FILE_TRANSFER_PROTOCOL requests from a pymavlink client; each reply decoded (header, data)."""

    def __init__(self, vehicle, client):
        self.v, self.c, self.seq = vehicle, client, 0
        self.texts: list[str] = []  # the STATUSTEXTs heard on the way, chunks joined
        self._joiner = Joiner()

    def send(self, op, path=b"", session=0, offset=0, size=None, seq=None):
        data = path.encode() if isinstance(path, str) else path
        self.seq = self.seq + 1 if seq is None else seq
        p = HDR.pack(self.seq, session, op, len(data) if size is None else size, 0, 0, 0, offset) + data
        self.c.mav.file_transfer_protocol_send(0, self.v.sysid, 1, list(p.ljust(251, b"\0")))

    def reply(self, timeout_s=2.0):
        while True:
            m = self.c.expect(["FILE_TRANSFER_PROTOCOL", "STATUSTEXT"], timeout_s=timeout_s)
            if m.get_type() == "STATUSTEXT":
                whole = self._joiner.add(m.id, m.text)
                if whole is not None:
                    self.texts.append(whole)
            elif (m.target_system, m.target_component) == (self.c.mav.srcSystem, 190):  # to the asker, as PX4's
                break  # (a link's peers all hear it: clients keep what is addressed to them, as MAVProxy does)
        raw = bytes(m.payload)
        h = HDR.unpack_from(raw)
        return h, raw[12:12 + h[3]]

    def ask(self, *args, **kw):
        self.send(*args, **kw)
        return self.reply()

    def ack(self, *args, **kw):
        h, data = self.ask(*args, **kw)
        assert h[2] == F.ACK and h[4] == args[0], (h, data)
        return h, data

    def nak(self, *args, **kw) -> int:
        h, data = self.ask(*args, **kw)
        assert h[2] == F.NAK and h[4] == args[0], (h, data)
        return data[0]

    def listing(self, path, with_time=False):
        out, offset = [], 0
        while True:
            h, data = self.ask(F.LIST_WITH_TIME if with_time else F.LIST, path, offset=offset)
            if h[2] == F.NAK:
                assert data[0] == F.ERR_EOF
                return out
            entries = [e.decode() for e in data.split(b"\0") if e]
            out += entries
            offset += len(entries)

    def burst(self, session, size=0, offset=0):
        """A whole file by BurstReadFile, asking again after each burst_complete; → (bytes, bursts)."""
        data, bursts = bytearray(), 0
        self.send(F.BURST, session=session, offset=offset, size=size)
        while True:
            h, chunk = self.reply()
            assert h[4] == F.BURST and h[1] == session
            if h[2] == F.NAK:
                assert chunk[0] == F.ERR_EOF and h[5] == 1  # the end of the file ends the burst
                return bytes(data), bursts + 1
            assert h[7] == offset + len(data)  # in order, no gaps: memory links lose nothing
            data += chunk
            if h[5]:
                bursts += 1
                self.send(F.BURST, session=session, offset=offset + len(data), size=size)


@pytest.fixture
def tree(tmp_path, monkeypatch):
    """The vehicle's data directory (with a signing key, a file, a sub-directory, logs, symlinks out and in) and a
    file outside it."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    root = tmp_path / "xdg" / "flightstack" / "instance-0"
    (root / "logs" / "2026-12-15").mkdir(parents=True)
    (root / "signing.key").write_bytes(b"K" * 32)
    (root / "params.json").write_text('{"MIS_TAKEOFF_ALT": 3.0}')
    log = bytes(range(256)) * 400  # 102400 bytes: three burst chunks
    (root / "logs" / "2026-12-15" / "10_00_00.ulg").write_bytes(log)
    (root / "logs" / "big.bin").write_bytes(bytes(range(251)) * 4000)  # 1 MB: a CRC over several services
    (tmp_path / "secret.txt").write_text("outside")
    os.symlink(tmp_path / "secret.txt", root / "out.txt")
    os.symlink(tmp_path, root / "outdir")
    os.symlink(root / "params.json", root / "in.txt")
    return root, log


def snapshot(root):
    return sorted((str(p.relative_to(root)), p.lstat().st_size, p.lstat().st_mtime_ns) for p in root.rglob("*"))


def test_ftp_lists_reads_and_bursts_the_served_tree_and_refuses_the_rest(tree):
    root, log = tree
    before = snapshot(root)
    v = InProcessVehicle()
    api = v.client("api")
    ftp = FtpClient(v, api)

    assert ftp.ack(F.NONE)[1] == b""
    top = ftp.listing("/")
    assert top == ["Detc", "Fin.txt\t24", "Dlogs", "Fparams.json\t24"]  # no key, no symlink out
    assert ftp.listing("") == top  # the root whether or not the path starts with "/" (PX4 prefixes its root)
    assert ftp.listing("/etc/extras")[0].startswith("Fcomponent_general.json.xz\t")
    assert ftp.listing("@MAV_LOG") == ["D2026-12-15", "Fbig.bin\t1004000"]
    (name, size, mtime), = [e[1:].split("\t") for e in ftp.listing("@MAV_LOG/2026-12-15", with_time=True)]
    assert (name, int(size)) == ("10_00_00.ulg", len(log)) and int(mtime) > 1.7e9
    assert ftp.nak(F.LIST, "/", offset=len(top)) == F.ERR_EOF
    assert ftp.nak(F.LIST, "/params.json") == F.ERR_FILE_NOT_FOUND  # not a directory
    assert ftp.nak(F.LIST, "/nothing") == F.ERR_FILE_NOT_FOUND

    # A session: the client's own id (ArduPilot's way, MAVProxy's), its size in the ACK; read, burst, CRC, close.
    h, data = ftp.ack(F.OPEN_RO, "@MAV_LOG/2026-12-15/10_00_00.ulg", session=7)
    assert h[1] == 7 and struct.unpack("<I", data)[0] == len(log)
    assert ftp.ack(F.READ, session=7, offset=1000, size=239)[1] == log[1000:1239]
    assert ftp.ack(F.READ, session=7, offset=len(log) - 10, size=239)[1] == log[-10:]
    assert ftp.nak(F.READ, session=7, offset=len(log), size=239) == F.ERR_EOF  # offset past the end
    assert ftp.nak(F.READ, session=8, size=239) == F.ERR_INVALID_SESSION  # a session id that does not exist
    assert ftp.nak(F.BURST, session=8) == F.ERR_INVALID_SESSION
    got, bursts = ftp.burst(7)
    assert got == log and bursts == 3  # PX4's 35000-byte chunks, then NAK EOF
    got, _ = ftp.burst(7, size=80, offset=len(log) - 200)  # MAVProxy asks for 80 bytes a frame
    assert got == log[-200:]
    crc = struct.unpack("<I", ftp.ack(F.CRC32, "@MAV_LOG/2026-12-15/10_00_00.ulg")[1])[0]
    assert crc == crc32_table(log)
    assert struct.unpack("<I", ftp.ack(F.CRC32, "in.txt")[1])[0] == crc32_table((root / "params.json").read_bytes())
    ftp.send(F.CRC32, "@MAV_LOG/big.bin")  # 256 kB a service: answered a few services later
    assert ftp.nak(F.CRC32, "in.txt") == F.ERR_FAIL  # one CRC at a time
    h, data = ftp.reply()
    assert (h[2], h[4]) == (F.ACK, F.CRC32)
    big = (root / "logs" / "big.bin").read_bytes()
    assert struct.unpack("<I", data)[0] == zlib.crc32(big, 0xFFFFFFFF) ^ 0xFFFFFFFF  # (the table's, faster)
    assert ftp.ack(F.TERMINATE, session=7)[1] == b""
    assert ftp.nak(F.TERMINATE, session=7) == F.ERR_INVALID_SESSION
    assert ftp.nak(F.READ, session=7, size=10) == F.ERR_INVALID_SESSION

    # Another client cannot use a session it did not open (PX4: sessions are their owner's).
    h, _ = ftp.ack(F.OPEN_RO, "params.json", session=1)
    other = FtpClient(v, v.client("api", source_system=251, default=False))
    assert other.nak(F.READ, session=1, size=10) == F.ERR_INVALID_SESSION
    # Too many sessions: PX4's three, then NoSessionsAvailable; an id in use gets the next free one.
    h, _ = ftp.ack(F.OPEN_RO, "params.json", session=1)
    assert h[1] not in (1,)
    ftp.ack(F.OPEN_RO, "in.txt", session=1)
    assert ftp.nak(F.OPEN_RO, "params.json") == F.ERR_NO_SESSIONS
    assert ftp.ack(F.RESET)[1] == b""
    h, _ = ftp.ack(F.OPEN_RO, "params.json", session=0)
    assert ftp.ack(F.READ, session=0, size=239)[1] == (root / "params.json").read_bytes()
    # A request sent again (its answer lost) gets the same answer, and opens nothing more (PX4's last reply).
    ftp.ack(F.TERMINATE, session=0)
    ftp.ack(F.OPEN_RO, "params.json", session=3)
    h2, _ = ftp.ack(F.OPEN_RO, "params.json", session=3, seq=ftp.seq)
    assert h2[1] == 3 and len(v.face.ftp.sessions) == 1

    # Out of the tree: "..", the key, a symlink out → FileProtected, said; a host path is the tree's, not there.
    for path in ("../secret.txt", "/../../secret.txt", "@MAV_LOG/../signing.key", "logs/../../x", "signing.key",
                 "out.txt", "outdir/secret.txt", "/etc/extras/../../signing.key"):
        assert ftp.nak(F.OPEN_RO, path) == F.ERR_FILE_PROTECTED, path
    assert any(t.startswith("FTP: '../secret.txt' refused") and "served tree" in t for t in ftp.texts), ftp.texts
    assert ftp.nak(F.LIST, "../") == F.ERR_FILE_PROTECTED
    assert ftp.nak(F.CRC32, "signing.key") == F.ERR_FILE_PROTECTED
    assert ftp.nak(F.OPEN_RO, "/etc/passwd") == F.ERR_FILE_NOT_FOUND
    assert ftp.nak(F.OPEN_RO, "/") == F.ERR_FILE_NOT_FOUND
    assert ftp.nak(F.OPEN_RO, b"\xff\xfe") == F.ERR_FILE_NOT_FOUND

    # Nothing is written: every write, create, remove, rename, truncate, mkdir is FileProtected, said.
    for op, path in ((F.CREATE, "new.txt"), (F.OPEN_WO, "params.json"), (F.REMOVE, "params.json"),
                     (F.MKDIR, "d"), (F.RMDIR, "logs"), (F.TRUNCATE, "params.json"),
                     (F.RENAME, b"params.json\0x.json"), (F.CREATE, "../../evil"), (F.CREATE, "@PARAM/param.pck")):
        assert ftp.nak(op, path) == F.ERR_FILE_PROTECTED, op
    assert ftp.nak(F.WRITE, b"x", session=3) == F.ERR_FILE_PROTECTED
    assert ftp.nak(F.WRITE, b"x", session=99) == F.ERR_INVALID_SESSION
    assert "FTP: writes are refused (the vehicle's files are read-only)" in ftp.texts
    assert ftp.nak(99) == F.ERR_UNKNOWN_COMMAND
    assert ftp.nak(F.OPEN_RO, b"x" * 239, size=240) == F.ERR_INVALID_DATA_SIZE

    assert snapshot(root) == before  # not a byte changed on disk
    assert v.face.router.errors == {} and v.face.ftp.sessions  # no handler failed; the session 3 still open
    now = v.face.ftp.clock()
    v.face.ftp.clock = lambda: now + 30.5  # PX4 closes every session after 30 s without a request
    v.run(0.01)
    assert not v.face.ftp.sessions


def test_param_pck_is_every_parameter_as_mavproxy_reads_it(tree):
    v = InProcessVehicle()
    ftp = FtpClient(v, v.client("api"))
    v.params.set("MIS_TAKEOFF_ALT", 4.25)
    h, data = ftp.ack(F.OPEN_RO, "@PARAM/param.pck?withdefaults=1", session=1)
    got, _ = ftp.burst(1, size=80)
    assert len(got) == struct.unpack("<I", data)[0]
    pdata = ftp_param_decode(got)  # MAVProxy's own decoder (MAVProxy/modules/lib/param_ftp.py)
    assert pdata is not None and len(pdata.params) == len(v.params)
    values = {name.decode(): value for name, value, _ in pdata.params}
    defaults = {name.decode(): value for name, value, _ in pdata.defaults}
    for d in v.params.defs:
        assert values[d.name] == pytest.approx(v.params.get(d.name), rel=1e-6), d.name
        assert defaults[d.name] == pytest.approx(d.default, rel=1e-6), d.name
    assert values["MIS_TAKEOFF_ALT"] == 4.25 and defaults["MIS_TAKEOFF_ALT"] != 4.25
    ftp.ack(F.TERMINATE, session=1)
    h, data = ftp.ack(F.OPEN_RO, "@PARAM/param.pck?start=2&count=3", session=1)
    assert struct.unpack_from("<HHH", ftp.ack(F.READ, session=1, size=239)[1]) == (0x671B, 3, len(v.params))
    ftp.ack(F.TERMINATE, session=1)
    h, data = ftp.ask(F.OPEN_RO, f"@PARAM/param.pck?start={len(v.params)}")
    assert (h[2], data) == (F.NAK, bytes([F.ERR_FAIL_ERRNO, 22]))  # EINVAL, as PX4's ParamPckFile::open


def request_metadata(client, msg_id):
    """REQUEST_MESSAGE for COMPONENT_METADATA / COMPONENT_INFORMATION → (file CRC, URI) once it is ACCEPTED. The
    message is no longer in pymavlink's dialect: its frame is checked with MAVLink's CRC extra, unpacked here."""
    client.mav.command_long_send(client.target_system, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0)
    got = {}
    while len(got) < 2:
        m = client.expect(["COMMAND_ACK", f"UNKNOWN_{msg_id}"], timeout_s=2)
        got[m.get_type()] = m
    assert got["COMMAND_ACK"].result == M.MAV_RESULT_ACCEPTED
    buf = bytes(got[f"UNKNOWN_{msg_id}"].get_msgbuf())
    crc = x25crc(buf[1:-2] + bytes([{397: 182, 395: 0}[msg_id]]))
    assert struct.unpack("<H", buf[-2:])[0] == crc.crc
    payload = buf[10:-2]
    if msg_id == 397:
        t, fcrc, uri = struct.unpack("<II100s", payload.ljust(108, b"\0"))
        return fcrc, uri.rstrip(b"\0").decode()
    t, fcrc, _, uri, _ = struct.unpack("<III100s100s", payload.ljust(212, b"\0"))
    return fcrc, uri.rstrip(b"\0").decode()


def test_component_metadata_points_at_the_parameters_with_units_and_limits(tree):
    v = InProcessVehicle()
    api = v.client("api")
    ftp = FtpClient(v, api)
    ack = api.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert api.last["AUTOPILOT_VERSION"].capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP  # as PX4 sets it

    general_crc, uri = request_metadata(api, 397)
    assert uri == "mftp://etc/extras/component_general.json.xz"  # PX4's URI
    assert request_metadata(api, 395) == (general_crc, uri)
    assert api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 397, 1e6).result != M.MAV_RESULT_ACCEPTED  # never streamed

    def fetch(uri):
        assert uri.startswith("mftp://")
        h, data = ftp.ack(F.OPEN_RO, uri[len("mftp://"):], session=5)
        got, _ = ftp.burst(5)
        ftp.ack(F.TERMINATE, session=5)
        assert len(got) == struct.unpack("<I", data)[0]
        return got

    general_json = lzma.decompress(fetch(uri))
    assert crc32_table(general_json) == general_crc  # PX4: the CRC of the uncompressed general file
    general = json.loads(general_json)
    (ptype,) = [t for t in general["metadataTypes"] if t["type"] == 1]  # COMP_METADATA_TYPE_PARAMETER
    params_xz = fetch(ptype["uri"])
    assert crc32_table(params_xz) == ptype["fileCrc"]  # PX4: the CRC of the file as served
    meta = json.loads(lzma.decompress(params_xz))
    assert set(meta) <= {"version", "translation", "parameters"}
    by_name = {p["name"]: p for p in meta["parameters"]}
    assert sorted(by_name) == sorted(d.name for d in v.params.defs)  # every parameter
    for d in v.params.defs:
        p = by_name[d.name]
        assert set(p) <= SCHEMA_KEYS and p["type"] in SCHEMA_TYPES
        assert p["type"] == ("Int32" if d.type == 6 else "Float")
        assert p["default"] == pytest.approx(d.default) and p["shortDesc"] == d.description and p["group"]
        assert p.get("units", "") == d.unit
        assert p.get("min", d.min) == pytest.approx(d.min) and p.get("max", d.max) == pytest.approx(d.max)
    mis = by_name["MIS_TAKEOFF_ALT"]
    assert (mis["units"], mis["group"]) == ("m", "Mission") and "min" in mis and "max" in mis

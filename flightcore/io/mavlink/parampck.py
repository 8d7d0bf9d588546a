"""`@PARAM/param.pck`: every parameter and its value in one packed file, read over MAVLink FTP — ArduPilot's format,
which PX4 serves too (src/modules/mavlink/mavlink_ftp_param.cpp, `ParamPckFile`) and MAVProxy fetches before it
falls back to PARAM_REQUEST_LIST (MAVProxy/modules/mavproxy_param.py, lib/param_ftp.py).

    header   u16 magic (0x671B; 0x671C "with defaults"), u16 entries in this file, u16 parameters in all
    entry    u8  type (3 int32, 4 float) | 0x10 when a default follows
             u8  common_len | (name_len - 1) << 4   (the name shares common_len characters with the one before)
             name_len characters, then the value (4 bytes, little-endian) and the default when flagged
    padding  zero bytes so that no value (with its default) straddles a block of `block` bytes: a reader that
             fetches the file block by block (burst and gap reads) never splits one.

Query, as PX4 takes it: `?withdefaults=1` (a default after every value that differs from it), `start=N`,
`count=N`. A snapshot is made when the file is opened, so a PARAM_SET during the download changes nothing in it.
"""

from __future__ import annotations

import math
import struct

from flightcore.params.store import ParamStore, ParamType

PATH = "@PARAM/param.pck"
MAGIC, MAGIC_WITH_DEFAULTS = 0x671B, 0x671C
TYPE_INT32, TYPE_FLOAT = 3, 4
HAS_DEFAULT = 0x10
HEADER = struct.Struct("<HHH")
MAX_NAME = 16


def is_param_path(path: str) -> bool:
    return path == PATH or path.startswith(PATH + "?")


def _query(path: str) -> dict[str, int] | None:
    """start / count / withdefaults of the path's query; None when one is not a number."""
    out = {"start": 0, "count": 0, "withdefaults": 0}
    _, _, query = path.partition("?")
    for item in filter(None, query.split("&")):
        key, _, value = item.partition("=")
        if key in out:  # others are ignored, as PX4 ignores them
            if not value.isdigit():
                return None
            out[key] = int(value)
    return out


def _value_bytes(value: float, is_int: bool) -> bytes:
    return struct.pack("<i", int(value)) if is_int else struct.pack("<f", value)


def pack(store: ParamStore, path: str = PATH, block: int = 239) -> bytes | None:
    """The file for `path`, or None where PX4 refuses to open it (a start past the end, a count of 65535 or more,
    withdefaults other than 0 or 1, a query that is no number)."""
    q = _query(path)
    total = len(store)
    if q is None or q["start"] >= total or q["count"] >= 0xFFFF or q["withdefaults"] > 1 or block <= 0:
        return None
    start, with_defaults = q["start"], q["withdefaults"] == 1
    num = total - start if q["count"] == 0 else min(q["count"], total - start)
    out = bytearray(HEADER.pack(MAGIC_WITH_DEFAULTS if with_defaults else MAGIC, num, total))
    prev = ""
    for i in range(start, start + num):
        d = store.by_index(i)
        is_int = d.type is ParamType.INT32
        value = store.get(d.name)
        data = _value_bytes(value, is_int)
        if with_defaults and _value_bytes(d.default, is_int) != data and not (
                not is_int and math.isnan(value) and math.isnan(d.default)):
            data += _value_bytes(d.default, is_int)
            flags = HAS_DEFAULT
        else:
            flags = 0
        common = 0
        while common < min(len(prev), len(d.name), 15) and d.name[common] == prev[common]:
            common += 1
        suffix = d.name[common:]
        if not suffix:  # the encoding has no empty suffix (a name equal to the one before it)
            common -= 1
            suffix = d.name[common:]
        entry = bytes(((TYPE_INT32 if is_int else TYPE_FLOAT) | flags, common | (len(suffix) - 1) << 4))
        entry += suffix.encode("ascii")
        end = (len(out) + len(entry) + len(data)) % block
        if 0 < end < len(data):  # the value would straddle a block: pad in front of the entry
            out += bytes(len(data) - end)
        out += entry + data
        prev = d.name
    return bytes(out)

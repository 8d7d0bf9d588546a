"""The MAVLink 2 signing key of a vehicle instance, in one file shared by the flight core and the web ground
station (docs/mavlink.md, "Signing"): `key_path(I)` = $XDG_DATA_HOME/flightstack/instance-I/signing.key.

The file is PX4's signing record (src/modules/mavlink/mavlink_sign_control.cpp, mavlink-signing-key.bin), so a
key moves between PX4 and flightstack as a file: 52 bytes, little-endian —

    secret_key  32 bytes
    timestamp   uint64   the signing timestamp (10 µs since 2015-01-01) last stored with the key
    magic       uint32   0x4e47534d ("MSGN")
    version     uint8    1
    reserved    3 bytes  zero
    crc         uint32   CRC-32 (poly 0xEDB88320, initial 0, no final xor: NuttX's crc32) of the 48 bytes before

PX4's older unversioned record (the key and the timestamp alone, 40 bytes) is read too. An all-zero key with a
zero timestamp is PX4's "signing disabled" record: `load_key` gives None for it, as for a missing file. Anything
else is a `SigningKeyError` (an OSError and a ValueError) naming the file and what is wrong: a broken key file
must not silently turn signing off. The file is written atomically (a temporary file in the same directory, fsync,
rename) with mode 0600.
"""

from __future__ import annotations

import os
import struct
import tempfile
import zlib
from pathlib import Path

from flightproto.paths import data_dir

KEY_BYTES = 32
FILE_NAME = "signing.key"
MAGIC = 0x4E47534D  # "MSGN"
VERSION = 1
_RECORD = struct.Struct("<32sQIB3s")  # everything the CRC covers
RECORD_BYTES = _RECORD.size + 4
LEGACY_BYTES = KEY_BYTES + 8


class SigningKeyError(OSError, ValueError):
    """A key file that exists but cannot be read or holds no valid record (or a key of the wrong length to save).
    An OSError too, so that a process that reports unusable files at start-up reports this one the same way."""


def key_path(instance: int) -> Path:
    """$XDG_DATA_HOME/flightstack/instance-I/signing.key."""
    return data_dir(instance) / FILE_NAME


def _crc(data: bytes) -> int:
    """NuttX's crc32 (PX4's), which starts at 0 and does not invert: zlib's CRC-32 with those two undone."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


def encode_record(key: bytes, timestamp: int = 0) -> bytes:
    """PX4's 52-byte signing record of `key` and `timestamp`."""
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"a MAVLink signing key is {KEY_BYTES} bytes, got {len(key)}")
    if not 0 <= timestamp < 1 << 48:
        raise SigningKeyError(f"signing timestamp {timestamp} is outside MAVLink's 48 bits")
    head = _RECORD.pack(bytes(key), timestamp, MAGIC, VERSION, bytes(3))
    return head + struct.pack("<I", _crc(head))


def decode_record(data: bytes, where: str = "signing key") -> tuple[bytes, int]:
    """(key, timestamp) of a record, PX4's versioned one or its older 40-byte one; SigningKeyError otherwise."""
    if len(data) == LEGACY_BYTES:
        key, timestamp = data[:KEY_BYTES], struct.unpack_from("<Q", data, KEY_BYTES)[0]
        return key, timestamp
    if len(data) != RECORD_BYTES:
        raise SigningKeyError(f"{where}: {len(data)} bytes, not a signing record "
                              f"({RECORD_BYTES} bytes, or PX4's older {LEGACY_BYTES})")
    key, timestamp, magic, version, reserved = _RECORD.unpack_from(data)
    (crc,) = struct.unpack_from("<I", data, _RECORD.size)
    if magic != MAGIC or version != VERSION or reserved != bytes(3):
        raise SigningKeyError(f"{where}: not a version {VERSION} signing record (magic {magic:#x}, "
                              f"version {version})")
    if crc != _crc(data[:_RECORD.size]):
        raise SigningKeyError(f"{where}: the record's CRC does not match (a damaged file)")
    return key, timestamp


def load_record(path) -> tuple[bytes, int] | None:
    """(key, timestamp) stored in `path`; None if there is no file or it is PX4's "disabled" record."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as e:
        raise SigningKeyError(f"{path}: cannot read the signing key ({e.strerror})") from None
    key, timestamp = decode_record(data, str(path))
    if key == bytes(KEY_BYTES) and timestamp == 0:
        return None
    return key, timestamp


def load_key(path) -> bytes | None:
    """The 32-byte secret key stored in `path`; None if there is none (no file, or signing disabled)."""
    record = load_record(path)
    return None if record is None else record[0]


def save_key(path, key: bytes, timestamp: int = 0) -> None:
    """Store `key` (and the signing `timestamp`) in `path` atomically, mode 0600, creating the directory (0700).
    A reader sees the old file or the new one, never a part. An all-zero key with timestamp 0 is "disabled"."""
    _write_atomic(Path(path), encode_record(key, timestamp))


def disable(path) -> None:
    """Store PX4's "signing disabled" record (all-zero key and timestamp) in `path`."""
    save_key(path, bytes(KEY_BYTES), 0)


def _write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", dir=path.parent)  # mkstemp creates it 0600
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o600)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    try:  # the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass

"""MAVLink frames for fuzzing the vehicle's links: noise, mutated and cut frames, and every message the dialect
knows with random fields and a right CRC (half of them addressed to the vehicle if asked, so that their handlers
really run: a deterministic seed keeps what they do to a flight the same from run to run).
Used by tests/closed_loop/test_mavlink_fuzz_inprocess.py (in process) and tests/process/test_fuzz_links.py
(over UDP)."""

from __future__ import annotations

import random
import re
import struct

from pymavlink.dialects.v20 import common as M


def frame(msgid: int, payload: bytes, sysid: int, seq: int) -> bytes:
    """A MAVLink 2 frame with a correct CRC around any payload: it passes the parser and reaches the handlers."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, sysid, 190, msgid & 0xFFFF, msgid >> 16)
    crc = M.x25crc(header[1:] + payload)
    crc.accumulate(bytes([M.mavlink_map[msgid].crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


def field_offsets(cls) -> dict[str, int]:
    """Where each field of a message starts in its wire payload (MAVLink orders fields by size)."""
    tokens = re.findall(r"\d*[a-zA-Z?]", cls.unpacker.format.lstrip("<"))
    return {name: struct.calcsize("<" + "".join(tokens[:k])) for k, name in enumerate(cls.ordered_fieldnames)}


def addressed_to(cls, payload: bytearray, sysid: int) -> None:
    """Point a message's target fields at the vehicle (sysid, component 1), so its handler really runs."""
    offsets = field_offsets(cls)
    for name, value in (("target_system", sysid), ("target_component", 1)):
        if name in offsets:
            payload[offsets[name]] = value


def fuzz_frames(rng: random.Random, good: list[bytes], sysids: list[int], n: int, vehicle: int | None = None
                ) -> list[bytes]:
    """n frames; with `vehicle` (its sysid), half the random messages are addressed to it."""
    ids = sorted(M.mavlink_map)
    out = []
    for i in range(n):
        kind = rng.randrange(5)
        if kind == 0:  # noise
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280))))
        elif kind == 1:  # a good frame with a flipped bit (the CRC catches it)
            f = bytearray(rng.choice(good))
            f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
            out.append(bytes(f))
        elif kind == 2:  # cut short, or two frames glued with garbage between
            f = rng.choice(good)
            out.append(f[:rng.randrange(1, len(f))] if rng.random() < 0.5 else
                       f + bytes(rng.randrange(256) for _ in range(5)) + rng.choice(good))
        else:  # any message the dialect knows, every field random, CRC right: the handlers must cope
            msgid = rng.choice(ids)
            size = M.mavlink_map[msgid].unpacker.size
            payload = bytearray(rng.randrange(256) for _ in range(size))
            if vehicle is not None and rng.random() < 0.5:
                addressed_to(M.mavlink_map[msgid], payload, vehicle)
            out.append(frame(msgid, bytes(payload), rng.choice(sysids), i % 256))
    return out

"""MAVLink 2 signing on the vehicle's links, as PX4 does it (src/modules/mavlink/mavlink_sign_control.cpp;
docs/mavlink.md, "Signing"). pymavlink's own machinery does the work — `MAVLink.signing` with its key, link id,
timestamps and `allow_unsigned_callback` — this module only sets it up and decides the policy:

- One key for the vehicle, in the instance's key file (flightproto.signing, PX4's record format, 0600), read at
  start. No key: nothing is signed and everything is accepted, as on PX4.
- With a key every outgoing frame is signed (link ids 0, 1, 2 for the GCS, API and onboard links; the timestamp
  follows the wall clock, as the spec asks, so a client that connects later takes the vehicle's stream).
- Incoming frames must be signed with the key where MAV_SIGN_CFG requires it: 0 never (PX4 ≤ 1.17's default),
  1 on every link but the onboard one (PX4 ≤ 1.17 exempted USB), 2 on every link (the default: PX4 1.18, which
  drops the parameter and requires signing wherever a key is set). Unsigned, badly signed and replayed frames are
  dropped there and counted per link, except the allow-list HEARTBEAT and RADIO_STATUS (PX4 1.18's).
- Replays: the timestamp of every (link id, sysid, compid) stream must grow; the streams are shared by the three
  links (as PX4 shares them), so a frame captured on one link is refused on another too.
- SETUP_SIGNING: a first key only on the trusted link (onboard: the project's own ground station's link, no
  well-known client port, no streams) — or from the key file; once a key is set, a new key or the blank key that
  turns signing off only when signed with the current key, on any link (PX4 1.18's rule); never while armed.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import common as M

from flightproto import signing as keyfile

TRUSTED_LINK = "onboard"
ALLOW_UNSIGNED = frozenset((M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_RADIO_STATUS))
MAV_SIGN_CFG_DEFAULT = 2
EPOCH_2015_S = 1420070400  # the signing timestamp counts 10 µs since 2015-01-01 00:00 UTC
BLANK_KEY = bytes(keyfile.KEY_BYTES)


def wall_timestamp(now_s: float | None = None) -> int:
    """The MAVLink signing timestamp of the wall clock: 10 µs units since 2015."""
    return max(0, int(((time.time() if now_s is None else now_s) - EPOCH_2015_S) * 1e5))


class SigningParser(M.MAVLink):
    """pymavlink's codec, with the signature checked before the stream's timestamp is recorded: pymavlink records
    the timestamp of a frame whose signature then fails, so one forged frame with a far-future timestamp would
    shut a client's stream out for good."""

    def check_signature(self, msgbuf, srcSystem, srcComponent) -> bool:
        digest = hashlib.sha256(self.signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            return False
        return super().check_signature(msgbuf, srcSystem, srcComponent)


class Signing:
    def __init__(self, path, mode: Callable[[], int] = lambda: MAV_SIGN_CFG_DEFAULT):
        """`path`: the key file (flightproto.signing.key_path(instance)); `mode`: MAV_SIGN_CFG's current value.
        A key file that exists but cannot be used raises flightproto.signing.SigningKeyError (fail closed)."""
        self.path = Path(path)
        self.mode = mode
        record = keyfile.load_record(self.path)
        self.key, self._stored_timestamp = record if record is not None else (None, 0)
        self.streams: dict = {}  # (link id, sysid, compid) → last timestamp, shared by every link's parser
        self._links: list = []  # (link, link id)

    @property
    def active(self) -> bool:
        return self.key is not None

    def required(self, link) -> bool:
        """Whether `link` takes only signed frames (besides the allow-list) now."""
        if self.key is None:
            return False
        mode = self.mode()
        return mode >= 2 or (mode == 1 and link.name != TRUSTED_LINK)

    # --- the links' codecs ------------------------------------------------------------------------

    def attach(self, link, link_id: int) -> None:
        """Sign `link`'s frames and check what it hears (from now on, and after every key change)."""
        self._links.append((link, link_id))
        link.signing = self
        link.reset_parser()
        self._configure(link, link_id)

    def new_parser(self, link, system_id: int) -> M.MAVLink:
        parser = SigningParser(None, srcSystem=system_id, srcComponent=1)
        parser.robust_parsing = True
        parser.signing.stream_timestamps = self.streams
        parser.signing.allow_unsigned_callback = lambda mav, msg_id: self._accept_unsigned(link, msg_id)
        parser.signing.secret_key = self.key
        parser.signing.timestamp = self._timestamp_floor()
        return parser

    def stamp(self, link) -> None:
        """Bring `link`'s timestamps up to the wall clock (never back): called before each read of the link."""
        if self.key is not None:
            now = wall_timestamp()
            for s in (link.mav.signing, link.parser.signing):
                if s.timestamp < now:
                    s.timestamp = now

    def _configure(self, link, link_id: int) -> None:
        out = link.mav.signing
        out.secret_key, out.link_id, out.sign_outgoing = self.key, link_id, self.key is not None
        out.timestamp = max(out.timestamp, self._timestamp_floor())
        link.parser.signing.secret_key = self.key
        link.parser.signing.timestamp = max(link.parser.signing.timestamp, self._timestamp_floor())

    def _timestamp_floor(self) -> int:
        return max(self._stored_timestamp, wall_timestamp()) if self.key is not None else 0

    def _accept_unsigned(self, link, msg_id: int) -> bool:
        """pymavlink asks this of every unsigned or badly signed frame once a key is set."""
        return msg_id in ALLOW_UNSIGNED or not self.required(link)

    # --- SETUP_SIGNING ----------------------------------------------------------------------------

    def setup(self, link, msg, armed: bool) -> tuple[bool, str]:
        """Apply a SETUP_SIGNING heard on `link`: (accepted, what to say)."""
        key, timestamp = bytes(msg.secret_key), int(msg.initial_timestamp)
        signed = msg.get_signed()  # True only for a signature made with the current key
        blank = key == BLANK_KEY and timestamp == 0
        if armed:
            return False, "SETUP_SIGNING refused while armed: disarm first"
        if self.key is not None and not signed:
            return False, "SETUP_SIGNING refused: signing is on; sign it with the current key"
        if self.key is None and link.name != TRUSTED_LINK:
            return False, (f"SETUP_SIGNING refused on the {link.name} link: a first key is taken on the "
                           f"{TRUSTED_LINK} link only")
        if blank and self.key is None:
            return False, "SETUP_SIGNING: signing is already off"
        try:
            if blank:
                keyfile.disable(self.path)
            else:
                keyfile.save_key(self.path, key, min(timestamp, (1 << 48) - 1))
        except OSError as e:
            return False, f"SETUP_SIGNING refused: cannot store the key ({e.strerror or e})"
        self.key, self._stored_timestamp = (None, 0) if blank else (key, timestamp)
        for each, link_id in self._links:
            self._configure(each, link_id)
        if blank:
            return True, "MAVLink signing off"
        mode = self.mode()
        if mode < 2:  # set before the key, perhaps by anyone: say what it leaves open
            return True, (f"MAVLink signing on, but MAV_SIGN_CFG {mode}: unsigned frames are still obeyed "
                          + ("on the onboard link" if mode == 1 else "on every link"))
        return True, f"MAVLink signing on (MAV_SIGN_CFG {mode})"

"""The ground side of the MAVLink mission protocol over a pymavlink connection: upload, download, clear and
set-current, with the protocol's timeouts and retries so that a lossy link only slows it down.

Upload: MISSION_COUNT → the vehicle asks for each item (MISSION_REQUEST_INT, or the older MISSION_REQUEST,
answered in kind) → MISSION_ACK after the last. No request within `timeout_s` of the count: the count goes
again; once the vehicle has asked, it drives the transfer (it re-asks for what it lost), and we re-send the
last item asked for after a silence, in case the vehicle waits for it. Any request is answered, again as
often as it comes. An ACK with an error raises MissionError naming the MAV_MISSION_RESULT.
Download: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT per seq → MISSION_ITEM_INT, then our
MISSION_ACK. Each step is retried `retries` times before giving up.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as M

from flightproto.params_wire import float32
from groundtools.planfile import MissionItem, x_y_as_float, x_y_as_int

TIMEOUT_S = 1.5  # MAVLink's default mission-protocol timeout
RETRIES = 5
MISSION = M.MAV_MISSION_TYPE_MISSION


class MissionError(RuntimeError):
    pass


def connect(url: str, **kwargs):
    """A pymavlink connection that speaks MAVLink 2 (MISSION_CURRENT.mission_state, mission_type are MAVLink 2
    extensions; mavutil's default dialect is MAVLink 1 unless MAVLINK20 is set), without changing the dialect
    of connections made elsewhere in the process."""
    import os

    from pymavlink import mavutil

    old_env, old_dialect = os.environ.get("MAVLINK20"), mavutil.current_dialect
    os.environ["MAVLINK20"] = "1"
    try:
        mavutil.set_dialect(old_dialect)
        return mavutil.mavlink_connection(url, **kwargs)
    finally:
        if old_env is None:
            os.environ.pop("MAVLINK20", None)
        else:
            os.environ["MAVLINK20"] = old_env
        mavutil.set_dialect(old_dialect)


def result_name(code: int) -> str:
    entry = M.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry else f"MAV_MISSION_RESULT {code}"


class MissionClient:
    """`conn` is a pymavlink connection; messages it receives that are not for the protocol go to
    `observer` (e.g. to print STATUSTEXTs), none are lost."""

    def __init__(self, conn, target_system: int, target_component: int = 1, *, timeout_s: float = TIMEOUT_S,
                 retries: int = RETRIES, observer: Callable | None = None, log: Callable[[str], None] | None = None,
                 mission_type: int = MISSION):
        """`mission_type`: which list it transfers, MAV_MISSION_TYPE_MISSION, _FENCE or _RALLY."""
        if "mission_type" not in type(conn.mav).mission_count_send.__code__.co_varnames:
            raise ValueError("MissionClient needs a MAVLink 2 connection: use missionclient.connect(url), or set "
                             "MAVLINK20=1 before importing pymavlink.mavutil")
        self.conn = conn
        self.target = (target_system, target_component)
        self.timeout_s = timeout_s
        self.retries = retries
        self.observer = observer
        self.log = log or (lambda s: None)
        self.resent = 0  # how many times something was sent again (a measure of loss)
        self.mission_type = mission_type

    # --- receiving ---

    def _for_us(self, m) -> bool:
        if m.get_srcSystem() != self.target[0]:
            return False
        ts = getattr(m, "target_system", 0)
        return ts in (0, self.conn.source_system)

    def _wait(self, types: set[str], timeout_s: float):
        """The next message of one of these types from the target (for us), or None after timeout_s."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.25))
            if m is None:
                continue
            t = m.get_type()
            if t in types and self._for_us(m) and getattr(m, "mission_type", MISSION) == self.mission_type:
                return m
            if self.observer is not None and t != "BAD_DATA":
                self.observer(m)

    def _ack_error(self, m) -> None:
        if m.get_type() == "MISSION_ACK" and m.type != M.MAV_MISSION_ACCEPTED:
            noun = {M.MAV_MISSION_TYPE_FENCE: "fence", M.MAV_MISSION_TYPE_RALLY: "rally points"}.get(
                self.mission_type, "mission")
            raise MissionError(f"vehicle rejected the {noun}: {result_name(m.type)}")

    # --- sending ---

    def _send_item(self, items: list[MissionItem], seq: int, as_int: bool) -> None:
        it = items[seq]
        ts, tc = self.target
        mav = self.conn.mav
        if as_int:
            mav.mission_item_int_send(ts, tc, seq, it.frame, it.command, 0, int(it.autocontinue), it.param1,
                                      it.param2, it.param3, it.param4, it.x, it.y, it.z, self.mission_type)
        else:  # the float MISSION_ITEM a vehicle asking with MISSION_REQUEST expects
            x, y = x_y_as_float(it.frame, it.x, it.y)
            mav.mission_item_send(ts, tc, seq, it.frame, it.command, 0, int(it.autocontinue), it.param1,
                                  it.param2, it.param3, it.param4, x, y, it.z, self.mission_type)

    def upload(self, items: list[MissionItem]) -> None:
        ts, tc = self.target
        n = len(items)
        self.conn.mav.mission_count_send(ts, tc, n, self.mission_type)
        self.log(f"mission: sent MISSION_COUNT {n}")
        asked, last_seq, last_int, silent = False, None, True, 0
        sent_last = n == 0
        while True:
            m = self._wait({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}, self.timeout_s)
            if m is None:
                silent += 1
                if silent > self.retries:
                    what = "an ACK after the last item" if sent_last else (
                        "the next request" if asked else "a request for the first item")
                    raise MissionError(f"upload: no answer from the vehicle ({what}) after {self.retries} retries")
                self.resent += 1
                if not asked:
                    self.log(f"mission: no request, MISSION_COUNT again ({silent}/{self.retries})")
                    self.conn.mav.mission_count_send(ts, tc, n, self.mission_type)
                else:
                    self.log(f"mission: silence, item {last_seq} again ({silent}/{self.retries})")
                    self._send_item(items, last_seq, last_int)
                continue
            if m.get_type() == "MISSION_ACK":
                self._ack_error(m)
                if sent_last:
                    self.log(f"mission: {n} items accepted")
                    return
                continue  # an ACCEPTED left over from an earlier transfer
            if not 0 <= m.seq < n:
                self.log(f"mission: vehicle asked for item {m.seq} of {n}, ignored")
                continue
            silent = 0
            asked, last_seq, last_int = True, m.seq, m.get_type() == "MISSION_REQUEST_INT"
            self._send_item(items, m.seq, last_int)
            sent_last = sent_last or m.seq == n - 1

    def download(self) -> list[MissionItem]:
        ts, tc = self.target
        mav = self.conn.mav
        count = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.resent += 1
            mav.mission_request_list_send(ts, tc, self.mission_type)
            m = self._wait({"MISSION_COUNT", "MISSION_ACK"}, self.timeout_s)
            if m is not None:
                self._ack_error(m)
                if m.get_type() == "MISSION_COUNT":
                    count = m.count
                    break
        if count is None:
            raise MissionError(f"download: no MISSION_COUNT after {self.retries} retries")
        items: list[MissionItem] = []
        while len(items) < count:
            seq = len(items)
            for attempt in range(self.retries + 1):
                if attempt:
                    self.resent += 1
                mav.mission_request_int_send(ts, tc, seq, self.mission_type)
                got = None
                deadline = time.monotonic() + self.timeout_s
                while got is None and time.monotonic() < deadline:
                    m = self._wait({"MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"}, deadline - time.monotonic())
                    if m is None:
                        break
                    self._ack_error(m)
                    if m.get_type() != "MISSION_ACK" and m.seq == seq:
                        got = m
                if got is not None:
                    break
            else:
                raise MissionError(f"download: no item {seq} of {count} after {self.retries} retries")
            if got.get_type() == "MISSION_ITEM_INT":
                x, y = got.x, got.y
            else:
                x, y = x_y_as_int(got.frame, got.x, got.y, f"downloaded item {seq}")
            items.append(MissionItem(got.command, got.frame, got.param1, got.param2, got.param3, got.param4, x, y,
                                     got.z, bool(got.autocontinue)))
        mav.mission_ack_send(ts, tc, M.MAV_MISSION_ACCEPTED, self.mission_type)
        return items

    def clear(self) -> None:
        ts, tc = self.target
        for attempt in range(self.retries + 1):
            if attempt:
                self.resent += 1
            self.conn.mav.mission_clear_all_send(ts, tc, self.mission_type)
            m = self._wait({"MISSION_ACK"}, self.timeout_s)
            if m is not None:
                self._ack_error(m)
                return
        raise MissionError(f"clear: no MISSION_ACK after {self.retries} retries")

    def set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT; done when MISSION_CURRENT shows seq."""
        ts, tc = self.target
        for attempt in range(self.retries + 1):
            if attempt:
                self.resent += 1
            self.conn.mav.mission_set_current_send(ts, tc, seq)
            deadline = time.monotonic() + self.timeout_s
            while (left := deadline - time.monotonic()) > 0:
                m = self._wait({"MISSION_CURRENT", "MISSION_ACK"}, left)
                if m is None:
                    break
                self._ack_error(m)
                if m.get_type() == "MISSION_CURRENT" and m.seq == seq:
                    return
        raise MissionError(f"set_current: MISSION_CURRENT did not show item {seq} after {self.retries} retries")


def same_items(a: list[MissionItem], b: list[MissionItem]) -> bool:
    """Equal as they travel (params as float32, NaN equal to NaN)."""
    def key(it):
        return (it.command, it.frame, it.x, it.y, it.autocontinue,
                *(("nan" if math.isnan(v) else float32(v)) for v in (it.param1, it.param2, it.param3, it.param4, it.z)))

    return len(a) == len(b) and all(key(p) == key(q) for p, q in zip(a, b, strict=True))

"""The vehicle's side of the MAVLink mission protocol: upload, download, clear — of each of PX4's three lists,
mission type MISSION, FENCE and RALLY (src/modules/mavlink/mavlink_mission.cpp), stored apart.

Upload: MISSION_COUNT → the vehicle asks for each item with MISSION_REQUEST_INT (a MISSION_ITEM_INT or a
legacy MISSION_ITEM answers) → MISSION_ACK after the last. Every item is checked as it arrives; the first bad
one ends the upload with its MISSION_ACK error and the old mission stays. A request that goes unanswered is
sent again every RETRY_S; after TIMEOUT_S without progress the upload is abandoned (the old mission stays). A
client that missed the final ACK and sends the last item again gets the ACK again. Duplicate or early items
are ignored, not answered: answering each would multiply the traffic on a lossy link.

Download: MISSION_REQUEST_LIST → MISSION_COUNT; every MISSION_REQUEST_INT or legacy MISSION_REQUEST is
answered with MISSION_ITEM_INT, statelessly, so a lost frame costs the client one retry and nothing else.

Each list type (`ListKind`) has its own item check and commit; the transfer state machine is one for all, and
one upload at a time goes on, of whichever type, as in PX4 (a second uploader is DENIED). Every message carries
its mission_type and is answered in it. A refused upload leaves that type's old list as it was; MISSION_CLEAR_ALL
clears one type, or all three with MAV_MISSION_TYPE_ALL. A type the vehicle does not keep is INVALID (PX4:
"mission type not handled").

Timeouts are on the wall clock, not the simulator's: they are about the network and the client, which run
in real time whatever the simulation speed.

`Missions` joins the transfer to the vehicle: mission items are checked against home and the geofence
(flightcore.nav.mission, flightcore.nav.geofence), fence items as flightcore.nav.geofence says, rally points as
flightcore.nav.rally; a whole upload goes to the commander (`load_mission`, `commander.fence`,
`commander.rally_points`), MISSION_SET_CURRENT moves its executor, and MISSION_ITEM_REACHED / MISSION_CURRENT
report what it does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

from pymavlink.dialects.v20 import common as M

from flightcore.nav import geofence, rally
from flightcore.nav.mission import MAX_ITEMS, POSITION_KINDS, Rejection, WireItem, parse_item, parse_mission
from flightmath.geo import Home
from flightproto.modes import Mode
from flightproto.statustext import Severity

RETRY_S = 0.25
TIMEOUT_S = 5.0
DOWNLOAD_IDLE_S = 2.0  # a download counts as going on this long after its last request
MISSION, FENCE, RALLY, ALL = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY,
                              M.MAV_MISSION_TYPE_ALL)


@dataclass(frozen=True, slots=True)
class ListKind:
    """One list the vehicle keeps: how an item is checked as it arrives (`check(item, items_before)`), how a
    whole upload is taken (`commit(items)`, which may still refuse it), its size limit and its name in texts."""

    check: Callable[[WireItem, list], Rejection | None]
    commit: Callable[[list], Rejection | None]
    max_items: int
    noun: str  # "mission", "fence", "rally point list"


class _Finished(NamedTuple):
    """The end of the last upload, to say again to a client that missed it."""

    link: object
    peer: tuple[int, int]
    last_seq: int
    result: int
    mission_type: int = MISSION


@dataclass
class _Upload:
    link: object
    peer: tuple[int, int]
    count: int
    mission_type: int = MISSION
    items: list = field(default_factory=list)
    asked_at: float = 0.0
    progress_at: float = 0.0


class MissionTransfer:
    def __init__(self, check: Callable[[WireItem], Rejection | None],
                 commit: Callable[[list[WireItem]], Rejection | None],
                 say: Callable[[str, int], None], clock: Callable[[], float] = time.monotonic):
        """`check` judges one mission item as it arrives; `commit` takes a whole uploaded mission (and may still
        refuse it); `say` sends a STATUSTEXT (text, severity). Other list types join with `add_kind`."""
        self.say, self.clock = say, clock
        self.kinds: dict[int, ListKind] = {MISSION: ListKind(lambda w, before: check(w), commit, MAX_ITEMS,
                                                             "mission")}
        self.lists: dict[int, list[WireItem]] = {MISSION: []}
        self._upload: _Upload | None = None
        self._finished: _Finished | None = None
        self._download_until = 0.0
        self.retries = 0

    def add_kind(self, mission_type: int, kind: ListKind) -> None:
        self.kinds[mission_type] = kind
        self.lists[mission_type] = []

    @property
    def items(self) -> list[WireItem]:
        """The mission (type 0) as uploaded."""
        return self.lists[MISSION]

    @property
    def busy(self) -> bool:
        """A transfer is going on: the caller should serve the links at every tick for a quick round trip."""
        return self._upload is not None or self.clock() < self._download_until

    # --- messages ---------------------------------------------------------------------------------

    def handle(self, link, msg) -> None:
        kind = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", MISSION)
        if kind == "MISSION_COUNT":
            self._count(link, peer, msg.count, mission_type)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(link, peer, msg, mission_type)
        elif kind == "MISSION_REQUEST_LIST":
            self._download_until = self.clock() + DOWNLOAD_IDLE_S
            n = len(self.lists.get(mission_type, ()))
            link.send(link.mav.mission_count_encode(*peer, n, mission_type))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._download_until = self.clock() + DOWNLOAD_IDLE_S
            items = self.lists.get(mission_type, ())
            if 0 <= msg.seq < len(items):
                link.send(self._item_msg(link, peer, items[msg.seq], mission_type))
            else:
                self._ack(link, peer, M.MAV_MISSION_INVALID_SEQUENCE, mission_type)
        elif kind == "MISSION_ACK":
            self._download_until = 0.0  # the client has what it wanted
            up = self._upload
            if up is not None and up.link is link and up.peer == peer and msg.type != M.MAV_MISSION_ACCEPTED:
                self._upload = None  # the uploading client gave up: so do we, and the old list stays
                self.say(f"{self.kinds[up.mission_type].noun} upload cancelled by the sender; the old one stays",
                         Severity.INFO)
        elif kind == "MISSION_CLEAR_ALL":
            self._clear(link, peer, mission_type)

    def _clear(self, link, peer, mission_type: int) -> None:
        types = list(self.kinds) if mission_type == ALL else [mission_type]
        if any(t not in self.kinds for t in types):
            self._ack(link, peer, M.MAV_MISSION_INVALID, mission_type)
            self.say(f"clear refused: mission type {mission_type} is not kept", Severity.WARNING)
            return
        for t in types:
            refused = self.kinds[t].commit([])
            if refused is not None:
                self._ack(link, peer, refused.result, mission_type)
                self.say(f"{self.kinds[t].noun} clear refused: {refused.reason}", Severity.WARNING)
                return
            self.lists[t] = []
        self._ack(link, peer, M.MAV_MISSION_ACCEPTED, mission_type)
        self.say("mission, fence and rally points cleared" if mission_type == ALL
                 else f"{self.kinds[mission_type].noun} cleared", Severity.INFO)

    def _count(self, link, peer, count: int, mission_type: int) -> None:
        up = self._upload
        if up is not None and (up.link is not link or up.peer != peer):
            self._ack(link, peer, M.MAV_MISSION_DENIED, mission_type)
            self.say("mission upload refused: another upload is in progress", Severity.WARNING)
            return
        kind = self.kinds.get(mission_type)
        if kind is None:
            self._upload = None
            self._ack(link, peer, M.MAV_MISSION_INVALID, mission_type)
            self.say(f"upload refused: mission type {mission_type} is not kept", Severity.WARNING)
            return
        if count > kind.max_items:
            self._upload = None
            self._ack(link, peer, M.MAV_MISSION_NO_SPACE, mission_type)
            self.say(f"{kind.noun} of {count} items refused: at most {kind.max_items}", Severity.WARNING)
            return
        if count == 0:  # an empty upload clears the list
            self._upload = None
            self._finish(link, peer, [], mission_type)
            return
        now = self.clock()
        self._upload = _Upload(link, peer, count, mission_type, progress_at=now)  # a repeated COUNT: afresh
        self._request(0)

    def _item(self, link, peer, msg, mission_type: int) -> None:
        up = self._upload
        if up is None or up.link is not link or up.peer != peer or mission_type != up.mission_type:
            done = self._finished
            if done and done.link is link and done.peer == peer and msg.seq == done.last_seq \
                    and mission_type == done.mission_type:
                self._ack(link, peer, done.result, mission_type)  # our final ACK (or refusal) was lost: again
            return
        if msg.seq != len(up.items):
            return  # a duplicate or an early item: the retry timer asks again for the one we need
        item = WireItem.from_msg(msg)
        kind = self.kinds[mission_type]
        problem = kind.check(item, up.items)
        if problem is not None:
            self._upload = None
            self._finished = _Finished(link, peer, msg.seq, problem.result, mission_type)
            self._ack(link, peer, problem.result, mission_type)
            self.say(f"{kind.noun} refused: {problem.reason}", Severity.WARNING)
            return
        up.items.append(item)
        up.progress_at = self.clock()
        if len(up.items) < up.count:
            self._request(len(up.items))
        else:
            self._upload = None
            self._finish(link, peer, up.items, mission_type)

    def _finish(self, link, peer, items: list, mission_type: int) -> None:
        kind = self.kinds[mission_type]
        refused = kind.commit(items)
        result = M.MAV_MISSION_ACCEPTED if refused is None else refused.result
        if refused is None:
            self.lists[mission_type] = list(items)
        self._finished = _Finished(link, peer, len(items) - 1, result, mission_type)
        self._ack(link, peer, result, mission_type)
        if refused is not None:  # said after the ACK, as a refused item is: a client reads the ACK first
            self.say(f"{kind.noun} refused: {refused.reason}", Severity.WARNING)
        else:
            self.say(f"{kind.noun} of {len(items)} items accepted" if items else f"{kind.noun} cleared",
                     Severity.INFO)

    # --- timing -----------------------------------------------------------------------------------

    def service(self) -> None:
        up = self._upload
        if up is None:
            return
        now = self.clock()
        if now - up.progress_at > TIMEOUT_S:
            self._upload = None
            self._ack(up.link, up.peer, M.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            self.say(f"{self.kinds[up.mission_type].noun} upload timed out at item {len(up.items)} of "
                     f"{up.count}; the old one stays", Severity.WARNING)
        elif now - up.asked_at > RETRY_S:
            self.retries += 1
            self._request(len(up.items))

    # --- sending ----------------------------------------------------------------------------------

    def _request(self, seq: int) -> None:
        up = self._upload
        up.asked_at = self.clock()
        up.link.send(up.link.mav.mission_request_int_encode(*up.peer, seq, up.mission_type))

    def _ack(self, link, peer, result: int, mission_type: int = MISSION) -> None:
        link.send(link.mav.mission_ack_encode(*peer, result, mission_type))

    @staticmethod
    def _item_msg(link, peer, w: WireItem, mission_type: int = MISSION):
        return link.mav.mission_item_int_encode(*peer, w.seq, w.frame, w.command, w.current, w.autocontinue,
                                                w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z,
                                                mission_type)


class Missions:
    def __init__(self, commander, origin: Home, say: Callable[[str, int], None], send_all: Callable,
                 broadcast: Callable[[str], bool], clock: Callable[[], float] = time.monotonic):
        """`send_all(msg)` sends a message on every link; `broadcast(name)` one of the streams' messages."""
        self.commander, self.origin, self.say = commander, origin, say
        self.send_all, self.broadcast = send_all, broadcast
        self.transfer = MissionTransfer(self._check, self._commit, say, clock)
        self.transfer.add_kind(FENCE, ListKind(self._check_fence, self._commit_fence, geofence.MAX_FENCE_ITEMS,
                                               "fence"))
        self.transfer.add_kind(RALLY, ListKind(lambda w, before: rally.item_problem(w, self.origin, *self._fences()),
                                               self._commit_rally,
                                               rally.MAX_RALLY_POINTS, "rally point list"))
        self._said: tuple | None = None  # the MISSION_CURRENT last sent: a change is sent at once
        self._later: list[tuple[str, int]] = []  # said at the next service, after the upload's ACK

    @property
    def busy(self) -> bool:
        return self.transfer.busy

    def _fences(self) -> tuple[float, float]:
        s = self.commander.settings
        return s.fence_radius_m, s.fence_height_m

    def _check(self, wire: WireItem) -> Rejection | None:
        parsed = parse_item(wire, self.origin, *self._fences())
        return parsed if isinstance(parsed, Rejection) else None

    def _commit(self, wires: list[WireItem]) -> Rejection | None:
        items, refused = parse_mission(wires, self.origin, *self._fences())
        if refused is not None:
            return refused
        for w, it in zip(wires, items, strict=True):  # PX4's feasibility check: every place flown to in the fence
            if it.kind in POSITION_KINDS and it.xy is not None and geofence.target_problem(self.commander.fence,
                                                                                          it.xy):
                return Rejection(M.MAV_MISSION_DENIED, f"Geofence violation for waypoint {w.seq + 1}")
        c = self.commander
        c.conditions = replace(c.conditions, mission_invalid="")
        c.load_mission(items)
        self.report()
        return None

    def _check_fence(self, wire: WireItem, before: list) -> Rejection | None:
        problem = geofence.item_problem(wire, before, self.origin)
        return None if problem is None else Rejection(problem.result, problem.reason)

    def _commit_fence(self, wires: list[WireItem]) -> Rejection | None:
        """A whole fence; as PX4's navigator, an area that does not hold home — or, flying with a GF_ACTION, the
        vehicle — is dropped from what is flown (and said), the list itself is kept as uploaded."""
        fence, problem = geofence.parse(wires, self.origin)
        if problem is not None:
            return Rejection(problem.result, problem.reason)
        c = self.commander
        fence, dropped = fence.without_areas_excluding([c.home[:2]])
        if dropped:  # PX4's navigator says it once it loads the fence, after the ACK
            self._later.append(("Geofence invalid, doesn't contain Home position", Severity.CRITICAL))
        state = getattr(c, "_state", None)
        if state is not None and c.status.armed and not c.status.landed and c.settings.fence_action != 0:
            fence, dropped = fence.without_areas_excluding([(state.x_m, state.y_m)])
            if dropped:
                self._later.append(("Geofence invalid, doesn't contain current vehicle position", Severity.CRITICAL))
        c.fence = fence
        # As PX4's MissionBase on a new geofence: the stored mission is checked again; one that leaves the fence may
        # not be flown (mission mode refused) until a mission or a fence that fit each other are uploaded.
        invalid = next((f"Geofence violation for waypoint {i + 1}" for i, it in enumerate(c.mission.items)
                        if it.kind in POSITION_KINDS and it.xy is not None
                        and geofence.target_problem(fence, it.xy)), "")
        c.conditions = replace(c.conditions, mission_invalid=invalid)
        if invalid:
            self._later.append((invalid, Severity.CRITICAL))
        return None

    def _commit_rally(self, wires: list[WireItem]) -> Rejection | None:
        points, problem = rally.parse(wires, self.origin, *self._fences())
        if problem is not None:
            return Rejection(problem.result, problem.reason)
        self.commander.rally_points = points
        return None

    # --- the router's handlers -------------------------------------------------------------------------

    def handle(self, link, msg) -> None:
        """MISSION_COUNT, _ITEM(_INT), _REQUEST(_INT), _REQUEST_LIST, _ACK, _CLEAR_ALL: the transfer protocol."""
        self.transfer.handle(link, msg)

    def set_current_msg(self, link, msg) -> None:
        self.set_current(msg.seq)

    def set_current(self, seq: int) -> bool:
        ok = self.commander.set_mission_current(seq)
        if not ok:
            self.say(f"mission has no item {seq}", Severity.WARNING)
        self.broadcast("MISSION_CURRENT")  # the current item, changed or not, is the answer
        return ok

    # --- between ticks -----------------------------------------------------------------------------------

    def service(self) -> None:
        while self._later:
            self.say(*self._later.pop(0))
        self.transfer.service()
        self.report()

    def report(self) -> None:
        """MISSION_ITEM_REACHED for every item reached, and MISSION_CURRENT at once when it changes."""
        ex = self.commander.mission
        while ex.reached:
            seq = ex.reached.popleft()
            self.send_all(M.MAVLink_mission_item_reached_message(seq))
        in_mission = self.commander.status.mode is Mode.AUTO_MISSION
        said = (ex.current, len(ex.items), ex.mission_state(in_mission), in_mission)
        if said != self._said:
            self._said = said
            self.broadcast("MISSION_CURRENT")
